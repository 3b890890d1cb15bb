"""The objective of issue 10: full-mesh overlap term, natural pose without keypoints,
hints, several persons in one problem, derived neck / mid-hip."""

from __future__ import annotations

import numpy as np
import pytest
import roma
import torch

from contactlab.body.keypoints import BODY25, coco17_to_body25, with_derived_points
from contactlab.fit import metrics, terms
from contactlab.fit.camera import Camera
from contactlab.fit.init import initial_params, orientation_from_yaw
from contactlab.fit.priors import natural_pose
from contactlab.fit.problem import FitProblem
from contactlab.errors import ContactLabError

I = {name: i for i, name in enumerate(BODY25)}


def _two_bodies(anny, gap: float):
    params = anny.neutral_params(2)
    params.transl[1, 0] = gap
    with torch.no_grad():
        return anny.forward(params).vertices


def test_surface_overlap_is_zero_apart_and_pushes_overlapping_bodies_apart(anny):
    faces = torch.as_tensor(np.asarray(anny.faces))
    apart = _two_bodies(anny, 2.5)
    overlap = terms.SurfaceOverlap([(0, 1)], {}, faces, radius=0.05, allowance=0.01, clearance=0.0, refresh=1)
    value, count = overlap(apart)
    assert float(value) == 0.0 and count == 0
    params = anny.neutral_params(2)
    params.transl[1, 0] = 0.3
    transl = params.transl.clone().requires_grad_(True)
    value, count = overlap(anny.forward(params.replace(transl=transl)).vertices)
    assert count > 0 and float(value.detach()) > 0
    value.backward()
    assert transl.grad[1, 0] < 0 < transl.grad[0, 0]  # descending the gradient moves B right, A left


def test_overlap_is_allowed_inside_annotated_regions_only(anny):
    faces = torch.as_tensor(np.asarray(anny.faces))
    vertices = _two_bodies(anny, 0.3)
    strict = terms.SurfaceOverlap([(0, 1)], {}, faces, 0.05, 0.01, 0.0, 1)
    everywhere = {(0, 1): np.ones(anny.num_vertices, bool), (1, 0): np.ones(anny.num_vertices, bool)}
    soft = terms.SurfaceOverlap([(0, 1)], everywhere, faces, 0.05, 0.01, 0.0, 1)
    assert float(soft(vertices)[0]) < float(strict(vertices)[0])


def test_surface_overlap_reports_the_deepest_depth_outside_the_annotated_regions(anny):
    faces = torch.as_tensor(np.asarray(anny.faces))
    vertices = _two_bodies(anny, 0.3)
    strict = terms.SurfaceOverlap([(0, 1)], {}, faces, 0.05, 0.01, 0.0, 1)
    strict(vertices)
    assert 0.005 < strict.deepest_outside < 0.05
    everywhere = {(0, 1): np.ones(anny.num_vertices, bool), (1, 0): np.ones(anny.num_vertices, bool)}
    soft = terms.SurfaceOverlap([(0, 1)], everywhere, faces, 0.05, 0.01, 0.0, 1)
    soft(vertices)
    assert soft.deepest_outside == 0.0  # every vertex in an annotated region: nothing outside


def test_best_key_is_the_criterion_up_to_the_knee_and_grows_with_the_depth_beyond():
    from contactlab.fit.config import FitConfig

    config = FitConfig(best_deep_knee=0.006, best_deep_scale=0.02)
    assert config.best_key(0.3, 0.0) == config.best_key(0.3, 0.006) == 0.3
    assert config.best_key(0.3, 0.016) == pytest.approx(0.45)
    assert config.best_key(0.2, 0.016) < config.best_key(0.3, 0.016)


