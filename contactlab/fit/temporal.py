"""Fits over a contact span: frame by frame, each warm-started from the previous frame's result.

Each frame is an ordinary :class:`FitProblem` fitted by the :class:`Fitter`;
from the second frame on, the fit starts from the previous frame's bodies
and adds a temporal smoothness term (the Fitter's ``extra_terms`` hook):
the squared distance (m^2, mean over a fixed subset of vertices of both
people) between the frame's vertices and the ones predicted by constant
velocity from the two frames before (by no motion from one frame before),
so the bodies move without jitter. :func:`span_problems` builds the frames'
problems of a video item's pair (per-frame keypoints, the span's
signature per frame, the item's camera).

A warm-started frame starts next to its answer, so it gets a short schedule
(:func:`warm_config`): the last stage only (the shape stays the first
frame's), at most :data:`WARM_STEPS` steps, stopped earlier once the loss
is flat over a short window; no search over starts (the previous frame
fixes depth order and facing). Each frame has a fresh Adam optimizer, whose
first step moves every parameter by about the learning rate whatever its
gradient: near an answer that pushes the hands into each other, no later
step of the short schedule beats the start and the frame returns its start
unchanged (held frames of a span, docs/video.md "Warm frames that return
their start"). ``carry`` (what the optimizer takes from the previous frame's:
its whole state, or only its gradient scale), ``pose_anchor`` (the pull to
the previous frame's pose) and ``warm_lr_scale`` change that and are
measured there ("Where the acceleration comes from"); they are off by
default: the frames they set moving follow the keypoints' noise (many times
the truth's acceleration on a held span), and no setting tried meets the
targets on every bench sequence.

The forward pass comes into a contact late: the frames of the approach lag the keypoints (10-15 cm, in depth)
and the first frame with an annotated contact starts from that lag. :func:`backward_pass` fits the frames
before each first contact frame again backwards from it (where the contact fixes where the bodies are), and
the refinement's smoothing weighs the frames with contact more than those without (``contact_weight``), so
the smoothing does not open the contact at the ends of a span (docs/video.md "Contact frames that arrive
late"). :func:`run_warm_frame` can also let a frame whose contact is open go on (``contact_rounds``; off by
default: no gain once the backward pass runs).

The per-frame pass cannot tell the keypoints' noise (independent per frame)
from the bodies' motion (smooth over frames): :func:`refine_span` does, over
the whole span. It optimises every frame's pose and placement together, from
the per-frame results, on the sum of the frames' own terms (keypoints,
contact, penetration: each frame's Fitter's total) plus a penalty on the
joints' acceleration (the second difference over frames of the BODY_25
joints, Huber: quadratic up to :data:`ACCELERATION_SCALE`, linear beyond, so
a real sudden move is let through), one batched body forward and backward of
all frames per step; the best iterate of the joint criterion is kept. It
starts from the per-frame results smoothed over the span (:func:`smooth_span`,
a robust Whittaker smoother), and its steps are made through the smoother's
matrix, so each step is a correction smooth over the frames (a plain Adam step
moves every parameter of every frame by about the rate: a jitter of its own).
Both smoothers' strengths are each person's own, chosen from its 2D keypoint
tracks over the span by generalised cross-validation (:func:`keypoint_strength`):
keypoints that move only within their noise choose a smoother so strong that
the person is held to a straight path (a held span stays still), a real move
a weak one that follows it.
``fit_span(..., refine=N)`` runs it after the per-frame pass;
:func:`fit_pair_span` is ``contactlab span fit`` and the window's Video > Fit
the span.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np
import torch

from contactlab.body.params import BodyParams
from contactlab.fit.config import FitConfig
from contactlab.fit.fitter import FitResult, Fitter
from contactlab.fit.problem import FitProblem

# bench_video, 12-frame handshake, warm frames of 8 steps: 10 -> PCC@5 100 %, 1.3x GT acceleration; 30 -> 83 %,
# 0.9x; 100 holds the bodies still (PCC 0 %). (Full schedule on every frame: 0 -> 7.2x, 30 -> 1.1x.)
DEFAULT_SMOOTHNESS = 10.0
SUBSET_VERTICES = 500  # vertices per person the temporal term follows
WARM_STEPS = 8  # steps of a warm-started frame (bench_video: see docs/video.md)
WARM_WINDOW = 4  # losses the converged stop of a warm-started frame looks at
# warm frames' learning rate (x the last stage's). bench_video, carried Adam state at 0.5: whole 24-frame
# sequence 4 of 23 frames unchanged, motion off by 56 mm (1.0, fresh: 13, 117 mm), but a held 100-frame span
# drifts (134 mm, 476x the truth's acceleration; fresh at 1.0: 9 mm, 0x): see docs/video.md
WARM_LR_SCALE = 1.0
# what a warm frame's optimizer takes from the previous frame's (fit_span's ``carry``), and the weight of its
# pull to the previous frame's pose (None: the stage's init_pose). bench_video, docs/video.md "Where the
# acceleration comes from": "scale" with anchor 0.05 leaves no held frame unchanged but follows the noise (12
# frames of a span: 21.7x the truth's acceleration); anchor 0.05 alone: 1.60x on the 24-frame whole sequence,
# 4.25x and PCC 0 % on the 30-frame one
WARM_CARRY = "none"
WARM_POSE_ANCHOR = None


def smoothness_term(previous: list[torch.Tensor], subset: torch.Tensor) -> Callable:
    """The term for the next frame given the vertices of the frames before it (at least one)."""
    last = previous[-1][:, subset]
    predicted = 2 * last - previous[-2][:, subset] if len(previous) >= 2 else last

    def term(vertices: torch.Tensor, params) -> torch.Tensor:
        return ((vertices[:, subset] - predicted) ** 2).sum(-1).mean()

    return term


def warm_config(config: FitConfig | None, max_steps: int = WARM_STEPS, lr_scale: float = WARM_LR_SCALE,
                pose_anchor: float | None = None) -> FitConfig:
    """The schedule of a warm-started frame: ``config``'s last stage only (shape fixed) at ``lr_scale`` of its
    learning rate, at most ``max_steps`` steps, a converged stop over :data:`WARM_WINDOW` losses, no
    penetration ramp; ``pose_anchor``: the weight of the pull to the start's pose (the stage's ``init_pose``,
    the previous frame's pose here; None keeps the stage's)."""
    config = config or FitConfig()
    last = config.stages[-1]
    stage = dataclasses.replace(last, params=tuple(p for p in last.params if p != "shape"), max_steps=max_steps,
                                min_steps=min(last.min_steps, WARM_WINDOW, max_steps), lr=last.lr * lr_scale)
    if pose_anchor is not None:
        stage.weights = dict(stage.weights, init_pose=pose_anchor)
    return dataclasses.replace(config, stages=[stage], penetration_ramp=0, window=min(config.window, WARM_WINDOW))


# joint refinement of the whole span (refine_span): weight of the joints' acceleration (m/frame^2, squared,
# mean over joints and frames), Huber scale, steps, learning rate x the warm stage's. bench_video, docs/video.md
# ("The span refined together"), 24-frame whole handshake: none 3.28x the truth's acceleration, PCC 100 %;
# smoothing only 1.08x, 90 %; plain Adam steps (no smooth basis) 12 at 0.25: 1.91x, 75 %; smooth basis, 4
# steps at 0.1: 0.96x, 100 %, 0.10 CPU-s per frame (at 0.25: 0.95x, 90 %)
SMOOTHING = 10.0  # strength of smooth_span before the refinement (0: none; a person's own from its keypoints first)
ROBUST_SIGMAS = 3.0  # a second difference beyond this many times a channel's noise is a move, not noise
REFINE_ACCELERATION = 1000.0
ACCELERATION_SCALE = 0.03
REFINE_STEPS = 4
REFINE_BASIS = 10.0  # strength of the smoother matrix the refinement's steps go through (as SMOOTHING)
REFINE_LR_SCALE = 0.1
# the smoothers' strengths from the data (refine_span's data_strength): each person's from the generalised
# cross-validation of its 2D keypoint tracks over the span (keypoint_strength), at least MIN_STRENGTH; bench_video,
# docs/video.md "Strengths from the keypoints": held 100-frame span 14.6x -> 0.04x the truth's acceleration; the
# whole 24 / 30-frame sequences at a floor of 0.1: 1.12x / 1.53x, of 3: 0.88x / 1.16x, of 10: 0.70x / 0.87x but PCC
# 90 / 85.7 % (fixed 10: 100 / 92.9 %)
DATA_STRENGTH = True
MIN_STRENGTH = 3.0
STRENGTH_GRID = np.logspace(-1, 8, 37)  # strengths the cross-validation chooses from
TRACK_CONFIDENCE = 0.1  # a keypoint track counts when confident above this in every frame of the span

CARRIES = ("none", "state", "scale")
# a warm frame whose annotated contact is open by more than CONTACT_TOLERANCE (m, the contact term's farthest region
# pair on its vertex subset: a made contact, 3 cm over all vertices, is 5-6 cm there) goes on for at most
# CONTACT_ROUNDS more warm schedules (run_warm_frame); bench_video: docs/video.md "Contact frames that arrive late"
CONTACT_TOLERANCE = 0.07
CONTACT_ROUNDS = 0  # bench_video: 3 gave the same PCC once the backward pass runs (docs/video.md)
# the frames before a span's first contact frame fitted again backwards from it (backward_pass)
BACKWARD = True
# the weight of a frame with an annotated contact in refine_span's smoothing of its start (the others: 1)
CONTACT_WEIGHT = 10.0


def fit_span(model, problems: list[FitProblem], config: FitConfig | None = None, *,
             smoothness: float = DEFAULT_SMOOTHNESS, warm_steps: int | None = None,
             warm_lr_scale: float = WARM_LR_SCALE, carry: str | None = None,
             pose_anchor: float | None = WARM_POSE_ANCHOR, refine: int | None = 0,
             refine_weight: float = REFINE_ACCELERATION, smoothing: float = SMOOTHING,
             refine_lr_scale: float = REFINE_LR_SCALE, refine_basis: float = REFINE_BASIS,
             data_strength: bool = DATA_STRENGTH, contact_rounds: int = CONTACT_ROUNDS,
             contact_tolerance: float = CONTACT_TOLERANCE, backward: bool = BACKWARD,
             contact_weight: float = CONTACT_WEIGHT,
             progress: Callable[[int, FitResult], None] | None = None) -> list[FitResult]:
    """Fit the frames' problems in order, each warm-started from the previous result (see module docstring).

    ``warm_steps`` caps the warm-started frames' schedule (:func:`warm_config`; None: :data:`WARM_STEPS`;
    0: they keep ``config``, as the first frame does). ``carry``: what a warm frame's Adam optimizer takes
    from the previous frame's: ``"none"`` (a fresh optimizer), ``"state"`` (moments and step count: it goes
    on), ``"scale"`` (the second moments and step count, the first moments zeroed: each parameter's step
    follows its gradient's scale, no momentum carried over); None: :data:`WARM_CARRY` (bench_video
    --carry). ``pose_anchor``: :func:`warm_config`. ``refine``: steps of :func:`refine_span` after the
    per-frame pass (0: none; None: :data:`REFINE_STEPS`), at acceleration weight ``refine_weight``;
    ``data_strength``, ``contact_weight``: :func:`refine_span`'s. ``contact_rounds``, ``contact_tolerance``:
    :func:`run_warm_frame`'s (0 rounds: every warm frame stops at ``warm_steps``). ``backward``: run
    :func:`backward_pass` after the forward pass (before the refinement)."""
    warm_steps = WARM_STEPS if warm_steps is None else warm_steps
    carry = carry or WARM_CARRY
    if carry not in CARRIES:
        raise ValueError(f"carry must be one of {CARRIES}, got {carry!r}")
    # the warm schedule's cap raised for the frames whose contact stays open (run_warm_frame stops the others)
    cap = warm_steps * (1 + max(contact_rounds, 0))
    later = warm_config(config, cap, warm_lr_scale, pose_anchor) if warm_steps > 0 else config
    with torch.no_grad():
        count = model.forward(model.neutral_params(1)).vertices.shape[1]
    subset = torch.as_tensor(np.linspace(0, count - 1, min(count, SUBSET_VERTICES)).astype(np.int64))
    results: list[FitResult] = []
    previous: list[torch.Tensor] = []
    state = None
    for frame, problem in enumerate(problems):
        extra = {}
        if results:
            problem = dataclasses.replace(problem, init_params=results[-1].params)
            if smoothness > 0:
                extra["temporal"] = (smoothness, smoothness_term(previous[-2:], subset))
        fitter = Fitter(model, problem, later if results else config, extra_terms=extra)
        if state is not None:
            fitter.load_optimizer_state(state)
        if results and warm_steps > 0:
            result = run_warm_frame(fitter, warm_steps, max(contact_rounds, 0), contact_tolerance)
        else:
            result = fitter.run()
        state = carried_state(fitter.optimizer_state(), carry)
        results.append(result)
        with torch.no_grad():
            previous.append(model.forward(result.params).vertices.detach())
        if progress is not None:
            progress(frame, result)
    if backward and warm_steps > 0:
        results = backward_pass(model, problems, results, warm_config(config, warm_steps, warm_lr_scale, pose_anchor),
                                smoothness, subset)
    refine = REFINE_STEPS if refine is None else refine
    if refine > 0 and len(results) >= 3:
        results = refine_span(model, problems, results, config, steps=refine, acceleration=refine_weight,
                              smoothing=smoothing, lr_scale=refine_lr_scale, basis=refine_basis,
                              data_strength=data_strength, contact_weight=contact_weight)
    return results


def best_step(fitter: Fitter) -> dict[str, float]:
    """The losses of the fitter's best iterate so far (its step of lowest criterion; the start's when no step
    beat it)."""
    return fitter.history[int(np.argmin([h["criterion"] for h in fitter.history]))]


def run_warm_frame(fitter: Fitter, steps: int, rounds: int, tolerance: float) -> FitResult:
    """Run a warm frame's ``fitter`` (its schedule capped at ``steps`` x (1 + ``rounds``) steps) for ``steps``
    steps, then on, ``steps`` at a time, at most ``rounds`` times, while its annotated contact is open (the best
    iterate's farthest region pair, the Fitter's ``contact_max``, beyond ``tolerance``) and the steps before
    lowered the best criterion (a frame that returns its start stops as before); the converged stop still ends
    it earlier. One optimisation: its Adam goes on. The contact frames at the ends of a span start from a frame
    without contact: 8 steps leave it 9-12 cm open on the bench (docs/video.md "Contact frames that arrive late")."""
    best = np.inf
    for block in range(1, rounds + 2):
        if fitter.advance(until=block * steps):
            return fitter.result()
        losses = best_step(fitter)
        if losses.get("contact_max", 0.0) <= tolerance or losses["criterion"] >= best:
            break
        best = losses["criterion"]
    fitter.cancel()  # the schedule ends here: the best iterate, as at the step cap
    return dataclasses.replace(fitter.run(), reason="max_steps")


def contact_starts(problems: list[FitProblem]) -> list[int]:
    """The frames (after the first) whose signature begins a contact: the frame before has none."""
    return [t for t in range(1, len(problems))
            if len(problems[t].region_pairs) and not len(problems[t - 1].region_pairs)]


def frame_criterion(model, problem: FitProblem, config: FitConfig, params: BodyParams) -> float:
    """``params``' criterion on the frame's own terms (keypoints, contact, penetration, priors; no temporal
    term), at the warm stage's weights."""
    fitter = Fitter(model, dataclasses.replace(problem, init_params=params), config)
    with torch.no_grad():
        losses, _total = fitter.step_losses(model.forward(fitter.params).vertices, fitter.params)
    return losses["criterion"]


