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


def stepped_frame(anny, sequence, config, steps: int = 6) -> Fitter:
    """Frame 1's fitter, started at the truth, after ``steps`` steps: the previous frame of a warm start."""
    fitter = Fitter(anny, problem(sequence, 1, sequence.params_at(1)), config)
    for _ in range(steps):
        fitter.step()
    return fitter


def first_step(fitter: Fitter) -> torch.Tensor:
    """How far the first step moves each body-pose parameter."""
    before = fitter.params.body_pose.clone()
    fitter.step()
    return (fitter.params.body_pose - before).abs().flatten()


def test_a_warm_frame_goes_on_with_the_previous_frames_optimizer(anny, sequence):
    config = warm_config(None, 8)
    lr = config.stages[0].lr
    previous = stepped_frame(anny, sequence, config)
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
    previous = stepped_frame(anny, sequence, config)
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


# ------------------------------------------------------------------ the joint refinement of a span


def jittered(sequence, frames, seed=0):
    """Per-frame results as a per-frame pass gives them: the truth with independent noise on every frame's pose
    and placement (the keypoints' noise followed)."""
    from contactlab.fit.fitter import FitResult

    rng = np.random.default_rng(seed)
    out = []
    for k in frames:
        truth = sequence.params_at(k)
        noisy = truth.replace(body_pose=truth.body_pose + torch.as_tensor(rng.normal(0, 0.03, truth.body_pose.shape),
                                                                          dtype=truth.body_pose.dtype),
                              transl=truth.transl + torch.as_tensor(rng.normal(0, 0.008, truth.transl.shape),
                                                                    dtype=truth.transl.dtype))
        out.append(FitResult(noisy, [], {}, 8, "converged", 0.0))
    return out


def contact_hits(anny, sequence, frames, results) -> list[bool]:
    """PCC@5cm's hits: each annotated region pair of each frame within 5 cm."""
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.fit.metrics import region_distances

    vertex_region = np.asarray(load_region_scheme("anny").vertex_region)
    regions = [np.flatnonzero(vertex_region == r) for r in range(75)]
    hits = []
    for k, result in zip(frames, results):
        pairs = np.asarray(sequence.signatures[k], dtype=np.int64).reshape(-1, 2)
        with torch.no_grad():
            vertices = anny.forward(result.params).vertices
        hits += list(region_distances(vertices[0], vertices[1], pairs, regions) < 0.05)
    return hits


def test_the_joint_refinement_lowers_the_acceleration_and_keeps_the_contact(anny, sequence):
    from contactlab.fit.temporal import joint_acceleration, refine_span

    frames = [k for k in range(12) if len(sequence.signatures[k])]  # the frames in contact
    assert len(frames) >= 4
    noisy = jittered(sequence, frames)
    truth = joint_acceleration(anny, [sequence.params_at(k) for k in frames])
    before = joint_acceleration(anny, [r.params for r in noisy])
    refined = refine_span(anny, [problem(sequence, k) for k in frames], noisy, steps=4)
    after = joint_acceleration(anny, [r.params for r in refined])
    assert after < 0.5 * before and before > truth + 0.005  # the jitter, not the motion, is removed
    assert np.mean(contact_hits(anny, sequence, frames, refined)) >= 0.95
    assert all(r.metrics["refined"] == 4 and len(r.metrics["reprojection_px"]) == 2 for r in refined)
    assert all(torch.equal(r.params.shape, n.params.shape) for r, n in zip(refined, noisy))  # shape kept
    # no refinement: the per-frame results, unchanged
    assert fit_span(anny, [problem(sequence, 0)], warm_config(None, 2), refine=8)[0].metrics.get("refined") is None


def test_the_smoother_damps_noise_and_lets_a_sudden_move_through():
    from contactlab.fit.temporal import robust_whittaker

    rng = np.random.default_rng(1)
    frames = np.arange(40)
    move = np.where(frames < 20, 0.0, 0.3)  # a sudden 30 cm move at frame 20
    noisy = (move + rng.normal(0, 0.005, 40))[:, None]
    smoothed = robust_whittaker(noisy, 10.0)[:, 0]
    assert np.abs(np.diff(smoothed, 2)[:15]).mean() < 0.3 * np.abs(np.diff(noisy[:, 0], 2)[:15]).mean()
    assert smoothed[22] - smoothed[18] > 0.27  # the move is kept (a plain smoother spreads it over ~10 frames)
    plain = robust_whittaker(noisy, 10.0, rounds=1)[:, 0]
    assert plain[22] - plain[18] < smoothed[22] - smoothed[18]
    still = np.full((10, 2), 0.7)
    assert np.allclose(robust_whittaker(still, 10.0), still)


