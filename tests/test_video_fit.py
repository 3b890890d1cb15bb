"""Warm-started frames of a span fit (fit.temporal): they follow a moving sequence (none returns its start
unchanged); with ``carry="state"`` the previous frame's Adam state goes on, so a warm frame's first step is not a
step of the learning rate on every parameter."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from contactlab.fit.fitter import Fitter
from contactlab.fit.problem import FitProblem
from contactlab.fit.temporal import carried_state, fit_span, unchanged_frames, warm_config


@pytest.fixture(scope="module")
def sequence(anny):
    from contactlab.synth.scene import generate_scene
    from contactlab.synth.video import generate_video_scene

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return generate_video_scene(anny, generate_scene(anny, "handshake", 0, render=False), frames=12, render=False)
    finally:
        torch.set_num_threads(threads)


def problem(video, frame, init=None):
    return FitProblem(keypoints=list(video.keypoints[frame]), camera=video.scene.camera, layout="body25",
                      region_pairs=np.asarray(video.signatures[frame], dtype=np.int64).reshape(-1, 2),
                      entry=f"frame {frame}", init_params=init)


def first_step(fitter: Fitter) -> torch.Tensor:
    """How far the first step moves each body-pose parameter."""
    before = fitter.params.body_pose.clone()
    fitter.step()
    return (fitter.params.body_pose - before).abs().flatten()


def test_a_warm_frame_goes_on_with_the_previous_frames_optimizer(anny, sequence):
    config = warm_config(None, 8)
    lr = config.stages[0].lr
    previous = Fitter(anny, problem(sequence, 1, sequence.params_at(1)), config)
    for _ in range(6):
        previous.step()
    start = previous.params
    fresh = first_step(Fitter(anny, problem(sequence, 2, start), config))
    carried = Fitter(anny, problem(sequence, 2, start), config)
    carried.load_optimizer_state(previous.optimizer_state())
    step = first_step(carried)
    moved = fresh > 1e-7
    # a fresh Adam: the parameters with a gradient move by about the learning rate
    assert float(fresh[moved].median()) > 0.9 * lr
    # the carried state: the step follows the gradient's history, most parameters move much less; the rate
    # is the warm stage's, not the one the state was saved with
    assert float(step.max()) <= 1.05 * lr and float(step.median()) < 0.5 * lr


def test_warm_frames_of_a_moving_sequence_follow_it(anny, sequence):
    # frames 0..3 of the 12-frame sequence: B walks up to A (the truth moves 5, 10, 5 cm); the first frame starts
    # at the truth
    assert all(np.linalg.norm(np.diff(sequence.offsets[:4], axis=0), axis=1) > 0.01)
    frames = [problem(sequence, k) for k in range(4)]
    frames[0] = problem(sequence, 0, sequence.params_at(0))
    results = fit_span(anny, frames, warm_config(None, 4))
    carried = fit_span(anny, frames, warm_config(None, 4), carry="state", warm_lr_scale=0.5)
    assert not any(unchanged_frames(carried))
    assert not any(unchanged_frames(results))
    truth = [sequence.params_at(k).transl[1] for k in range(4)]
    fitted = [r.params.transl[1] for r in results]
    # B's placement moves the truth's way from frame to frame
    for k in (1, 2, 3):
        assert float(torch.dot(fitted[k] - fitted[k - 1], truth[k] - truth[k - 1])) > 0


def test_carrying_the_gradient_scale_starts_a_warm_frame_without_momentum(anny, sequence):
    config = warm_config(None, 8)
    lr = config.stages[0].lr
    previous = Fitter(anny, problem(sequence, 1, sequence.params_at(1)), config)
    for _ in range(6):
        previous.step()
    state = previous.optimizer_state()
    moments = {k: v["exp_avg_sq"].clone() for k, v in state["state"].items()}
    scale = carried_state(state, "scale")
    assert all(float(v["exp_avg"].abs().max()) == 0.0 for v in scale["state"].values())
    assert all(torch.equal(v["exp_avg_sq"], moments[k]) for k, v in scale["state"].items())
    assert carried_state(previous.optimizer_state(), "none") is None
    warm = Fitter(anny, problem(sequence, 2, previous.params), config)
    warm.load_optimizer_state(scale)
    step = first_step(warm)
    # no momentum: the first step is (1 - beta1) of the gradient over its carried scale, not the rate everywhere
    # (a fresh Adam's first step: about the rate on every parameter, the test above)
    assert 0 < float(step.median()) < 0.25 * lr and float(step.max()) < lr
    with pytest.raises(ValueError):
        fit_span(anny, [problem(sequence, 0)], carry="everything")


def test_the_pose_anchor_weighs_the_pull_to_the_previous_frames_pose():
    assert warm_config(None, 8, pose_anchor=0.05).stages[0].weights["init_pose"] == 0.05
    default = warm_config(None, 8, pose_anchor=None).stages[0].weights["init_pose"]
    from contactlab.fit.config import FitConfig

    assert default == FitConfig().stages[-1].weights["init_pose"]