def backward_pass(model, problems: list[FitProblem], results: list[FitResult], config: FitConfig,
                  smoothness: float, subset: torch.Tensor) -> list[FitResult]:
    """The frames before each first contact frame fitted again, backwards: each warm-started from the frame
    after it (the temporal term predicting from the two after), down to the previous contact (or the first
    frame); a frame keeps its backward fit when that scores at least as well on its own terms
    (:func:`frame_criterion`) as the forward one, and the pass stops at the first frame where it does not.
    The forward pass comes into a contact late (the approach lags the keypoints by 10-15 cm); from the
    contact frame, where the contact fixes where the bodies are, the approach is followed back."""
    results = list(results)
    starts = contact_starts(problems)
    for start in starts:
        with torch.no_grad():
            after = [model.forward(results[start].params).vertices.detach()]
        for k in range(start - 1, -1, -1):
            if len(problems[k].region_pairs):
                break
            extra = {"temporal": (smoothness, smoothness_term(after[-2:], subset))} if smoothness > 0 else {}
            problem = dataclasses.replace(problems[k], init_params=results[k + 1].params)
            fitted = Fitter(model, problem, config, extra_terms=extra).run()
            if frame_criterion(model, problems[k], config, fitted.params) > \
                    frame_criterion(model, problems[k], config, results[k].params):
                break
            results[k] = dataclasses.replace(fitted, metrics=fitted.metrics | {"backward": True})
            with torch.no_grad():
                after.append(model.forward(fitted.params).vertices.detach())
    return results


