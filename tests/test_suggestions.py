"""Contact suggestions from posed bodies match a synthetic scene's ground-truth regions."""

from __future__ import annotations

import numpy as np
import pytest

from contactlab.annotate.signature import Correspondence


@pytest.fixture(scope="module")
def scheme():
    from contactlab.annotate.regions import load_region_scheme

    return load_region_scheme("anny")


def posed(model, params) -> np.ndarray:
    import torch

    with torch.no_grad():
        return model.forward(params).vertices.numpy()


@pytest.mark.parametrize("kind", ["hug", "handshake", "hand_on_shoulder"])
def test_suggestions_match_the_ground_truth_regions(anny, scheme, kind):
    from contactlab.annotate.suggestions import suggest_contacts
    from contactlab.synth.scene import generate_scene

    scene = generate_scene(anny, kind, 1, render=False)
    vertices = posed(anny, scene.params)
    fitted_b = vertices[1] + np.array([0.0, 0.0, 0.005])  # a fit is never exact: B 5 mm off
    suggestions = suggest_contacts(vertices[0], fitted_b, anny.faces, scheme.vertex_region, scheme.face_region)
    truth = {tuple(int(r) for r in pair) for pair in scene.region_pairs}
    proposed = {(s.correspondence.region_a, s.correspondence.region_b) for s in suggestions}
    assert len(truth & proposed) >= 0.8 * len(truth)
    assert len(truth & proposed) >= 0.5 * len(proposed)
    distances = [s.distance for s in suggestions]
    assert distances == sorted(distances) and max(distances) < 0.02
    for s in suggestions:  # facet-level correspondences whose faces hold their vertices, in their regions
        c = s.correspondence
        assert c.vertex_a in anny.faces[c.face_a] and c.vertex_b in anny.faces[c.face_b]
        assert scheme.vertex_region[c.vertex_a] == c.region_a and scheme.vertex_region[c.vertex_b] == c.region_b


def test_known_region_pairs_and_far_bodies_give_no_suggestions(anny, scheme):
    from contactlab.annotate.suggestions import suggest_contacts

    neutral = anny.neutral_vertices()
    far = suggest_contacts(neutral, neutral + [2.0, 0, 0], anny.faces, scheme.vertex_region, scheme.face_region)
    assert far == []
    near = suggest_contacts(neutral, neutral + [0.0, 0, 0.01], anny.faces, scheme.vertex_region, scheme.face_region)
    first = near[0].correspondence
    again = suggest_contacts(neutral, neutral + [0.0, 0, 0.01], anny.faces, scheme.vertex_region, scheme.face_region,
                             existing=(Correspondence(first.region_a, first.region_b),))
    assert len(again) == len(near) - 1
    assert (first.region_a, first.region_b) not in {(s.correspondence.region_a, s.correspondence.region_b) for s in again}
