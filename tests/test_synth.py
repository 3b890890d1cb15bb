"""Synthetic scenes: determinism, real contact, little interpenetration, keypoints, images, CLI."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from contactlab.body.params import BodyParams
from contactlab.synth import KINDS, generate_scene
from contactlab.synth.observe import NOISE_SIGMA_MAX

SEED = 3
TOUCH = 0.015  # every signature pair must be closer than this (metres)
MAX_INSIDE_SHARE = 0.01  # share of one body's vertices inside the other (winding number)


@pytest.fixture(scope="module")
def scheme():
    from contactlab.annotate.regions import load_region_scheme

    return load_region_scheme("anny")


@pytest.fixture(scope="module")
def scenes(anny, scheme):
    return {kind: generate_scene(anny, kind, SEED, scheme=scheme) for kind in KINDS}


def _vertices(model, scene) -> np.ndarray:
    with torch.no_grad():
        return model.forward(scene.params).vertices.numpy()


def test_same_seed_same_scene(anny, scheme, scenes):
    again = generate_scene(anny, "handshake", SEED, scheme=scheme, render=False)
    first = scenes["handshake"]
    for name, value in first.params.tensors().items():
        assert torch.equal(value, again.params.tensors()[name]), name
    assert np.array_equal(first.keypoints, again.keypoints)
    assert np.array_equal(first.region_pairs, again.region_pairs)
    other = generate_scene(anny, "handshake", SEED + 1, scheme=scheme, render=False)
    assert not torch.equal(other.params.shape, first.params.shape)


@pytest.mark.parametrize("kind", list(KINDS))
def test_every_kind_touches(anny, scheme, scenes, kind):
    scene = scenes[kind]
    assert len(scene.contacts) > 0, "no region pair in contact"
    verts = _vertices(anny, scene)
    for (r_a, r_b), (f_a, f_b), (v_a, v_b) in zip(scene.region_pairs, scene.contacts.facet_pairs,
                                                   scene.contacts.vertex_pairs):
        a = verts[0, scheme.region_vertices(int(r_a))]
        b = verts[1, scheme.region_vertices(int(r_b))]
        smallest = np.sqrt(((a[:, None] - b[None]) ** 2).sum(-1).min())
        assert smallest < TOUCH, (kind, r_a, r_b, smallest)
        assert scheme.face_region[f_a] == r_a and scheme.face_region[f_b] == r_b
        assert np.linalg.norm(verts[0, v_a] - verts[1, v_b]) < TOUCH
    assert scene.target_distances.max() < 0.03, scene.target_distances


@pytest.mark.parametrize("kind", list(KINDS))
def test_little_interpenetration(anny, scenes, kind):
    from contactlab.body.proxy import load_proxy

    proxy = load_proxy(anny)
    verts = torch.as_tensor(_vertices(anny, scenes[kind]))
    for person in (0, 1):
        inside = proxy.inside(verts[person:person + 1], verts[1 - person:2 - person])
        assert inside.float().mean().item() < MAX_INSIDE_SHARE, (kind, person, int(inside.sum()))


@pytest.mark.parametrize("kind", list(KINDS))
def test_keypoints_match_the_bodies(anny, scenes, kind):
    scene = scenes[kind]
    height, width = scene.image.shape[:2]
    exact = scene.keypoints_exact
    assert np.all((exact[..., 0] >= 0) & (exact[..., 0] < width) & (exact[..., 1] >= 0) & (exact[..., 1] < height))
    # Recompute the projection of the GT keypoints independently of the scene code.
    with torch.no_grad():
        points = anny.keypoints(anny.forward(scene.params).vertices, "body25").numpy()
    K = scene.camera.matrix
    projected = (points @ K.T)[..., :2] / points[..., 2:3]
    np.testing.assert_allclose(projected, exact, atol=1e-3)
    seen = scene.keypoints[..., 2] > 0
    assert seen.mean() > 0.8
    assert np.all((scene.keypoints[seen][:, 2] >= 0.3) & (scene.keypoints[seen][:, 2] <= 0.95))
    error = np.linalg.norm(scene.keypoints[..., :2] - exact, axis=-1)[seen]
    assert 0.5 < np.median(error) < 2 * NOISE_SIGMA_MAX and error.max() < 6 * NOISE_SIGMA_MAX
    assert np.all(scene.keypoints[~seen] == 0)
    for person in (0, 1):
        x1, y1, x2, y2 = scene.boxes[person]
        inside_box = (exact[person, :, 0] >= x1 - 1) & (exact[person, :, 0] <= x2 + 1) \
            & (exact[person, :, 1] >= y1 - 1) & (exact[person, :, 1] <= y2 + 1)
        assert inside_box.all()
        assert (y2 - y1) > 0.3 * height


@pytest.mark.parametrize("kind", list(KINDS))
def test_image_shows_people(scenes, kind):
    scene = scenes[kind]
    image = scene.image
    assert image.dtype == np.uint8 and image.shape == (480, 640, 3)
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 200
    # The pixels inside the person boxes differ from the background gradient beside them.
    x1, y1, x2, y2 = scene.boxes.astype(int)[0]
    inside = image[y1:y2, x1:x2].astype(float)
    assert inside.std() > 10


def test_child_is_smaller(anny, scenes):
    verts = _vertices(anny, scenes["child_and_adult"])
    heights = verts[..., 1].max(axis=1) - verts[..., 1].min(axis=1)  # camera y, roughly vertical
    assert heights[1] < 0.8 * heights[0]


def test_cli_writes_the_project(tmp_path, anny, scheme):
    from PIL import Image

    from contactlab.cli import main
    from contactlab.io.store import Project

    folder = tmp_path / "proj"
    assert main(["synth", str(folder), "--scenes", "2", "--seed", "5"]) == 0
    project = Project.open(folder)
    try:
        items = project.items()
        assert [item.name for item in items] == ["synth_hug_5", "synth_handshake_6"]
        for item in items:
            path = project.image_path(item)
            assert path.is_file() and path.parent == folder / "images"
            assert Image.open(path).size == (item.width, item.height) == (640, 480)
            persons = project.persons(item.id)
            assert [(p.idx, p.layout, p.source, len(p.keypoints)) for p in persons] == \
                [(0, "body25", "synthetic", 25), (1, "body25", "synthetic", 25)]
            (pair,) = project.pairs(item.id)
            assert pair.annotation.contact_class == 2 and len(pair.annotation.correspondences) > 0
            assert all(c.face_a is not None and c.vertex_b is not None for c in pair.annotation.correspondences)
            (fit,) = project.fits(pair.id, kind="reference")
            assert project.fits(pair.id, kind="fit") == []
        # What was stored is the ground truth of the same scene generated again.
        handshake = generate_scene(anny, "handshake", 6, scheme=scheme, render=False)
        (pair,) = project.pairs(items[1].id)
        (fit,) = project.fits(pair.id, kind="reference")
        for idx in (0, 1):
            stored = BodyParams.from_dict(fit.params[str(idx)])
            np.testing.assert_allclose(stored.body_pose.numpy(), handshake.params.select(idx).body_pose.numpy(), atol=1e-6)
            np.testing.assert_allclose(stored.transl.numpy(), handshake.params.select(idx).transl.numpy(), atol=1e-6)
            np.testing.assert_allclose(project.persons(items[1].id)[idx].keypoints, handshake.keypoints[idx], atol=1e-6)
        stored_pairs = sorted((c.region_a, c.region_b) for c in pair.annotation.correspondences)
        assert stored_pairs == sorted(map(tuple, handshake.region_pairs.tolist()))
    finally:
        project.close()
    # Re-running adds nothing twice.
    assert main(["synth", str(folder), "--scenes", "2", "--seed", "5"]) == 0
    project = Project.open(folder)
    try:
        assert len(project.items()) == 2
    finally:
        project.close()


def test_cli_refuses_bad_arguments(tmp_path, capsys):
    from contactlab.cli import main

    assert main(["synth", str(tmp_path / "p"), "--scenes", "0"]) == 1
    assert main(["synth", str(tmp_path / "p"), "--kinds", "dance"]) == 1
    assert "unknown scene kind" in capsys.readouterr().err