def refine_span(model, problems: list[FitProblem], results: list[FitResult], config: FitConfig | None = None, *,
                steps: int = REFINE_STEPS, acceleration: float = REFINE_ACCELERATION,
                lr_scale: float = REFINE_LR_SCALE, scale: float = ACCELERATION_SCALE,
                smoothing: float = SMOOTHING, basis: float = REFINE_BASIS,
                data_strength: bool = DATA_STRENGTH, contact_weight: float = CONTACT_WEIGHT) -> list[FitResult]:
    """Every frame's pose and placement optimised together from ``results`` (see the module docstring).

    Each frame's own terms are its Fitter's (the warm stage of ``config``, shape fixed); the penalty is
    ``acceleration`` x the mean Huber(``scale``) of the joints' second difference. The start is
    :func:`smooth_span` of ``results`` (``smoothing``: its strength, 0 none); Adam at ``lr_scale`` of the
    stage's rate steps a correction applied through :func:`smoother_matrix`, ``steps`` steps; the best iterate of the joint criterion (the frames' criteria
    summed, plus the penalty) is kept, so the result is never worse than its start (the smoothed results).
    ``data_strength``: each person's ``smoothing`` and ``basis`` are its keypoints' own strength
    (:func:`keypoint_strength`, at least :data:`MIN_STRENGTH`; the given ones for a person without a confident
    track): a person whose keypoints move within their noise is held to a smooth (in the limit straight) path,
    one who moves gets a smoother that follows the move. ``contact_weight``: how much more a frame with an
    annotated contact weighs than one without in the start's smoothing (:func:`robust_whittaker`'s
    ``frame_weights``). Returns one result per frame (``metrics["refined"]``: the steps made)."""
    if contact_weight <= 0:
        raise ValueError(f"contact_weight must be > 0, got {contact_weight}")
    stage_config = warm_config(config, max_steps=max(steps, 1))
    fitters = [Fitter(model, dataclasses.replace(problem, init_params=result.params), stage_config)
               for problem, result in zip(problems, results)]
    people = results[0].params.batch_size
    own = [keypoint_strength(problems, p) if data_strength else 0.0 for p in range(people)]
    own = [max(MIN_STRENGTH, s) if s > 0 else None for s in own]  # None: no confident track, the given ones
    basis = [s or basis for s in own]
    smoothing = [s or smoothing for s in own] if smoothing > 0 else [0.0] * people
    # a frame with an annotated contact is pinned by it (where the bodies are relative to each other): the smoother
    # follows it more closely than a frame without, which takes the smoothing (relative: a span whose frames all
    # have contact, or none, is smoothed as before)
    pinned = np.asarray([contact_weight if len(p.region_pairs) else 1.0 for p in problems])
    pinned = pinned / pinned.min()
    start = (smooth_span([r.params for r in results], smoothing, pinned) if max(smoothing) > 0
             else [r.params for r in results])
    start = BodyParams.cat(start)
    names = ("global_orient", "transl", "body_pose")
    # the step is made on z and applied through the smoother's matrix (each person's): a correction smooth over
    # the frames (Adam's first steps, about the rate on every parameter, would otherwise add a jitter of the rate)
    frames = len(results)
    bases = torch.as_tensor(np.stack([smoother_matrix(frames, b) for b in basis]), dtype=start.transl.dtype)
    leaves = {name: torch.zeros_like(getattr(start, name)).requires_grad_(True) for name in names}

    def corrected() -> dict[str, torch.Tensor]:
        return {name: getattr(start, name)
                + torch.einsum("pts,spc->tpc", bases, z.reshape(frames, people, -1)).reshape(z.shape)
                for name, z in leaves.items()}

    lr = stage_config.stages[0].lr
    optimizer = torch.optim.Adam(list(leaves.values()), lr=lr * lr_scale)
    best: tuple[float, dict[str, torch.Tensor]] | None = None
    for _step in range(steps + 1):  # the last pass only scores the last step
        optimizer.zero_grad(set_to_none=True)
        tensors = corrected()
        params = start.replace(**tensors)
        vertices = model.forward(params).vertices
        total, criterion = vertices.new_zeros(()), 0.0
        for t, fitter in enumerate(fitters):
            frame = slice(t * people, (t + 1) * people)
            losses, frame_total = fitter.step_losses(vertices[frame], params.select(frame))
            total, criterion = total + frame_total, criterion + losses["criterion"]
        joints = model.keypoints(vertices, "body25").reshape(len(fitters), people, -1, 3)
        penalty = acceleration * huber(joints[2:] - 2 * joints[1:-1] + joints[:-2], scale).mean()
        criterion += float(penalty.detach())
        if best is None or criterion < best[0]:
            best = (criterion, {name: value.detach().clone() for name, value in tensors.items()})
        if _step == steps or not torch.isfinite(total + penalty):
            break
        (total + penalty).backward()
        optimizer.step()
    from contactlab.fit.metrics import fit_summary

    refined = start.replace(**best[1])
    with torch.no_grad():
        vertices = model.forward(refined).vertices
    out = []
    for t, (problem, result) in enumerate(zip(problems, results)):
        frame = slice(t * people, (t + 1) * people)
        metrics = fit_summary(model, vertices[frame], problem, None)
        out.append(dataclasses.replace(result, params=refined.select(frame).detach(), metrics=metrics | {"refined": steps}))
    return out