def test_span_fit_refuses_a_negative_refine_in_one_line(tmp_path, capsys):
    from contactlab.cli import main

    assert main(["span", "fit", str(tmp_path / "proj"), "clip", "0", "1", "3", "--refine", "-1"]) == 1
    err = capsys.readouterr().err.strip()
    assert "--refine must be >= 0" in err and len(err.splitlines()) == 1


def tracks(moving: bool, frames: int = 40, seed: int = 2):
    """Problems of one person whose 25 keypoints stand still (2 px noise) or come 150 px in on a cosine ramp."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(100, 500, (25, 2))
    ramp = 150 * (1 - np.cos(np.pi * np.clip(np.arange(frames) / (frames / 2), 0, 1))) / 2 if moving else \
        np.zeros(frames)
    out = []
    for t in range(frames):
        points = base + rng.normal(0, 2.0, (25, 2)) + [ramp[t], 0]
        out.append(FitProblem(keypoints=[np.column_stack([points, np.ones(25)])], camera=None, layout="body25"))
    return out


def test_the_keypoints_choose_a_strong_smoother_when_still_and_a_weak_one_when_moving():
    from contactlab.fit.temporal import STRENGTH_GRID, keypoint_strength

    still, moving = keypoint_strength(tracks(False), 0), keypoint_strength(tracks(True), 0)
    assert still >= 1e4 and moving <= 100  # noise alone: about a straight line; the ramp: a smoother following it
    assert still in STRENGTH_GRID and moving in STRENGTH_GRID
    unconfident = tracks(False)
    for p in unconfident:
        p.keypoints[0][:, 2] = 0.0
    assert keypoint_strength(unconfident, 0) == 0.0 and keypoint_strength(tracks(False)[:3], 0) == 0.0


def test_the_smoother_takes_one_strength_per_column():
    from contactlab.fit.temporal import robust_whittaker

    rng = np.random.default_rng(3)
    noisy = rng.normal(0, 0.01, (30, 2))
    both = robust_whittaker(noisy, [10.0, 1e6])
    assert np.allclose(both[:, 0], robust_whittaker(noisy[:, :1], 10.0)[:, 0])
    assert np.abs(np.diff(both[:, 1], 2)).max() < 1e-3 * np.abs(np.diff(both[:, 0], 2)).max()  # about a line
    assert np.array_equal(robust_whittaker(noisy, [0.0, 0.0]), noisy)


def test_a_person_whose_keypoints_stand_still_is_held_to_a_smooth_path(anny, sequence):
    from contactlab.fit.temporal import REFINE_BASIS, joint_acceleration, keypoint_strength, refine_span

    frames = list(range(12))
    problems = [problem(sequence, k) for k in frames]
    assert keypoint_strength(problems, 0) > 100 * REFINE_BASIS  # A stands still: its keypoints only have noise
    assert keypoint_strength(problems, 1) < keypoint_strength(problems, 0)  # B comes in and leaves
    noisy = jittered(sequence, frames, seed=1)
    fixed = refine_span(anny, problems, noisy, steps=0, data_strength=False)  # the smoothing only
    held = refine_span(anny, problems, noisy, steps=0)

    def acceleration(results, person):
        return joint_acceleration(anny, [r.params.select(slice(person, person + 1)) for r in results])

    assert acceleration(held, 0) < 0.2 * acceleration(fixed, 0)
    # B's keypoints choose a weaker smoother than the default: its 4-frame approach is followed more closely
    assert keypoint_strength(problems, 1) < REFINE_BASIS and acceleration(held, 1) > acceleration(fixed, 1)


# ------------------------------------------------------------------ contact frames that arrive late


def region_gap(anny, video, frame, params) -> float:
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.fit.metrics import region_distances

    vertex_region = np.asarray(load_region_scheme("anny").vertex_region)
    regions = [np.flatnonzero(vertex_region == r) for r in range(75)]
    with torch.no_grad():
        vertices = anny.forward(params).vertices
    pairs = np.asarray(video.signatures[frame], dtype=np.int64).reshape(-1, 2)
    return float(region_distances(vertices[0], vertices[1], pairs, regions).max())


def test_a_warm_frame_whose_contact_is_open_goes_on_until_it_is_made(anny, sequence):
    from contactlab.fit.temporal import CONTACT_TOLERANCE, run_warm_frame

    # frame 3 is the first frame in contact; it starts from frame 1's bodies, B 30 cm short of it (a lagging
    # approach); after 8 steps its contact is within 2 cm (the term's vertex subset), so a tolerance of 5 mm
    # holds it open
    assert not len(sequence.signatures[2]) and len(sequence.signatures[3])
    config = warm_config(None, 8 * 4)
    # the published subset term at its full pull (this tests the rounds, not the term): with the default 1.5 cm
    # hinge a 5 mm tolerance is never met, and the full-region term's fit still improves at the cap
    config.contact_tolerance, config.contact_regions = 0.0, "subsets"

    def fitted(rounds, tolerance):
        fitter = Fitter(anny, problem(sequence, 3, sequence.params_at(1)), config)
        return run_warm_frame(fitter, 8, rounds, tolerance)

    def lowest(result):
        return min(h["criterion"] for h in result.history)

    once, made, going = fitted(0, 0.005), fitted(3, CONTACT_TOLERANCE), fitted(3, 0.005)
    assert once.iterations == 8 and made.iterations == 8  # the contact made: the warm schedule's steps, as before
    assert made.reason == "max_steps" and torch.equal(made.params.transl, once.params.transl)
    # it goes on, keeps its best iterate, and stops once a block of steps no longer lowers it (before the cap)
    assert 8 < going.iterations < 32 and lowest(going) <= lowest(once)
    assert region_gap(anny, sequence, 3, going.params) < 0.05
    # a frame without contact stops at the warm schedule's steps, as before
    free = run_warm_frame(Fitter(anny, problem(sequence, 2, sequence.params_at(1)), config), 8, 3, 0.005)
    assert free.iterations == 8


def test_the_frames_before_a_first_contact_are_fitted_again_backwards_from_it(anny, sequence):
    from contactlab.fit.fitter import FitResult
    from contactlab.fit.temporal import SUBSET_VERTICES, backward_pass, contact_starts

    problems = [problem(sequence, k) for k in range(5)]
    assert contact_starts(problems) == [3]
    # a forward pass that lags: frames 1 and 2 still where frame 0 was (B 30 and 10 cm behind), contact at 3
    lagging = [sequence.params_at(0)] * 3 + [sequence.params_at(3), sequence.params_at(4)]
    forward = [FitResult(p, [], {}, 8, "max_steps", 0.0) for p in lagging]
    count = anny.forward(anny.neutral_params(1)).vertices.shape[1]
    subset = torch.as_tensor(np.linspace(0, count - 1, SUBSET_VERTICES).astype(np.int64))
    out = backward_pass(anny, problems, forward, warm_config(None, 8), 10.0, subset)
    assert out[3] is forward[3] and out[4] is forward[4]  # the frames in contact are kept
    assert out[2].metrics.get("backward")

    def off(params, k):  # B's placement off the truth's (m)
        return float((params.transl[1] - sequence.params_at(k).transl[1]).norm())

    assert off(out[2].params, 2) < 0.5 * off(lagging[2], 2)


def test_a_frame_weighing_more_is_followed_more_closely_by_the_smoother():
    from contactlab.fit.temporal import robust_whittaker

    rng = np.random.default_rng(4)
    values = rng.normal(0, 0.01, (20, 1))
    values[12:] += 0.1  # a step: the smoother rounds it off
    plain = robust_whittaker(values, 3.0)[:, 0]
    weights = np.ones(20)
    weights[12] = 10.0
    pinned = robust_whittaker(values, 3.0, frame_weights=weights)[:, 0]
    assert abs(pinned[12] - values[12, 0]) < 0.5 * abs(plain[12] - values[12, 0])
    assert np.allclose(robust_whittaker(values, 3.0, frame_weights=np.ones(20)), robust_whittaker(values, 3.0))
