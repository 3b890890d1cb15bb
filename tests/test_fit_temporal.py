"""Fits over a span (issue 16): warm starts from the previous frame and the temporal smoothness term."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from contactlab.fit.config import FitConfig, default_stages
from contactlab.fit.problem import FitProblem
from contactlab.fit.temporal import fit_span, joint_acceleration


def short_config() -> FitConfig:
    stages = default_stages()
    for stage in stages:
        stage.max_steps, stage.min_steps = 12, 12
    return FitConfig(stages=stages, penetration_ramp=0)


@pytest.fixture(scope="module")
def sequence(anny):
    from contactlab.synth.scene import generate_scene
    from contactlab.synth.video import generate_video_scene

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        scene = generate_scene(anny, "handshake", 0, render=False)
        return generate_video_scene(anny, scene, frames=6, render=False)
    finally:
        torch.set_num_threads(threads)


def problems(video, frames):
    return [FitProblem(keypoints=list(video.keypoints[k]), camera=video.scene.camera, layout="body25",
                       region_pairs=np.asarray(video.signatures[k], dtype=np.int64).reshape(-1, 2),
                       entry=f"frame {k}") for k in frames]


def test_each_frame_starts_from_the_previous_result_and_adds_the_temporal_term(anny, sequence):
    results = fit_span(anny, problems(sequence, range(3)), short_config())
    assert len(results) == 3
    assert "temporal" not in results[0].history[0]
    assert all("temporal" in r.history[0] for r in results[1:])
    # a warm start: frame 1's first iterate is frame 0's result, not a start from its keypoints
    assert results[1].history[0]["temporal"] < 1e-6


def test_warm_steps_cap_the_later_frames_only(anny, sequence):
    results = fit_span(anny, problems(sequence, range(2)), short_config(), warm_steps=4)
    assert results[0].iterations == 24 and results[1].iterations <= 4
    assert torch.equal(results[1].params.shape, results[0].params.shape)  # a warm frame keeps the shape
    full = fit_span(anny, problems(sequence, range(2)), short_config(), warm_steps=0)
    assert full[1].iterations == 24  # 0: the full schedule


def test_a_strong_smoothness_keeps_the_bodies_still(anny, sequence):
    frames = problems(sequence, range(3))
    free = fit_span(anny, frames, short_config(), smoothness=0.0)
    smooth = fit_span(anny, frames, short_config(), smoothness=1e6)
    move = [float((b.params.transl - a.params.transl).norm()) for a, b in (free[:2], smooth[:2])]
    assert move[1] < 0.5 * move[0]


def test_joint_acceleration_of_the_ground_truth(anny, sequence):
    # only B moves, rigidly: every B joint has the offsets' second difference, A's joints none
    second = np.linalg.norm(np.diff(sequence.offsets, n=2, axis=0), axis=1).mean()
    measured = joint_acceleration(anny, [sequence.params_at(k) for k in range(len(sequence.offsets))])
    assert measured == pytest.approx(second / 2, rel=1e-4)


def test_span_fit_command_stores_one_fit_per_frame(tmp_path, capsys):
    from contactlab.cli import main
    from contactlab.io.store import Project
    from contactlab.video.spans import Span, pair_spans

    project_dir = tmp_path / "proj"
    assert main(["synth", str(project_dir), "--video", "--frames", "6", "--scenes", "1", "--kinds", "handshake"]) == 0
    with Project.open(project_dir) as project:
        pair = project.pairs()[0]
        span = pair_spans(pair)[0]
        # fit two frames only: the test stays short
        project.set_pair_extra(pair.id, "spans", [Span(span.start, span.start + 1, span.signature).to_dict()])
        before = len(project.fits(pair.id, kind="fit"))
    assert main(["span", "fit", str(project_dir), "synth_handshake_0_video", "0", "1", str(span.start)]) == 0
    assert f"fitted frames {span.start}..{span.start + 1}" in capsys.readouterr().out
    with Project.open(project_dir) as project:
        fits = project.fits(pair.id, kind="fit")[before:]
        assert [f.metrics["frame"] for f in fits] == [span.start, span.start + 1]
    assert main(["span", "fit", str(project_dir), "synth_handshake_0_video", "0", "1", "0"]) == 1  # no span there
