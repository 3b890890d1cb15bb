"""The choice between a group's finished starts (fit.starts): outcomes first, the weighted loss within a margin."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from contactlab.fit.starts import SELECTION, StartQuality, choose_start, start_quality


def _quality(contact, deepest=0.0, inside=0):
    return StartQuality(list(contact), [], inside, deepest, [0.01, 0.01])


def test_the_start_meeting_more_contacts_wins_within_the_margin_the_lowest_criterion_beyond_it():
    met, missed = _quality([0.01, 0.02, 0.03]), _quality([0.01, 0.09, 0.12])
    assert choose_start([1.0, 0.8], [met, missed]) == 0  # the loss alone would keep the second
    far = 1.0 / (1.0 + SELECTION.margin) * 0.9
    assert choose_start([1.0, far], [met, missed]) == 1  # too far behind: the criterion decides
    # the same contacts met: no deep overlap outside contact first, then the criterion
    assert choose_start([1.0, 0.8], [met, _quality([0.01, 0.02, 0.03], deepest=0.02, inside=40)]) == 0
    assert choose_start([1.0, 0.8], [met, _quality([0.01, 0.02, 0.04], deepest=0.005, inside=3)]) == 1
    assert choose_start([np.inf, 0.5], [met, missed]) == 1  # a start without a criterion never wins
    # a gross overlap outside contact loses whatever its contacts
    sunk = _quality([0.01, 0.02, 0.03], deepest=SELECTION.deep_veto + 0.005, inside=90)
    assert choose_start([0.8, 1.0], [sunk, _quality([0.01, 0.02, 0.09], deepest=0.012)]) == 1


def _scene(anny):
    from fit_scene import make_scene, stand_in_regions

    regions, vertex_region = stand_in_regions(anny)
    return make_scene(anny, regions, vertex_region, seed=1), regions


def test_the_start_in_contact_is_kept_where_the_weighted_loss_keeps_the_one_that_drifted_apart(anny):
    """Two finished starts of one problem: the bodies touching as annotated, and person B 15 cm away
    where its keypoints put it. With a contact weight the keypoints outweigh, the loss prefers the one
    apart; the selection keeps the one that meets the annotated contacts."""
    from contactlab.fit.fitter import Fitter, chosen_start
    from contactlab.fit.problem import FitProblem
    from fit_scene import short_config

    scene, regions = _scene(anny)
    apart = scene.truth.detach()
    apart.transl[1, 0] += 0.15
    with torch.no_grad():
        projected = scene.camera.project(anny.keypoints(anny.forward(apart).vertices, "body25"))
    keypoints = [np.concatenate([projected[p].numpy(), np.ones((len(projected[p]), 1))], 1) for p in range(2)]
    config = dataclasses.replace(short_config(2, 2), penetration_ramp=0, contact_tolerance=0.0)  # the full pull: the 15 cm gap costs
    for stage in config.stages:
        stage.lr = 0.0  # each start stays where it was put
    fitters = []
    for start in (scene.truth.detach(), apart):
        problem = FitProblem(keypoints=keypoints, camera=scene.camera, region_pairs=scene.region_pairs,
                             facet_pairs=scene.facet_pairs, init_params=start, weights={"contact": 0.1, "facets": 0.1})
        fitter = Fitter(anny, problem, config, region_vertices=regions)
        fitter.run()
        fitters.append(fitter)
    touching, drifted = fitters
    assert drifted.final_criterion < touching.final_criterion <= drifted.final_criterion * (1 + SELECTION.margin)
    with torch.no_grad():
        qualities = [start_quality(anny, f.problem, anny.forward(f.params).vertices, regions) for f in fitters]
    assert max(qualities[0].contact_m) < 0.05 < min(qualities[1].contact_m)  # measured on the bodies
    assert chosen_start(anny, fitters) is touching


def test_the_kept_start_is_posed_once_and_its_result_is_of_its_best_iterate(anny, monkeypatch):
    """chosen_start poses every finished start; the kept one's result() reuses those bodies (no second
    forward) and its metrics are those of its best iterate's parameters, as before."""
    from contactlab.fit.fitter import Fitter, chosen_start
    from contactlab.fit.metrics import fit_summary
    from contactlab.fit.problem import FitProblem
    from fit_scene import short_config

    scene, regions = _scene(anny)
    fitters = []
    for shift in (0.0, 0.1):
        start = scene.truth.detach()
        start.transl[1, 0] += shift
        problem = FitProblem(keypoints=scene.keypoints, camera=scene.camera, region_pairs=scene.region_pairs,
                             facet_pairs=scene.facet_pairs, init_params=start)
        fitter = Fitter(anny, problem, dataclasses.replace(short_config(2, 2), penetration_ramp=0), region_vertices=regions)
        fitter.advance(None)  # done, with a best iterate
        fitters.append(fitter)
    kept = chosen_start(anny, fitters)
    with torch.no_grad():
        expected = fit_summary(anny, anny.forward(kept.params).vertices, kept.problem, regions)
    forwards = []
    monkeypatch.setattr(anny, "forward", lambda params: forwards.append(params) or pytest.fail("posed again"))
    result = kept.result()
    assert not forwards and result.params is kept.params
    assert result.metrics == expected


