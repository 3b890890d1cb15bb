"""Warm-started frames of a span fit (fit.temporal): they follow a moving sequence (none returns its start
unchanged); with ``carry_state`` the previous frame's Adam state goes on, so a warm frame's first step is not a
step of the learning rate on every parameter."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from contactlab.fit.fitter import Fitter
from contactlab.fit.problem import FitProblem
from contactlab.fit.temporal import fit_span, unchanged_frames, warm_config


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
    carried = fit_span(anny, frames, warm_config(None, 4), carry_state=True, warm_lr_scale=0.5)
    assert not any(unchanged_frames(carried))
    assert not any(unchanged_frames(results))
    truth = [sequence.params_at(k).transl[1] for k in range(4)]
    fitted = [r.params.transl[1] for r in results]
    # B's placement moves the truth's way from frame to frame
    for k in (1, 2, 3):
        assert float(torch.dot(fitted[k] - fitted[k - 1], truth[k] - truth[k - 1])) > 0