def test_the_best_iterate_minimises_the_key_over_the_last_stage(anny):
    """The kept iterate is the last stage's step of least FitConfig.best_key (criterion and the loss's
    deepest depth outside contact, both recorded in the history)."""
    import dataclasses

    from fit_scene import make_scene, perturbed_problem, short_config, stand_in_regions

    from contactlab.fit.fitter import Fitter

    regions, vertex_region = stand_in_regions(anny)
    scene = make_scene(anny, regions, vertex_region, seed=1)
    config = dataclasses.replace(short_config(4, 8), penetration_ramp=0)
    fitter = Fitter(anny, perturbed_problem(scene, anny, seed=2), config, region_vertices=regions)
    fitter.run()
    last = [h for h in fitter.history if h["stage"] == len(config.stages) - 1]
    keys = [config.best_key(h["criterion"], h["deepest_outside"]) for h in last]
    assert any(h["deepest_outside"] > 0 for h in fitter.history)
    assert fitter._best[2] == min(keys) and fitter.final_criterion == last[int(np.argmin(keys))]["criterion"]


def test_full_mesh_penetration_metric_both_directions_and_outside_contact(anny):
    from contactlab.annotate.regions import load_region_scheme

    apart = _two_bodies(anny, 2.5)
    assert not metrics.penetration_depths(apart, anny.faces).any()
    depths = metrics.penetration_depths(_two_bodies(anny, 0.3), anny.faces)
    assert (depths[0] > 0).sum() > 10 and (depths[1] > 0).sum() > 10  # both directions
    scheme = load_region_scheme("anny")
    touched = np.unique(scheme.vertex_region[depths[0] > 0])
    pairs = np.stack([touched, touched], 1)
    outside = metrics.outside_contact(depths, pairs, scheme.vertex_region)
    assert not outside[0].any() and (outside <= depths).all()


def test_penetration_depth_is_the_distance_to_the_other_surface_not_to_its_nearest_vertex(anny):
    import trimesh
    from scipy.spatial import cKDTree

    vertices = np.asarray(_two_bodies(anny, 0.3), dtype=np.float64)
    faces = np.asarray(anny.faces)
    depths = metrics.penetration_depths(vertices, faces)
    inside = np.flatnonzero(depths[0] > 0)[::25]  # a sample, against every face of the other body
    points, corners = vertices[0][inside], vertices[1][faces]
    exact = [np.linalg.norm(p - trimesh.triangles.closest_point(corners, np.repeat(p[None], len(corners), 0)), axis=1).min()
             for p in points]
    assert np.allclose(depths[0, inside], exact, rtol=0, atol=1e-6)  # the nearest triangle found in float32
    to_vertex = cKDTree(vertices[1]).query(points)[0]
    assert (depths[0, inside] <= to_vertex + 1e-12).all() and (depths[0, inside] < to_vertex - 1e-4).mean() > 0.5


def test_surface_distances_of_points_off_one_triangle():
    vertices = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5]])
    faces = np.array([[0, 1, 2]])
    points = np.array([[0.2, 0.2, 0.3], [2.0, 0.0, 0.0], [0.5, 0.5, 1.0]])
    bound = np.linalg.norm(points[:, None] - vertices[None, :3], axis=-1).min(1)
    got = metrics.surface_distances(points, vertices, faces, bound)
    assert np.allclose(got, [0.3, 1.0, 1.0])


def test_vitpose_neck_and_mid_hip_are_derived():
    kp = np.zeros((25, 3))
    kp[I["left_shoulder"]] = (110, 100, 0.9)
    kp[I["right_shoulder"]] = (90, 100, 0.8)
    kp[I["left_hip"]] = (108, 160, 0.7)
    kp[I["right_hip"]] = (92, 160, 0.6)
    out = with_derived_points(kp)
    assert np.allclose(out[I["neck"]], (100, 100, 0.8)) and np.allclose(out[I["mid_hip"]], (100, 160, 0.6))
    coco = kp[[I[n] for n in ("nose", "left_eye")]]  # unrelated rows stay
    assert coco.shape == (2, 3)
    assert np.allclose(with_derived_points(out), out)  # present points are kept


def test_vitpose_start_depth_matches_body25(anny):
    camera = Camera.default(800, 800)
    truth = anny.neutral_params(1)
    truth.global_orient[:] = orientation_from_yaw(0.0).float()
    truth.transl[0, 2] = 5.0
    with torch.no_grad():
        body25 = camera.project(anny.keypoints(anny.forward(truth).vertices, "body25"))[0].numpy()
    full = np.concatenate([body25, np.ones((25, 1))], 1)
    vit = full.copy()
    vit[[I["neck"], I["mid_hip"]]] = 0
    starts = [initial_params(anny, [k, k], ["body25"] * 2, camera) for k in (full, vit)]
    assert abs(float(starts[0].transl[0, 2] - starts[1].transl[0, 2])) < 0.1 * 5.0