def test_a_depth_order_start_puts_a_smaller_body_in_contact_near_the_front_one_not_at_its_own_depth_guess(anny):
    """A child beside an adult: its torso is short, so its depth from the neutral body's torso is far
    too great (the synthetic child and adult started 1.5 m behind); a (front, back) start caps the gap."""
    from contactlab.fit.camera import Camera
    from contactlab.fit.init import DEPTH_ORDER_GAP, DEPTH_ORDER_MAX_GAP, initial_params, orientation_from_yaw

    camera = Camera.default(800, 800)
    bodies = anny.neutral_params(2)
    bodies.global_orient[:] = orientation_from_yaw(0.0).float()
    bodies.transl[:, 2] = 4.0
    bodies.transl[:, 0] = torch.tensor([-0.4, 0.4])
    with torch.no_grad():
        kp = camera.project(anny.keypoints(anny.forward(bodies).vertices, "body25")).numpy()
    centre = kp[1].mean(0)
    kp[1] = centre + 0.6 * (kp[1] - centre)  # person 1 looks 0.6 x the size at the same depth
    keypoints = [np.concatenate([k, np.ones((25, 1))], 1) for k in kp]
    guessed = initial_params(anny, keypoints, ["body25"] * 2, camera).transl[:, 2]
    assert guessed[1] - guessed[0] > 2.0  # each person's own guess: 6.7 m against 4
    behind = initial_params(anny, keypoints, ["body25"] * 2, camera, depth_order=((0, 1),)).transl[:, 2]
    assert behind[0] == pytest.approx(float(guessed[0]))
    assert behind[1] - behind[0] == pytest.approx(DEPTH_ORDER_MAX_GAP, abs=1e-4)
    in_front = initial_params(anny, keypoints, ["body25"] * 2, camera, depth_order=((1, 0),)).transl[:, 2]
    assert DEPTH_ORDER_GAP - 1e-4 <= in_front[0] - in_front[1] <= DEPTH_ORDER_MAX_GAP + 1e-4


