"""Loss terms, priors and problem validation of contactlab.fit."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from contactlab.errors import ContactLabError
from contactlab.fit import terms
from contactlab.fit.camera import Camera
from contactlab.fit.priors import PosePrior, joint_limits
from contactlab.fit.problem import FitProblem


def test_region_pair_distance_is_the_brute_force_minimum():
    gen = torch.Generator().manual_seed(0)
    a, b = torch.randn(2, 60, 3, generator=gen), torch.randn(2, 60, 3, generator=gen) + 1.0
    ia, ib = np.arange(10, 40), np.arange(5, 55)
    got = terms.region_pair_distance(a, b, ia, ib)
    want = torch.cdist(a[:, ia], b[:, ib]).flatten(1).min(1).values
    assert torch.allclose(got, want, atol=1e-6)
    sets = terms.RegionSets([ia, ib], max_vertices=None)
    batched = terms.region_pairs_distance(a[0], b[0], torch.tensor([[0, 1]]), sets)
    assert torch.allclose(batched[0], want[0], atol=1e-6)


def test_region_subset_is_seeded_and_bounded():
    idx = np.arange(500)
    one, two = terms.subset_vertices(idx, 40, seed=3), terms.subset_vertices(idx, 40, seed=3)
    assert len(one) == 40 and np.array_equal(one, two)
    assert not np.array_equal(one, terms.subset_vertices(idx, 40, seed=4))


def _gradient_step(anny, params, loss_fn, lr=0.01):
    params.transl.requires_grad_(True)
    loss = loss_fn(anny.forward(params).vertices)
    loss.backward()
    return params.transl.detach() - lr * params.transl.grad


def test_contact_gradient_pulls_regions_together(anny):
    params = anny.neutral_params(2)
    params.transl[1, 0] = 1.2  # B 1.2 m to the right of A
    hand_a = np.array([int(np.argmax(anny.neutral_vertices()[:, 0]))])  # A's left-most vertex (+x)
    side_b = np.array([int(np.argmin(anny.neutral_vertices()[:, 0]))])
    before = terms.region_pair_distance(anny.forward(params).vertices[0], anny.forward(params).vertices[1], hand_a, side_b)
    moved = _gradient_step(anny, params, lambda v: terms.region_pair_distance(v[0], v[1], hand_a, side_b), lr=0.05)
    after_params = params.replace(transl=moved)
    with torch.no_grad():
        v = anny.forward(after_params).vertices
    assert terms.region_pair_distance(v[0], v[1], hand_a, side_b) < before - 0.05
    assert moved[1, 0] < 1.2 and moved[0, 0] > 0.0


def test_penetration_gradient_pushes_bodies_apart(anny):
    from contactlab.body.proxy import load_proxy

    proxy = load_proxy(anny)
    params = anny.neutral_params(2)
    params.transl[1, 0] = 0.25  # B overlaps A's left side
    faces = proxy.faces_tensor()

    def loss(vertices):
        posed = proxy.posed(vertices)
        value, count = terms.penetration_loss(posed[0], posed[1], faces, 0.1)
        assert count > 0
        return value

    moved = _gradient_step(anny, params, loss, lr=0.01)
    assert moved[1, 0] - moved[0, 0] > 0.25 + 0.015


def test_facet_distance_is_zero_on_the_same_face():
    verts = torch.rand(10, 3)
    faces = np.array([[0, 1, 2], [3, 4, 5]])
    d = terms.facet_distance(verts, faces, verts, faces, [[0, 0], [0, 1]])
    assert d[0] < 1e-5 and d[1] > 0


def test_pose_prior_limits(anny):
    prior = PosePrior(anny.pose_joint_names)
    low, high = joint_limits(anny.pose_joint_names)
    assert (low < high).all()
    inside = torch.zeros(1, 33, 3)
    assert prior.limits(inside) == 0
    knee = anny.pose_joint_names.index("lowerleg01.L")
    bent_backwards = inside.clone()
    bent_backwards[0, knee, 0] = -1.0  # hyper-extension
    assert prior.limits(bent_backwards) > 0.5
    flexed = inside.clone()
    flexed[0, knee, 0] = 1.5
    assert prior.limits(flexed) == 0


def _problem(**changes):
    kp = np.zeros((25, 3))
    kp[:, :2] = np.random.default_rng(0).uniform(100, 500, (25, 2))
    kp[:, 2] = 1.0
    base = dict(keypoints=[kp, kp.copy()], camera=Camera.default(640, 480), region_pairs=[[1, 2]])
    base.update(changes)
    return FitProblem(**base)


@pytest.mark.parametrize(
    "changes, field, text",
    [
        (dict(keypoints=[np.zeros((25, 3)), np.ones((25, 3))]), "keypoints[0]", "no detected keypoints"),
        (dict(keypoints=[np.full((25, 3), np.nan), np.ones((25, 3))]), "keypoints[0]", "NaN"),
        (dict(keypoints=[np.ones((17, 3)), np.ones((25, 3))]), "keypoints[0]", "expected (25, 3)"),
        (dict(region_pairs=[[3, 75]]), "region_pairs", "unknown region id 75"),
        (dict(facet_pairs=[[-1, 2]]), "facet_pairs", "unknown face id -1"),
        (dict(layout="body18"), "layout", "unknown keypoint layout"),
        (dict(keypoints=[np.ones((25, 3))]), "keypoints", "at least 2 people"),
    ],
)
def test_bad_inputs_raise_clear_errors(changes, field, text):
    with pytest.raises(ContactLabError) as info:
        _problem(**changes).checked(75, 27420)
    assert info.value.field == field and text in str(info.value)


def test_default_camera():
    cam = Camera.default(1000, 500)
    assert cam.cx == 500 and cam.cy == 250
    assert cam.fx == pytest.approx(1000 / (2 * np.tan(np.radians(30))))
    point = torch.tensor([[0.5, -0.25, 2.0]])
    assert torch.allclose(cam.project(point), torch.tensor([[500 + cam.fx * 0.25, 250 - cam.fy * 0.125]]))


def test_hinge_stops_the_pull_within_the_tolerance():
    distances = torch.tensor([0.005, 0.02, 0.05], requires_grad=True)
    pulled = terms.hinge(distances, 0.03)
    assert pulled.detach().tolist() == pytest.approx([0.0, 0.0, 0.02])
    pulled.sum().backward()
    assert distances.grad.tolist() == [0.0, 0.0, 1.0]  # no pull on a pair already within 3 cm
    assert torch.equal(terms.hinge(distances, 0.0), distances)


def test_soft_excess_is_quadratic_below_its_scale_and_linear_beyond():
    excess = torch.tensor([0.0, 0.002, 0.005, 0.02], requires_grad=True)
    cost = terms.soft_excess(excess, 0.005)
    assert cost.detach().tolist() == pytest.approx([0.0, 0.0004, 0.0025, 0.0175])
    cost.sum().backward()
    assert excess.grad.tolist() == pytest.approx([0.0, 0.4, 1.0, 1.0])  # a grazing vertex pushes gently
    assert torch.equal(terms.soft_excess(excess, 0.0), excess)


def test_contact_and_facet_tolerances_zero_the_terms_of_nearby_regions(anny):
    from contactlab.fit.config import FitConfig
    from contactlab.fit.fitter import Fitter, model_regions

    params = anny.neutral_params(2)
    params.transl[1, 0] = 1.5  # side by side, B on A's left (+x)
    with torch.no_grad():
        vertices = anny.forward(params).vertices
    regions = model_regions(anny)
    mean_x = [[float(vertices[p, np.asarray(r), 0].mean()) if len(r) else np.nan for r in regions] for p in range(2)]
    region_a, region_b = int(np.nanargmax(mean_x[0])), int(np.nanargmin(mean_x[1]))  # the facing sides
    first = np.asarray(anny.faces)[:, 0]
    face_a, face_b = int(np.argmax(vertices[0, first, 0].numpy())), int(np.argmin(vertices[1, first, 0].numpy()))
    keypoints = np.tile([320.0, 240.0, 1.0], (25, 1))  # not used: the terms are evaluated on given vertices
    problem = FitProblem(keypoints=[keypoints, keypoints.copy()], camera=Camera.default(640, 480),
                         region_pairs=np.array([[region_a, region_b]]),
                         facet_pairs=np.array([[face_a, face_b]]), init_params=params)
    untolerant = FitConfig(contact_tolerance=0.0, facet_tolerance=0.0)
    values = Fitter(anny, problem, untolerant, region_vertices=regions)._term_values(vertices, params)
    contact, facets = float(values["contact"]), float(values["facets"])
    assert contact > 0.0 and facets > 0.0
    config = FitConfig(contact_tolerance=contact / 2, facet_tolerance=facets + 0.005)
    values = Fitter(anny, problem, config, region_vertices=regions)._term_values(vertices, params)
    assert float(values["contact"]) == pytest.approx(contact / 2, rel=1e-5)  # pulled only by what exceeds the tolerance
    assert float(values["facets"]) == 0.0


def test_region_contact_is_the_full_region_distance_and_follows_the_bodies(anny):
    from contactlab.fit import metrics
    from contactlab.fit.fitter import model_regions

    params = anny.neutral_params(2)
    params.transl[1, 0] = 0.6
    with torch.no_grad():
        vertices = anny.forward(params).vertices
    regions = model_regions(anny)
    pairs = np.array([[r, r] for r in range(0, 75, 7)])
    contact = terms.RegionContact(regions, pairs, [[0, 1]] * len(pairs), candidates=4, refresh=3)
    want = metrics.region_distances(vertices[0].numpy(), vertices[1].numpy(), pairs, regions)
    assert np.allclose(contact(vertices).numpy(), want, atol=1e-5)
    subsets = terms.people_region_distances(vertices, torch.tensor([[0, 1]] * len(pairs)), torch.as_tensor(pairs),
                                            terms.RegionSets(regions))
    assert (subsets.numpy() >= want - 1e-6).all() and (subsets.numpy() > want + 1e-3).any()  # sparse subsets overstate
    moved = vertices.clone()
    moved[1] -= torch.tensor([0.05, 0.0, 0.0])  # B 5 cm nearer, between refreshes
    moved.requires_grad_(True)
    distances = contact(moved)
    assert (distances.detach().numpy() < want).all()
    distances.sum().backward()
    assert moved.grad[1, :, 0].sum() > 0  # descending it moves B (at +x) towards A


@pytest.mark.parametrize("field, value", [("contact_regions", "ful"), ("penetration_test", "exact")])
def test_an_unknown_fit_option_value_names_its_field(field, value):
    from contactlab.fit.config import FitConfig

    with pytest.raises(ContactLabError, match=f"{field} '{value}' is not one of") as caught:
        FitConfig(**{field: value})
    assert caught.value.field == field
    assert FitConfig(**{field: FitConfig.CHOICES[field][-1]})  # the allowed values still build