def test_legs_without_keypoints_are_held_natural_and_seated_knees_bend(anny):
    names = anny.pose_joint_names
    kp = np.zeros((25, 3))
    for name, xy in {"neck": (100, 100), "left_shoulder": (115, 100), "right_shoulder": (85, 100),
                     "left_hip": (110, 160), "right_hip": (90, 160), "mid_hip": (100, 160),
                     "left_elbow": (120, 130), "right_elbow": (80, 130)}.items():
        kp[I[name]] = (*xy, 0.9)
    evidence, target = natural_pose(names, kp)
    shin = names.index("lowerleg01.L")
    assert evidence[names.index("upperarm01.L")] == 1.0 and evidence[shin] == 0.0
    assert target[shin, 0] == 0.0  # no knee seen: standing
    kp[I["left_knee"]] = (125, 165, 0.9)  # knee about level with the hip: seated
    evidence, target = natural_pose(names, kp)
    assert evidence[names.index("upperleg01.L")] == 1.0 and target[shin, 0] > 1.0


def test_facing_and_depth_hints_change_the_start(anny):
    camera = Camera.default(800, 800)
    truth = anny.neutral_params(2)
    truth.global_orient[:] = orientation_from_yaw(0.0).float()
    truth.transl[:, 2] = torch.tensor([4.0, 4.2])
    truth.transl[:, 0] = torch.tensor([-0.3, 0.3])
    with torch.no_grad():
        kp = camera.project(anny.keypoints(anny.forward(truth).vertices, "body25"))
    keypoints = [np.concatenate([kp[p].numpy(), np.ones((25, 1))], 1) for p in range(2)]
    plain = initial_params(anny, keypoints, ["body25"] * 2, camera)
    hinted = initial_params(anny, keypoints, ["body25"] * 2, camera, flip_facing=(1,), depth_order=((1, 0),))
    relative = roma.rotvec_to_rotmat(plain.global_orient[1]).T @ roma.rotvec_to_rotmat(hinted.global_orient[1])
    assert abs(float(roma.rotmat_to_rotvec(relative).norm()) - np.pi) < 0.05
    assert torch.allclose(plain.global_orient[0], hinted.global_orient[0])
    assert plain.transl[1, 2] > plain.transl[0, 2] and hinted.transl[1, 2] < hinted.transl[0, 2] - 0.2


def test_problem_of_several_people_checks_person_indices():
    kp = np.zeros((25, 3))
    kp[0] = (10, 10, 1)
    base = dict(keypoints=[kp, kp, kp], camera=Camera.default(100, 100), region_pairs=[(1, 2), (3, 4)])
    checked = FitProblem(**base, region_people=[(0, 1), (1, 2)]).checked(75, 100)
    assert checked.person_pairs() == [(0, 1), (1, 2)]
    # a pair named in either order is one pair: tested once, its depth order tried once
    reversed_ = FitProblem(**base, region_people=[(1, 0), (2, 1)]).checked(75, 100)
    assert reversed_.person_pairs() == [(0, 1), (1, 2)]
    with pytest.raises(ContactLabError, match="two different values"):
        FitProblem(**base, region_people=[(0, 0), (1, 2)]).checked(75, 100)
    with pytest.raises(ContactLabError, match="one per pair"):
        FitProblem(**base, region_people=[(0, 1)]).checked(75, 100)