def smooth_span(params_per_frame: list[BodyParams], strength: float | list[float] = SMOOTHING,
                frame_weights=None) -> list[BodyParams]:
    """The frames' poses and placements smoothed over the span, robustly (shape kept).

    Every channel (each pose angle, each coordinate of the placement, the orientation as a rotation from
    the first frame's) is the minimiser of sum (x - y)^2 + ``strength`` sum w (second difference of x)^2
    (a Whittaker smoother: it damps the frame-to-frame noise and keeps the slow motion), with w from three
    rounds of Huber weights: a smoothed second difference beyond :data:`ROBUST_SIGMAS` times the channel's
    usual one (1.48 x its median absolute deviation) is a real move and weighs less. ``strength``: one for
    everyone, or one per person; ``frame_weights``: :func:`robust_whittaker`'s."""
    from scipy.spatial.transform import Rotation

    frames = len(params_per_frame)
    stacked = BodyParams.cat(params_per_frame)
    people = params_per_frame[0].batch_size
    orient = stacked.global_orient.detach().cpu().double().numpy().reshape(frames, people, 3)
    first = Rotation.from_rotvec(orient[0])
    relative = np.stack([(first.inv() * Rotation.from_rotvec(o)).as_rotvec() for o in orient])
    transl = stacked.transl.detach().cpu().double().numpy().reshape(frames, -1)
    pose = stacked.body_pose.detach().cpu().double().numpy()
    channels = np.concatenate([relative.reshape(frames, -1), transl, pose.reshape(frames, -1)], axis=1)
    n_orient, n_transl = relative.reshape(frames, -1).shape[1], transl.shape[1]
    per_person = np.broadcast_to(np.asarray(strength, dtype=np.float64), (people,))
    columns = np.concatenate([np.repeat(per_person, block.shape[1] // people)
                              for block in (relative.reshape(frames, -1), transl, pose.reshape(frames, -1))])
    smoothed = robust_whittaker(channels, columns, frame_weights=frame_weights)
    relative = smoothed[:, :n_orient].reshape(frames, people, 3)
    orient = np.stack([(first * Rotation.from_rotvec(r)).as_rotvec() for r in relative])
    like = stacked.transl
    tensor = lambda a, shape: torch.as_tensor(a, dtype=like.dtype, device=like.device).reshape(shape)  # noqa: E731
    out = stacked.replace(global_orient=tensor(orient, stacked.global_orient.shape),
                          transl=tensor(smoothed[:, n_orient:n_orient + n_transl], stacked.transl.shape),
                          body_pose=tensor(smoothed[:, n_orient + n_transl:], stacked.body_pose.shape),
                          shape=stacked.shape.detach().clone())
    return [out.select(slice(t * people, (t + 1) * people)) for t in range(frames)]


def smoother_matrix(frames: int, strength: float) -> np.ndarray:
    """(I + strength D'D)^-1, D the second difference over ``frames``: the plain Whittaker smoother."""
    second = np.diff(np.eye(frames), 2, axis=0)
    return np.linalg.inv(np.eye(frames) + strength * second.T @ second)


def robust_whittaker(values: np.ndarray, strength, rounds: int = 3, frame_weights=None) -> np.ndarray:
    """Each column of ``values`` (frames, channels) smoothed (see :func:`smooth_span`); ``strength``: one for
    every column or one per column (0: the column is kept); ``frame_weights`` (frames,): each frame's weight
    of its data term, sum v (x - y)^2 (None: 1 everywhere; a frame weighing more is followed more closely)."""
    frames = len(values)
    data = np.ones(frames) if frame_weights is None else np.asarray(frame_weights, dtype=np.float64)
    strength = np.broadcast_to(np.asarray(strength, dtype=np.float64), (values.shape[1],))
    if frames < 3 or not (strength > 0).any():
        return values.copy()
    second = np.diff(np.eye(frames), 2, axis=0)  # (frames - 2, frames)
    weights = np.ones((frames - 2, values.shape[1]))
    out = values.copy()
    for _round in range(rounds):
        for c in np.flatnonzero(strength > 0):
            system = np.diag(data) + strength[c] * second.T @ (weights[:, c, None] * second)
            out[:, c] = np.linalg.solve(system, data * values[:, c])
        curvature = second @ out
        spread = 1.4826 * np.median(np.abs(curvature - np.median(curvature, axis=0)), axis=0) + 1e-12
        weights = np.minimum(1.0, ROBUST_SIGMAS * spread / np.maximum(np.abs(curvature), 1e-12))
    return out


def keypoint_strength(problems: list[FitProblem], person: int, grid: np.ndarray = STRENGTH_GRID) -> float:
    """The Whittaker strength (as :func:`smoother_matrix`'s) that the generalised cross-validation chooses for
    ``person``'s 2D keypoint tracks over the frames, one strength for all: the one minimising frames x RSS /
    (frames - trace of the smoother)^2 over ``grid``. A track is a keypoint's x and y confident above
    :data:`TRACK_CONFIDENCE` in at least half the frames; its other frames are interpolated from its neighbours
    (a few missing points per frame; the exact weighted smoother per track costs seconds on 100 frames).
    Keypoints that move within their noise choose the strongest (a straight line fits them as well as any
    path), a real move a weaker one. 0.0 when fewer than 4 frames or no track."""
    frames = len(problems)
    points = np.stack([np.asarray(p.keypoints[person], dtype=np.float64) for p in problems])  # (T, K, 3)
    observed = points[..., 2] > TRACK_CONFIDENCE
    kept = np.flatnonzero(observed.sum(axis=0) >= max(4, frames // 2))
    if frames < 4 or not len(kept):
        return 0.0
    time = np.arange(frames)
    tracks = np.stack([np.interp(time, time[observed[:, k]], points[observed[:, k], k, axis])
                       for k in kept for axis in (0, 1)], axis=1)  # (T, 2 K')
    second = np.diff(np.eye(frames), 2, axis=0)
    eigenvalues, vectors = np.linalg.eigh(second.T @ second)
    power = ((vectors.T @ tracks) ** 2).sum(axis=1)  # the tracks' energy per eigenvector
    gains = 1.0 / (1.0 + np.outer(grid, np.maximum(eigenvalues, 0.0)))  # (grid, T): the smoother's, per eigenvector
    rss = ((1.0 - gains) ** 2 * power).sum(axis=1)
    score = frames * rss / (frames - gains.sum(axis=1)) ** 2
    return float(grid[int(np.argmin(score))])


def huber(difference: torch.Tensor, scale: float) -> torch.Tensor:
    """Huber of the vectors' norms (m): quadratic up to ``scale``, linear beyond (same value and slope there)."""
    norm = (difference.pow(2).sum(-1) + 1e-12).sqrt()
    return torch.where(norm <= scale, norm.pow(2), 2 * scale * norm - scale ** 2)


def carried_state(state: dict, carry: str) -> dict | None:
    """What the next frame's optimizer starts from (see :func:`fit_span`'s ``carry``)."""
    if carry == "none":
        return None
    if carry == "scale":
        for entry in state["state"].values():
            entry["exp_avg"].zero_()
    return state


def joint_acceleration(model, params_per_frame) -> float:
    """Mean norm (m / frame^2) of the second difference of the BODY_25 joints over frames."""
    with torch.no_grad():
        joints = torch.stack([model.keypoints(model.forward(p), "body25") for p in params_per_frame])
    if len(joints) < 3:
        return 0.0
    return float((joints[2:] - 2 * joints[1:-1] + joints[:-2]).norm(dim=-1).mean())


def unchanged_frames(results: list[FitResult]) -> list[bool]:
    """Per warm-started frame (the second result on): did it return its start, the previous frame's
    pose and placement, exactly (no step beat the start, so the Fitter's best iterate is the start)?"""
    fields = ("global_orient", "transl", "body_pose")
    return [all(torch.equal(getattr(a.params, n), getattr(b.params, n)) for n in fields)
            for a, b in zip(results, results[1:])]


def span_problems(project, item, pair, start: int, end: int) -> list[FitProblem]:
    """One problem per frame ``start..end`` of a video item's pair: keypoints of the frame, signature there."""
    from contactlab.errors import ContactLabError
    from contactlab.fit.camera import item_camera
    from contactlab.video.item import video_keypoint_files
    from contactlab.video.keypoints import frame_people
    from contactlab.video.spans import pair_spans, signature_at

    files = video_keypoint_files(project, item)
    if not files:
        raise ContactLabError("the video item has no per-frame keypoints to fit", file=project.location,
                              entry=item.name, field="keypoints")
    camera = item_camera(item)
    spans = pair_spans(pair)
    ids = (pair.annotation.person_a, pair.annotation.person_b)
    problems = []
    for frame in range(start, end + 1):
        people = {p.idx: p for p in frame_people(files, frame)}
        missing = [i for i in ids if i not in people or not people[i].keypoints]
        if missing:
            raise ContactLabError(f"no keypoints of person {missing[0]} in frame {frame}", file=files[frame])
        signature = signature_at(spans, frame)
        problems.append(FitProblem(
            keypoints=[np.asarray(people[i].keypoints, dtype=np.float64) for i in ids], camera=camera,
            layout="body25", region_pairs=np.asarray(signature, dtype=np.int64).reshape(-1, 2),
            entry=f"{item.name} frame {frame}"))
    return problems


def fit_pair_span(project, pair, frame: int, model, *, smoothness: float = DEFAULT_SMOOTHNESS,
                  warm_steps: int | None = None, refine: int | None = None,
                  progress: Callable[[int, FitResult], None] | None = None):
    """Fit the span of ``pair`` (a video item's) covering ``frame`` and store one fit per frame (kind ``fit``,
    ``metrics["frame"]``, ``metrics["span"]``), in one transaction after the last frame; the span's first frame
    starts from its current fit (or the frame before's), so a refit continues. ``refine``: :func:`fit_span`'s
    (None: :data:`REFINE_STEPS`). Returns (the span, the results, wall seconds per frame)."""
    import time

    from contactlab.errors import ContactLabError
    from contactlab.video.spans import pair_spans, span_at

    if smoothness < 0:
        raise ContactLabError(f"--smoothness must be >= 0, got {smoothness}", field="--smoothness")
    if refine is not None and refine < 0:
        raise ContactLabError(f"--refine must be >= 0, got {refine}", field="--refine")
    span = span_at(pair_spans(pair), frame, required=True)
    problems = span_problems(project, project.item(pair.item_id), pair, span.start, span.end)
    problems[0].init_params = frame_warm_start(project, pair, span.start, model)
    start = time.monotonic()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one thread, as every fit here; restored for an in-process caller
    try:
        results = fit_span(model, problems, smoothness=smoothness, warm_steps=warm_steps, refine=refine,
                           progress=progress)
    finally:
        torch.set_num_threads(threads)
    seconds = (time.monotonic() - start) / len(results)
    ids = (pair.annotation.person_a, pair.annotation.person_b)
    with project.edits():
        for k, result in enumerate(results, start=span.start):
            metrics = {n: float(v) for n, v in result.metrics.items() if isinstance(v, (int, float))}
            project.add_fit(pair.id, {ids[0]: result.params.select(0), ids[1]: result.params.select(1)},
                            metrics | {"frame": k, "span": [span.start, span.end], "smoothness": smoothness})
    return span, results, seconds


def frame_warm_start(project, pair, frame: int, model=None):
    """Where a fit of a video's ``frame`` starts: that frame's current fit, else the previous frame's
    (:meth:`Project.current_fit` of the frame); None when neither is fitted yet."""
    from contactlab.body.posing import stored_params

    fit = project.current_fit(pair.id, frame) or project.current_fit(pair.id, frame - 1)
    if fit is None:
        return None
    return stored_params(fit.params, (pair.annotation.person_a, pair.annotation.person_b), model,
                         source=f"fit {fit.id}")


def frame_job(project, item, pair, job, frame: int):
    """``job`` (the pair's :class:`~contactlab.fit.jobs.PairJob`) at a video's ``frame``: that frame's
    keypoints and the signature of the span there (``contactlab evaluate`` scores each frame's fit)."""
    import dataclasses

    problem = span_problems(project, item, pair, frame, frame)[0]
    return dataclasses.replace(job, entry=f"{job.entry} frame {frame}",
                               keypoints=[np.asarray(k).tolist() for k in problem.keypoints],
                               layouts=["body25", "body25"],
                               region_pairs=[tuple(int(v) for v in p) for p in problem.region_pairs],
                               facet_pairs=[])  # a frame's signature is region pairs only
