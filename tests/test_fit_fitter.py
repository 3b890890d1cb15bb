"""The streaming Fitter: progress events, cancellation, restart, determinism, accuracy."""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest
import roma
import torch

from contactlab.fit import metrics
from contactlab.fit.config import FitConfig
from contactlab.fit.fitter import Fitter
from contactlab.fit.init import initial_params
from fit_scene import make_scene, perturbed_problem, stand_in_regions


@pytest.fixture(scope="module")
def regions(anny):
    return stand_in_regions(anny)


@pytest.fixture(scope="module")
def scene(anny, regions):
    return make_scene(anny, *regions, seed=1)


def _fitter(anny, scene, regions, **problem_changes):
    problem = perturbed_problem(scene, anny, seed=0)
    for key, value in problem_changes.items():
        setattr(problem, key, value)
    return Fitter(anny, problem, region_vertices=regions[0])


def test_events_stream_at_the_chosen_rate(anny, scene, regions):
    config = FitConfig()
    for stage in config.stages:
        stage.max_steps, stage.min_steps = 6, 6
    fitter = Fitter(anny, perturbed_problem(scene, anny), config, region_vertices=regions[0])
    events = []
    result = fitter.run(events.append, every_n=4)
    assert [e.iteration for e in events] == [1, 4, 8, 12]
    assert events[-1].done and events[-1].reason == "max_steps" and result.iterations == 12
    assert events[0].vertices.shape == (2, anny.num_vertices, 3)
    assert {"keypoints", "contact", "facets", "total"} <= set(events[0].losses)
    assert "init_pose" in events[-1].losses and "init_pose" not in events[0].losses  # stage 2 only
    assert "shape" in events[0].losses and "shape" not in events[-1].losses  # stage 1 only
    assert len(result.history) == 12


def test_cancel_stops_within_one_step(anny, scene, regions):
    fitter = _fitter(anny, scene, regions)
    seen = []

    def callback(event):
        seen.append(event.iteration)
        if event.iteration == 3:
            fitter.cancel()

    result = fitter.run(callback)
    assert result.reason == "cancelled" and result.iterations == 3
    assert fitter.step() is None


def test_cancel_from_another_thread(anny, scene, regions):
    fitter = _fitter(anny, scene, regions)
    started = threading.Event()
    seen = []

    def callback(event):
        seen.append(event.iteration)
        started.set()

    worker = threading.Thread(target=fitter.run, args=(callback,))
    worker.start()
    assert started.wait(60)
    fitter.cancel()
    at_cancel = fitter.iteration
    worker.join(30)
    assert not worker.is_alive()
    assert fitter.iteration <= at_cancel + 1 and fitter.result().reason == "cancelled"


def test_restart_warm_starts_with_new_correspondences(anny, scene, regions):
    fitter = _fitter(anny, scene, regions)
    for _ in range(5):
        fitter.step()
    current = fitter.params
    new_problem = perturbed_problem(scene, anny)
    new_problem.init_params = None
    new_problem.region_pairs = scene.region_pairs[:1]
    fitter.restart(new_problem)
    event = fitter.step()
    assert event.iteration == 1 and event.stage == "stage1"
    assert torch.allclose(event.params.transl, current.transl)
    assert len(fitter.problem.region_pairs) == 1


def test_fit_is_deterministic(anny, scene, regions):
    runs = []
    for _ in range(2):
        fitter = _fitter(anny, scene, regions)
        for _ in range(4):
            fitter.step()
        runs.append(fitter.params)
    for name in ("transl", "body_pose", "shape", "global_orient"):
        assert torch.equal(getattr(runs[0], name), getattr(runs[1], name))


def test_initialisation_from_keypoints(anny, scene):
    start = initial_params(anny, scene.keypoints, ["body25", "body25"], scene.camera)
    depth_error = (start.transl[:, 2] - scene.truth.transl[:, 2]).abs() / scene.truth.transl[:, 2]
    assert (depth_error < 0.15).all(), depth_error
    relative = roma.rotvec_to_rotmat(start.global_orient).transpose(1, 2) @ roma.rotvec_to_rotmat(scene.truth.global_orient)
    angle = roma.rotmat_to_rotvec(relative).norm(dim=-1)
    assert (angle < 1.0).all(), angle  # faces the right way (yaw sign from the nose is approximate)
    with torch.no_grad():
        projected = scene.camera.project(anny.keypoints(anny.forward(start).vertices, "body25"))
    for p in range(2):
        assert np.nanmean(metrics.reprojection_errors(projected[p], scene.keypoints[p])) < 80


def test_initialisation_of_a_body_seen_from_behind(anny):
    from contactlab.fit.camera import Camera
    from contactlab.fit.init import orientation_from_yaw

    camera = Camera.default(800, 800)
    truth = anny.neutral_params(2)
    truth.global_orient[:] = orientation_from_yaw(np.pi).float()
    truth.transl[:, 2] = 4.0
    truth.transl[:, 0] = torch.tensor([-0.5, 0.5])
    with torch.no_grad():
        kp = camera.project(anny.keypoints(anny.forward(truth).vertices, "coco17"))
    keypoints = [np.concatenate([kp[p].numpy(), np.ones((17, 1))], 1) for p in range(2)]
    start = initial_params(anny, keypoints, ["coco17", "coco17"], camera)
    relative = roma.rotvec_to_rotmat(start.global_orient).transpose(1, 2) @ roma.rotvec_to_rotmat(truth.global_orient)
    assert (roma.rotmat_to_rotvec(relative).norm(dim=-1) < 0.3).all()
    assert torch.allclose(start.transl, truth.transl, atol=0.3)