def _joints(head_yaw: float, tilt: float = 0.0) -> torch.Tensor:
    """COCO-17 joints of an upright torso (y up, left towards +x), the ears turned by ``head_yaw`` about
    the spine, the whole body then tilted by ``tilt`` about z (the measure is about the torso's own axis)."""
    j = torch.zeros(17, 3, dtype=torch.float64)
    j[5], j[6] = torch.tensor([0.2, 0.5, 0.0]), torch.tensor([-0.2, 0.5, 0.0])  # shoulders
    j[11], j[12] = torch.tensor([0.12, 0.0, 0.0]), torch.tensor([-0.12, 0.0, 0.0])  # hips
    c, s = np.cos(head_yaw), np.sin(head_yaw)
    j[3], j[4] = torch.tensor([0.08 * c, 0.7, -0.08 * s]), torch.tensor([-0.08 * c, 0.7, 0.08 * s])  # ears
    ct, st = np.cos(tilt), np.sin(tilt)
    rotation = torch.tensor([[ct, -st, 0.0], [st, ct, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    return (j @ rotation.T)[None]


def test_head_turn_is_the_ears_axis_against_the_hips_axis_about_the_torso():
    from contactlab.fit.starts import head_turns

    for yaw in (0.0, 0.6, 1.5, 2.4, 3.0):
        assert head_turns(_joints(yaw))[0] == pytest.approx(yaw, abs=1e-6)
        assert head_turns(_joints(yaw, tilt=0.5))[0] == pytest.approx(yaw, abs=1e-6)  # a leaning body alike
    assert head_turns(_joints(-1.0))[0] == pytest.approx(1.0, abs=1e-6)  # either way round


def test_a_head_turned_past_the_veto_loses_whatever_its_contacts_and_only_with_the_veto_set():
    turned = dataclasses.replace(_quality([0.01, 0.02, 0.03]), head_turn=[0.3, 2.5])
    straight = dataclasses.replace(_quality([0.01, 0.09, 0.12]), head_turn=[0.3, 0.4])
    assert choose_start([0.8, 1.0], [turned, straight]) == 0  # default: not weighed
    veto = dataclasses.replace(SELECTION, head_turn_veto=2.1)
    assert choose_start([0.8, 1.0], [turned, straight], veto) == 1
    assert choose_start([0.8, 1.0], [turned, dataclasses.replace(straight, head_turn=[2.2, 0.4])], veto) == 0


def test_a_second_look_stops_the_starts_still_behind_then(anny):
    """StartPruning.again: every start survives the first look (a margin nothing exceeds), at the second
    only the best goes on; the others end at that step."""
    from contactlab.fit.fitter import StartPruning, fit_from_best_start, plausible_starts
    from contactlab.fit.problem import FitProblem
    from fit_scene import short_config

    scene, regions = _scene(anny)
    problem = FitProblem(keypoints=scene.keypoints, camera=scene.camera, region_pairs=scene.region_pairs,
                         facet_pairs=scene.facet_pairs)
    starts = len(plausible_starts(anny, problem))
    assert starts >= 2
    events = []
    config = dataclasses.replace(short_config(10, 6), limb_starts=False)  # the rest starts only
    fit_from_best_start(anny, problem, config, region_vertices=regions, callback=events.append,
                        pruning=StartPruning(after=4, since=0, margin=1e9, again=8, again_margin=0.0, twins=None))
    steps = {s: max(e.iteration for e in events if e.start == s) for s in {e.start for e in events}}
    assert sorted(steps.values()) == [8] * (starts - 1) + [16]


def test_a_limb_start_points_the_seen_limb_segments_along_their_keypoints(anny):
    """FitProblem.limb_start: the start's projected upper and lower limb segments run along the keypoints'
    2D segments; a segment whose keypoint is not seen stays at rest; without it every limb is at rest."""
    from contactlab.body.keypoints import BODY25
    from contactlab.fit.init import initial_params

    scene, _ = _scene(anny)
    names = anny.pose_joint_names
    posed = scene.truth.detach()
    posed.body_pose[:, names.index("lowerarm01.L"), 0] = -1.2  # elbows bent, knees bent, an arm raised
    posed.body_pose[:, names.index("lowerleg01.R"), 0] = 1.0
    posed.body_pose[:, names.index("upperarm01.R"), 1] = 0.8
    with torch.no_grad():
        pixels = scene.camera.project(anny.keypoints(anny.forward(posed).vertices, "body25")).numpy()
    keypoints = [np.concatenate([pixels[p], np.ones((len(pixels[p]), 1))], 1) for p in range(2)]
    keypoints[1][BODY25.index("right_wrist"), 2] = 0.0  # person 1's right forearm unseen
    rest = initial_params(anny, keypoints, ["body25"] * 2, scene.camera)
    limbs = initial_params(anny, keypoints, ["body25"] * 2, scene.camera, limbs=True)
    assert float(rest.body_pose.abs().max()) == 0.0
    assert float(limbs.body_pose[1, names.index("lowerarm01.R")].abs().max()) == 0.0
    assert float(limbs.body_pose[1, names.index("upperarm01.R")].abs().max()) > 0.0
    with torch.no_grad():
        heads = [anny.forward(p).joints for p in (rest, limbs)]  # bone heads in the camera frame
    labels = list(anny.bone_labels)
    rest_cosines = []
    for bone, end, start_kp, end_kp in (("upperarm01.L", "lowerarm01.L", "left_shoulder", "left_elbow"),
                                        ("lowerarm01.L", "wrist.L", "left_elbow", "left_wrist"),
                                        ("upperarm01.R", "lowerarm01.R", "right_shoulder", "right_elbow"),
                                        ("upperleg01.L", "lowerleg01.L", "left_hip", "left_knee"),
                                        ("lowerleg01.R", "foot.R", "right_knee", "right_ankle")):
        for p in range(2):
            target = keypoints[p][BODY25.index(end_kp), :2] - keypoints[p][BODY25.index(start_kp), :2]
            # the segment's direction facing the camera (x, y), which the start turns along the 2D segment
            at_rest, turned = (np.asarray(h[p, labels.index(end), :2] - h[p, labels.index(bone), :2]) for h in heads)
            cos = lambda u: float(u @ target / (np.linalg.norm(u) * np.linalg.norm(target)))
            assert cos(turned) > 0.95, (bone, p)  # within ~18 degrees: bone heads are not the keypoints
            rest_cosines.append(cos(at_rest))
    assert min(rest_cosines) < 0.9  # some segment of the scene is far from its rest direction


def test_each_depth_order_start_is_tried_with_its_limbs_at_rest_and_along_the_keypoints(anny):
    """FitConfig.limb_starts doubles a pair's depth-order starts (FitProblem.limb_start); at
    StartPruning.twins, of two starts differing only in their limbs the one scoring higher stops."""
    from contactlab.fit.fitter import _better_twins, advance_together, group_starts, plausible_starts
    from contactlab.fit.problem import FitProblem
    from fit_scene import short_config

    scene, regions = _scene(anny)
    problem = FitProblem(keypoints=scene.keypoints, camera=scene.camera, region_pairs=scene.region_pairs,
                         facet_pairs=scene.facet_pairs)
    orders = [s for s in plausible_starts(anny, problem) if not s[0]]
    fitters = group_starts(anny, problem, short_config(4, 2), regions)
    limb = [f for f in fitters if f.problem.limb_start]
    assert len(limb) == len(orders) > 0
    assert len(group_starts(anny, problem, dataclasses.replace(short_config(4, 2), limb_starts=False), regions)) \
        == len(fitters) - len(limb)
    assert len(group_starts(anny, dataclasses.replace(problem, init_params=scene.truth), short_config(4, 2), regions)) == 1
    advance_together(fitters, 3)
    kept = _better_twins(fitters, 0)
    assert len(kept) == len(fitters) - len(limb)
    for fitter in limb:
        twin = next(f for f in fitters if not f.problem.limb_start and f.problem.depth_order == fitter.problem.depth_order)
        better = fitter if fitter.lowest_criterion(0) < twin.lowest_criterion(0) else twin
        assert better in kept and ({fitter, twin} - {better}).isdisjoint(kept)