@pytest.mark.parametrize("missing", ["left_shoulder", "right_shoulder"])
def test_profile_start_keeps_its_turn_when_a_shoulder_is_missing(anny, missing):
    # a person seen in profile with one shoulder undetected: the hips give the turn
    # (it used to be taken for a frontal view, 70-90 degrees off)
    camera = Camera.default(800, 800)
    truth = anny.neutral_params(1)
    truth.global_orient[:] = orientation_from_yaw(np.radians(80.0)).float()
    truth.transl[0, 2] = 4.0
    with torch.no_grad():
        kp = camera.project(anny.keypoints(anny.forward(truth).vertices, "body25"))[0].numpy()
    kp = np.concatenate([kp, np.ones((25, 1))], 1)
    kp[I[missing]] = 0
    start = initial_params(anny, [kp], ["body25"], camera)
    relative = roma.rotvec_to_rotmat(truth.global_orient[0].double()).T @ roma.rotvec_to_rotmat(start.global_orient[0].double())
    assert np.degrees(float(roma.rotmat_to_rotvec(relative).norm())) < 25.0


def test_surface_overlap_depths_use_the_full_mesh_normals_of_the_nearest_vertices(anny):
    """The per-match face tables (fixed between KD-tree refreshes) give the depth of the definition:
    behind the tangent plane of the nearest vertex, with the mesh's area-weighted normal there."""
    faces = torch.as_tensor(np.asarray(anny.faces))
    params = anny.neutral_params(2)
    params.transl[1, 0] = 0.3
    params.body_pose[:] = 0.2 * torch.randn(params.body_pose.shape, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        start = anny.forward(params).vertices
    overlap = terms.SurfaceOverlap([(0, 1)], {}, faces, 0.05, 0.01, 0.0, refresh=8)
    overlap(start)  # matches made here, kept for the next calls
    moved = start + 0.01 * torch.randn(start.shape, generator=torch.Generator().manual_seed(1))
    value, count = overlap(moved)
    expected, expected_count = moved.new_zeros(()), 0
    for (a, b), (points, nearest, limit, *_) in overlap._matches.items():
        normals = terms.vertex_normals(moved[b], faces)[nearest]
        excess = torch.relu(-((moved[a, points] - moved[b, nearest]) * normals).sum(-1) - limit)
        expected, expected_count = expected + excess.sum(), expected_count + int((excess > 0).sum())
    assert expected_count > 0 and abs(count - expected_count) <= 1  # a vertex at 0 excess may round either way
    assert torch.allclose(value, expected, rtol=1e-4)


def test_the_pose_prior_ramp_weighs_the_prior_more_at_first_on_a_cold_start_only(anny):
    """FitConfig.pose_prior_start x the prior's weight at a cold start's step 0, falling geometrically to 1 x at
    pose_prior_ramp steps (the best iterate is not taken while it runs); a warm start has no ramp."""
    import dataclasses

    from fit_scene import make_scene, perturbed_problem, short_config, stand_in_regions

    from contactlab.fit.fitter import Fitter

    regions, vertex_region = stand_in_regions(anny)
    problem = perturbed_problem(make_scene(anny, regions, vertex_region, seed=1), anny, seed=2)
    base = dataclasses.replace(short_config(4, 3), penetration_ramp=0)
    weight = base.stages[0].weights["pose_prior"]
    firsts = {}
    for warm in (False, True):
        for start in (1.0, 50.0):
            config = dataclasses.replace(base, pose_prior_start=start, pose_prior_ramp=4)
            started = problem if warm else dataclasses.replace(problem, init_params=None)  # None: from the keypoints
            fitter = Fitter(anny, started, config, region_vertices=regions)
            fitter.run()
            firsts[warm, start] = fitter.history[1]  # step 0 is at rest (no prior); both make the same first step
            if not warm and start == 50.0:
                assert fitter._prior_ramp() == 1.0
                assert fitter.final_criterion in [h["criterion"] for h in fitter.history[4:]]
    cold_1, cold_50 = firsts[False, 1.0], firsts[False, 50.0]
    assert cold_1["pose_prior"] == pytest.approx(cold_50["pose_prior"]) and cold_1["pose_prior"] > 0
    ramp = 50.0 ** (1.0 - 1 / 4)  # at step 1 of 4
    assert cold_50["total"] - cold_1["total"] == pytest.approx((ramp - 1.0) * weight * cold_1["pose_prior"], rel=1e-3)
    assert firsts[True, 50.0]["total"] == pytest.approx(firsts[True, 1.0]["total"])