def test_fit_from_perturbed_start_meets_contact_floor(anny, regions):
    for seed in (2, 3):
        scene = make_scene(anny, *regions, seed=seed)
        problem = perturbed_problem(scene, anny, seed=seed)
        start_error = _reprojection(anny, problem.init_params, scene)
        result = Fitter(anny, problem, region_vertices=regions[0]).run()
        distances = np.asarray(result.metrics["region_distances_m"])
        assert (distances < 0.05).mean() >= 0.8, distances
        assert np.mean(result.metrics["reprojection_px"]) < min(10.0, start_error / 2)


def _reprojection(anny, params, scene) -> float:
    with torch.no_grad():
        projected = scene.camera.project(anny.keypoints(anny.forward(params).vertices, "body25"))
    return float(np.mean([np.nanmean(metrics.reprojection_errors(projected[p], scene.keypoints[p])) for p in range(2)]))


def test_learning_rate_decays_over_each_stage(anny, scene, regions):
    from contactlab.fit.config import StageConfig

    stage = StageConfig("s", ("transl",), lr=0.03, max_steps=80, min_steps=40, weights={}, lr_final=0.2)
    rates = [stage.lr_at(n) for n in range(0, 81, 10)]
    assert rates[0] == pytest.approx(0.03) and rates[-1] == pytest.approx(0.006)
    assert all(a > b for a, b in zip(rates, rates[1:]))
    assert stage.lr_at(200) == pytest.approx(0.006)  # past the cap: the floor
    config = FitConfig()
    for s in config.stages:
        s.max_steps, s.min_steps, s.lr_final = 6, 6, 0.2
    fitter = Fitter(anny, perturbed_problem(scene, anny), config, region_vertices=regions[0])
    transl = next(g for g in fitter._optimizer.param_groups if g["name"] == "transl")
    seen, adam_step = [], fitter._optimizer.step
    fitter._optimizer.step = lambda: (seen.append(transl["lr"]), adam_step())  # the rate each step is made at
    for _ in range(9):
        fitter.step()
    first, second = config.stages
    assert seen[:6] == pytest.approx([first.lr_at(n) for n in range(6)])
    assert seen[6:] == pytest.approx([second.lr_at(n) for n in range(3)])  # a new stage starts at its own rate


def test_learning_rate_warms_up_over_the_first_steps_of_a_stage():
    from contactlab.fit.config import StageConfig

    stage = StageConfig("s", ("transl",), lr=0.03, max_steps=80, min_steps=40, weights={}, lr_warmup=10)
    rates = [stage.lr_at(n) for n in range(12)]
    assert rates[0] == pytest.approx(0.003)  # Adam's first steps move every component by about the rate
    assert all(a < b for a, b in zip(rates[:10], rates[1:10]))
    assert rates[9:] == pytest.approx([0.03] * 3)
    decayed = dataclasses.replace(stage, lr_final=0.2)
    assert decayed.lr_at(5) == pytest.approx(0.6 * dataclasses.replace(stage, lr_warmup=0, lr_final=0.2).lr_at(5))


def test_a_stage_scales_the_learning_rate_of_one_parameter(anny, scene, regions):
    from contactlab.fit.config import StageConfig

    stage = StageConfig("s", ("transl", "body_pose"), lr=0.03, max_steps=80, min_steps=40, weights={},
                        lr_final=0.2, lr_scale={"body_pose": 0.5})
    assert stage.lr_at(40, "body_pose") == pytest.approx(0.5 * stage.lr_at(40))
    assert stage.lr_at(40, "transl") == pytest.approx(stage.lr_at(40))  # not listed: the stage's rate
    config = FitConfig()
    config.stages[0].lr_scale = {"body_pose": 0.25}
    fitter = Fitter(anny, perturbed_problem(scene, anny), config, region_vertices=regions[0])
    fitter.step()
    rates = {g["name"]: g["lr"] for g in fitter._optimizer.param_groups}
    assert rates["body_pose"] == pytest.approx(0.25 * rates["transl"]) and rates["transl"] > 0


def test_a_stage_keypoint_sigma_replaces_the_fit_wide_one(anny, scene, regions):
    def first_keypoint_loss(config: FitConfig) -> float:
        fitter = Fitter(anny, perturbed_problem(scene, anny), config, region_vertices=regions[0])
        fitter.step()
        return fitter.history[0]["keypoints"]

    staged = FitConfig()
    staged.stages[0].keypoint_sigma = 20.0
    assert first_keypoint_loss(staged) == pytest.approx(first_keypoint_loss(FitConfig(keypoint_sigma=20.0)))
    assert first_keypoint_loss(staged) != pytest.approx(first_keypoint_loss(FitConfig()))
