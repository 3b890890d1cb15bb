"""Frames on demand (contactlab.video.frames): scrub rate of a 1080p video, memory over 10,000 frames.

Makes its own synthetic videos with OpenCV's VideoWriter (mp4v, else MJPG),
in a temporary folder:

- rate: a ``--rate-frames``-frame 1920x1080 video, read forward (playback),
  stepped back one frame at a time, and at random frames (scrubbing); frames
  per second of decoded RGB frames, target >= 25 (issue 16); then playback,
  the scrub and the random frames shown by the window's image view and
  timeline (offscreen Qt): decoded, shown and painted, read directly and
  through ``ReadAhead`` (the timeline's reader: the next frames decoded in a
  thread); ``--busy`` keeps another core busy with a second process.
- memory: a ``--memory-frames``-frame video at ``--memory-size`` read through
  once with the frame source's cache; RSS before and after (flat: the cache
  holds at most 32 frames).
- fit: a synthetic handshake sequence (``contactlab.synth.video``) long
  enough that its contact span has ``--fit-frames`` frames; that many frames
  of the span (from its first) fitted with
  ``contactlab.fit.temporal.fit_span`` (one thread; the first frame cold,
  the others warm-started with ``fit.temporal.WARM_STEPS`` steps or
  ``--warm-steps``): wall and CPU seconds per warm-started frame (target
  <= 0.5 on one core), PCC at 5 cm over the span's frames
  (target >= 95 %), joint acceleration against the ground truth's (target
  <= 2x), the joints' motion against the truth's, how many warm frames
  return their start unchanged, the reprojection error (``--per-frame``:
  each frame's).

    .venv/bin/python benchmarks/bench_video.py [--rate-frames 120] [--busy] [--memory-frames 10000] [--memory-size 640x360]
        [--fit-frames 12] [--whole] [--per-frame] [--warm-lr-scale S] [--carry none|state|scale] [--pose-anchor W]
"""

from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from contactlab.video.frames import ReadAhead, open_frames, write_video
from measure import rss_mb

RATE_TARGET = 25.0


def synthetic_frames(count: int, width: int, height: int):
    """A moving gradient with a moving square: codecs cannot reduce it to nothing."""
    x = np.linspace(0, 255, width, dtype=np.float32)[None, :]
    y = np.linspace(0, 255, height, dtype=np.float32)[:, None]
    for k in range(count):
        image = np.empty((height, width, 3), np.uint8)
        image[..., 0] = (x + 3 * k) % 256
        image[..., 1] = (y + 5 * k) % 256
        image[..., 2] = ((x + y) / 2 + 7 * k) % 256
        side = height // 6
        left = (k * 17) % (width - side)
        image[height // 3:height // 3 + side, left:left + side] = 255
        yield image


def scrub_plan(rng: random.Random, count: int) -> list[int]:
    """A timeline drag: back and forth by 1 to 8 frames, changing direction now and then."""
    index, step, plan = count // 2, 1, []
    for _ in range(count):
        if rng.random() < 0.1:
            step = -step
        index = min(count - 1, max(0, index + step * rng.randint(1, 8)))
        plan.append(index)
    return plan


def rate(frames, indices) -> tuple[float, float]:
    """(frames per second of wall time, CPU milliseconds per frame)."""
    start, cpu = time.perf_counter(), time.process_time()
    for index in indices:
        frames.frame(index)
    return len(indices) / (time.perf_counter() - start), 1000 * (time.process_time() - cpu) / len(indices)


def write_rate_video(path: Path, count: int) -> None:
    start = time.perf_counter()
    codec = write_video(path, synthetic_frames(count, 1920, 1080), fps=25)
    print(f"1080p video: {count} frames, {codec}, written in {time.perf_counter() - start:.1f} s, "
          f"{path.stat().st_size / 1e6:.1f} MB")


def bench_rate(path: Path, count: int) -> None:
    rng = random.Random(0)
    plans = {
        "forward (playback)": list(range(count)),
        "step back": list(range(count - 1, -1, -1)),
        "scrub (jumps of 1..8)": scrub_plan(rng, count),
        "random frames": [rng.randrange(count) for _ in range(min(count, 60))],
    }
    for label, indices in plans.items():
        with open_frames(path) as frames:  # a fresh source: only what the plan itself caches
            fps, cpu_ms = rate(frames, indices)
        verdict = "ok" if fps >= RATE_TARGET else "BELOW"
        print(f"  {label:20s} {fps:7.1f} frames/s decoded, {cpu_ms:5.1f} CPU ms per frame  "
              f"(target >= {RATE_TARGET:.0f}: {verdict}; load {os.getloadavg()[0]:.1f})")
    shown = [("playback at 25 frames/s", "forward (playback)", 25.0)] + [
        (label, label, None) for label in ("forward (playback)", "scrub (jumps of 1..8)", "random frames")]
    for title, label, pace in shown:
        for reader in ("direct", "read-ahead"):
            source = open_frames(path)
            with ReadAhead(source) if reader == "read-ahead" else source as frames:
                fps, cpu_ms, wait_ms = shown_rate(frames, plans[label], pace)
                ahead = f", {frames.read_ahead} read ahead" if reader == "read-ahead" else ""
            verdict = "ok" if fps >= RATE_TARGET - (1 if pace else 0) else "BELOW"
            print(f"  {title:23s} {fps:6.1f} frames/s shown ({reader}{ahead}): waits {wait_ms:5.1f} ms per frame "
                  f"for it, {cpu_ms:5.1f} CPU ms per frame (both threads)  (target >= {RATE_TARGET:.0f}: {verdict}; "
                  f"load {os.getloadavg()[0]:.1f})")


def shown_rate(frames, indices, pace: float | None = None) -> tuple[float, float, float]:
    """Frames per second shown: decoded, put in the image view (ImageView.show_frame) and painted with the
    timeline (offscreen Qt, one 1100x700 image view over the timeline, as in the window); the CPU ms of
    the process per frame shown; the wall ms per frame the window waits for its frame (``frames.frame``).
    ``pace``: frames per second of a playback clock (as the window's timer: the due frame is shown, the
    late ones skipped); None: as fast as the frames come."""
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6.QtWidgets import QApplication, QVBoxLayout, QWidget

    from contactlab.app.views import ImageView, TimelineView

    app = QApplication.instance() or QApplication([])
    box = QWidget()
    layout = QVBoxLayout(box)
    image_view, timeline = ImageView(), TimelineView()
    layout.addWidget(image_view, 1)
    layout.addWidget(timeline)
    box.resize(1100, 760)
    box.show()
    image_view.set_image(frames.frame(indices[0]))
    timeline.set_state(frames.count, indices[0], [(10, 30, [])])
    app.processEvents()
    painted, waited, shown_at = timeline.shown, 0.0, None
    start, cpu = time.perf_counter(), time.process_time()
    position = 0
    while position < len(indices):
        index = indices[position]
        before = time.perf_counter()
        pixels = frames.frame(index)
        waited += time.perf_counter() - before
        image_view.show_frame(pixels)  # as the window does: new pixels, the cursor moved, one paint of both
        timeline.set_frame(index)
        app.processEvents()
        if pace is None:
            position += 1
            continue
        due = start + (position + 1) / pace  # the next frame's time; a late one is skipped
        now = time.perf_counter()
        if now < due:
            time.sleep(due - now)
        position = max(position + 1, int((time.perf_counter() - start) * pace))
    seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    box.close()
    shown = timeline.shown - painted  # frames actually painted
    return shown / seconds, 1000 * cpu / max(shown, 1), 1000 * waited / max(shown, 1)


def bench_memory(folder: Path, count: int, width: int, height: int) -> None:
    path = folder / "memory.mp4"
    start = time.perf_counter()
    codec = write_video(path, synthetic_frames(count, width, height), fps=25)
    print(f"{width}x{height} video: {count} frames, {codec}, written in {time.perf_counter() - start:.1f} s")
    with open_frames(path) as frames:
        before = rss_mb()
        marks = {}
        start = time.perf_counter()
        for index in range(frames.count):
            frames.frame(index)
            if index + 1 in (count // 10, count // 2, count):
                marks[index + 1] = rss_mb()
        seconds = time.perf_counter() - start
        print(f"  read {frames.count} frames in {seconds:.1f} s ({frames.count / seconds:.0f} frames/s), "
              f"{frames.cached()} cached")
    trail = ", ".join(f"{mb:.0f} MB after {n}" for n, mb in marks.items())
    print(f"  RSS {before:.0f} MB before; {trail}")


def sequence_for_span(model, scheme, frames: int, seed: int = 0):
    """A synthetic handshake sequence whose contact span has at least ``frames`` frames (the span is
    about 0.4 of the sequence: the hold and the ends of both ramps)."""
    from contactlab.synth.scene import generate_scene
    from contactlab.synth.video import generate_video_scene

    scene = generate_scene(model, "handshake", seed, scheme=scheme, render=False)
    count = max(3, int(2.6 * frames) + 3)
    while True:
        video = generate_video_scene(model, scene, count, scheme=scheme, render=False)
        if video.span is None or video.span[1] - video.span[0] + 1 >= frames:
            return video
        count = int(count * 1.25) + 1


def bench_fit(count: int, warm_steps: int | None, smoothness: float, whole: bool = False,
              per_frame: bool = False, warm_lr_scale: float | None = None, carry: str | None = None,
              pose_anchor: float | None = None, refine: int | None = None, refine_weight: float | None = None,
              smoothing: float | None = None, refine_lr: float | None = None, refine_basis: float | None = None,
              data_strength: bool = True, seed: int = 0, contact_rounds: int | None = None,
              contact_tolerance: float | None = None, backward: bool | None = None,
              contact_weight: float | None = None) -> None:
    import torch

    from contactlab.annotate.regions import load_region_scheme
    from contactlab.body import load_body_model
    from contactlab.fit.metrics import region_distances
    from contactlab.fit.problem import FitProblem
    from contactlab.fit.temporal import (
        BACKWARD, CONTACT_ROUNDS, CONTACT_TOLERANCE, CONTACT_WEIGHT, REFINE_ACCELERATION, REFINE_BASIS, REFINE_LR_SCALE, REFINE_STEPS, SMOOTHING, WARM_CARRY, WARM_LR_SCALE, WARM_POSE_ANCHOR, WARM_STEPS, fit_span,
        joint_acceleration, keypoint_strength, unchanged_frames,
    )

    torch.set_num_threads(1)
    model, scheme = load_body_model("anny"), load_region_scheme("anny")
    if whole:  # the whole approach-touch-release sequence of ``count`` frames
        from contactlab.synth.scene import generate_scene
        from contactlab.synth.video import generate_video_scene

        scene = generate_scene(model, "handshake", seed, scheme=scheme, render=False)
        video = generate_video_scene(model, scene, count, scheme=scheme, render=False)
        frames = range(count)
    else:
        video = sequence_for_span(model, scheme, count, seed)
        if video.span is None:
            print("  fit: the sequence has no contact span")
            return
        start = video.span[0]
        frames = range(start, start + count)  # the first ``count`` frames of the contact span, as ``span fit``
    problems = [FitProblem(keypoints=list(video.keypoints[k]), camera=video.scene.camera, layout="body25",
                           region_pairs=np.asarray(video.signatures[k], dtype=np.int64).reshape(-1, 2),
                           entry=f"frame {k}") for k in frames]
    marks: list[tuple[float, float]] = []  # (wall, CPU) after each frame

    def frame_done(_frame, _result) -> None:
        marks.append((time.perf_counter(), time.process_time()))

    load = os.getloadavg()[0]
    began = (time.perf_counter(), time.process_time())
    warm_lr_scale = WARM_LR_SCALE if warm_lr_scale is None else warm_lr_scale
    carry = carry or WARM_CARRY
    pose_anchor = WARM_POSE_ANCHOR if pose_anchor is None else pose_anchor
    refine = REFINE_STEPS if refine is None else refine
    refine_weight = REFINE_ACCELERATION if refine_weight is None else refine_weight
    smoothing = SMOOTHING if smoothing is None else smoothing
    refine_lr = REFINE_LR_SCALE if refine_lr is None else refine_lr
    refine_basis = REFINE_BASIS if refine_basis is None else refine_basis
    contact_rounds = CONTACT_ROUNDS if contact_rounds is None else contact_rounds
    backward = BACKWARD if backward is None else backward
    contact_weight = CONTACT_WEIGHT if contact_weight is None else contact_weight
    contact_tolerance = CONTACT_TOLERANCE if contact_tolerance is None else contact_tolerance
    results = fit_span(model, problems, warm_steps=warm_steps, smoothness=smoothness, warm_lr_scale=warm_lr_scale,
                       carry=carry, pose_anchor=pose_anchor, refine=refine, refine_weight=refine_weight,
                       smoothing=smoothing, refine_lr_scale=refine_lr, refine_basis=refine_basis,
                       data_strength=data_strength, contact_rounds=contact_rounds,
                       contact_tolerance=contact_tolerance, backward=backward,
                       contact_weight=contact_weight, progress=frame_done)
    ended = (time.perf_counter(), time.process_time())
    seconds = (ended[0] - began[0]) / len(results)
    refine_wall, refine_cpu = ended[0] - marks[-1][0], ended[1] - marks[-1][1]
    warm = len(results) - 1
    warm_wall = (marks[-1][0] - marks[0][0]) / max(warm, 1)
    warm_cpu = (marks[-1][1] - marks[0][1]) / max(warm, 1)
    vertex_region = np.asarray(scheme.vertex_region)
    regions = [np.flatnonzero(vertex_region == r) for r in range(75)]
    hits, frame_hits, frame_distances = [], [], []
    for k, result in zip(frames, results):
        with torch.no_grad():
            vertices = model.forward(result.params).vertices
        pairs = np.asarray(video.signatures[k], dtype=np.int64).reshape(-1, 2)
        distances = region_distances(vertices[0], vertices[1], pairs, regions) if len(pairs) else np.zeros(0)
        frame_distances.append(distances)
        frame_hits.append(list(frame_distances[-1] < 0.05))
        hits += frame_hits[-1]
    with torch.no_grad():  # how the joints' motion from the span's first frame follows the ground truth's
        fitted_joints = torch.stack([model.keypoints(model.forward(r.params), "body25") for r in results])
        true_joints = torch.stack([model.keypoints(model.forward(video.params_at(k)), "body25") for k in frames])
    motion = ((fitted_joints - fitted_joints[:1]) - (true_joints - true_joints[:1])).norm(dim=-1).mean(dim=(1, 2))
    truth_motion = (true_joints - true_joints[:1]).norm(dim=-1).mean(dim=(1, 2))
    fitted = joint_acceleration(model, [r.params for r in results])
    truth = joint_acceleration(model, [video.params_at(k) for k in frames])
    ratio = fitted / truth if truth > 0 else float("inf")
    steps = [r.iterations for r in results]
    strengths = ("fixed" if not data_strength else
                 "from the keypoints " + ", ".join(f"{keypoint_strength(problems, p):.3g}" for p in range(2)))
    where = "the whole sequence" if whole else f"the contact span {video.span[0]}..{video.span[1]}"
    print(f"fit: frames {frames[0]}..{frames[-1]} ({count}) of {where} (seed {seed}) "
          f"of a {len(video.offsets)}-frame handshake (load {load:.1f} at the start, {os.getloadavg()[0]:.1f} at "
          f"the end), warm-started frames: "
          f"{'the full schedule' if warm_steps == 0 else f'at most {warm_steps or WARM_STEPS} steps'}"
          f" at {warm_lr_scale:g}x the rate, Adam state carried: {carry}, pose anchor "
          f"{'the stage' + chr(39) + 's' if pose_anchor is None else f'{pose_anchor:g}'}"
          f", smoothness {smoothness:g}, open contact: at most {contact_rounds} more rounds beyond "
          f"{100 * contact_tolerance:g} cm, backward pass from contact: {'yes' if backward else 'no'}, contact frames weigh {contact_weight:g} in the "
          f"refinement's smoothing; steps per frame {steps[0]} then {np.mean(steps[1:]):.1f}; joint refinement "
          f"of the span: {f'{refine} steps, acceleration weight {refine_weight:g}, smoothing {smoothing:g}, rate {refine_lr:g}x, basis {refine_basis:g}, strengths {strengths}' if refine else 'none'}")
    print(f"  warm-started frames: {warm_wall:.2f} s per frame wall, {warm_cpu:.2f} CPU-s per frame "
          f"(target <= 0.5 on one core: {'ok' if warm_cpu <= 0.5 else 'ABOVE'}); all frames {seconds:.2f} s per frame"
          f" wall (the first frame, fitted cold: {marks[0][0] - began[0]:.1f} s)")
    if refine or backward:
        print(f"  after the per-frame pass (backward pass, joint refinement): {refine_cpu:.1f} CPU-s ({refine_cpu / len(results):.2f} per frame; {refine_wall:.1f} s "
              f"wall); warm frame + refinement {warm_cpu + refine_cpu / len(results):.2f} CPU-s per frame (target <= 0.5)")
    print(f"  PCC@5cm {100 * np.mean(hits):.1f} % over the {len(hits)} region pairs of the fitted frames "
          "(target >= 95)")
    print(f"  joint acceleration {fitted * 1000:.4f} mm/frame^2, ground truth {truth * 1000:.4f} "
          f"({ratio:.2f}x, target <= 2x)")
    def second_difference(joints):  # (T - 2,) mean norm per frame
        return (joints[2:] - 2 * joints[1:-1] + joints[:-2]).norm(dim=-1).mean(dim=(1, 2))

    hips_f, hips_t = fitted_joints[:, :, 8:9], true_joints[:, :, 8:9]  # BODY_25 mid-hip: the placement
    print(f"  of which the placement (mid-hip) {1000 * float(second_difference(hips_f).mean()):.4f} (truth "
          f"{1000 * float(second_difference(hips_t).mean()):.4f}), the pose (joints from the mid-hip) "
          f"{1000 * float(second_difference(fitted_joints - hips_f).mean()):.4f} (truth "
          f"{1000 * float(second_difference(true_joints - hips_t).mean()):.4f}) mm/frame^2")
    frame_acceleration = [None, None] + [float(a) for a in second_difference(fitted_joints)]
    truth_acceleration = [None, None] + [float(a) for a in second_difference(true_joints)]
    print(f"  joints' motion from frame {frames[0]}: {1000 * float(motion.mean()):.1f} mm off the ground truth's on "
          f"average, {1000 * float(motion.max()):.1f} at worst (the ground truth moves {1000 * float(truth_motion.max()):.0f}"
          f" mm at most)")
    truth_steps = (true_joints[1:] - true_joints[:-1]).norm(dim=-1).mean(dim=(1, 2))
    fitted_steps = (fitted_joints[1:] - fitted_joints[:-1]).norm(dim=-1).mean(dim=(1, 2))
    unchanged = unchanged_frames(results)
    moving = [bool(t > 1e-4) for t in truth_steps]
    reprojection = [float(np.mean(r.metrics["reprojection_px"])) for r in results]
    print(f"  warm frames returning their start unchanged: {sum(unchanged)} of {warm} "
          f"({sum(u and m for u, m in zip(unchanged, moving))} of the {sum(moving)} where the ground truth moves); "
          f"reprojection {np.mean(reprojection[1:]):.1f} px mean over warm frames (first frame {reprojection[0]:.1f})")
    if per_frame:
        for i, k in enumerate(frames):
            moved = "" if i == 0 else (f"joints moved {1000 * float(fitted_steps[i - 1]):5.1f} mm (truth "
                                       f"{1000 * float(truth_steps[i - 1]):5.1f}){'  unchanged' if unchanged[i - 1] else ''}")
            accel = "" if i < 2 else (f", acceleration {1000 * frame_acceleration[i]:6.2f} (truth "
                                      f"{1000 * truth_acceleration[i]:5.2f})")
            contact = (f", contact {sum(frame_hits[i])} / {len(frame_hits[i])} ("
                       + ", ".join(f"{100 * d:.1f}" for d in frame_distances[i]) + " cm)") if frame_hits[i] else ""
            print(f"    frame {k:4d}{contact}: reprojection {reprojection[i]:5.1f} px, motion off the truth's "
                  f"{1000 * float(motion[i]):5.1f} mm, {steps[i]} steps{accel}  {moved}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate-frames", type=int, default=120, help="frames of the 1080p video (0: skip)")
    parser.add_argument("--memory-frames", type=int, default=10000)
    parser.add_argument("--memory-size", default="640x360", help="WIDTHxHEIGHT of the memory video")
    parser.add_argument("--fit-frames", type=int, default=12, help="frames of the fitted contact span (0: skip)")
    parser.add_argument("--smoothness", type=float, default=None, help="weight of the temporal term")
    parser.add_argument("--whole", action="store_true",
                        help="fit the whole approach-touch-release sequence of --fit-frames frames, not a span's first")
    parser.add_argument("--warm-lr-scale", type=float, default=None,
                        help="warm frames' learning rate, x the last stage's (default fit.temporal.WARM_LR_SCALE)")
    parser.add_argument("--carry", choices=("none", "state", "scale"), default=None,
                        help="what a warm frame's Adam optimizer takes from the previous frame's (fit_span's carry; "
                             "default fit.temporal.WARM_CARRY)")
    parser.add_argument("--pose-anchor", type=float, default=None,
                        help="weight of warm frames' pull to the previous frame's pose (default "
                             "fit.temporal.WARM_POSE_ANCHOR)")
    parser.add_argument("--refine", type=int, default=None,
                        help="steps of the joint refinement of the span (fit_span's refine; 0: none; default "
                             "fit.temporal.REFINE_STEPS)")
    parser.add_argument("--refine-weight", type=float, default=None,
                        help="weight of the joints' acceleration in the refinement (default "
                             "fit.temporal.REFINE_ACCELERATION)")
    parser.add_argument("--refine-lr", type=float, default=None,
                        help="the refinement's learning rate, x the warm stage's (default fit.temporal.REFINE_LR_SCALE)")
    parser.add_argument("--refine-basis", type=float, default=None,
                        help="strength of the smoother the refinement's steps go through (default "
                             "fit.temporal.REFINE_BASIS)")
    parser.add_argument("--smoothing", type=float, default=None,
                        help="strength of the span's smoother before the refinement (0: none; default "
                             "fit.temporal.SMOOTHING)")
    parser.add_argument("--fixed-strength", action="store_true",
                        help="the refinement's smoothers at --smoothing / --refine-basis for everyone, not raised to "
                             "each person's keypoints' own strength (fit.temporal.keypoint_strength)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the synthetic handshake (its poses, camera and keypoint noise)")
    parser.add_argument("--contact-rounds", type=int, default=None,
                        help="more warm schedules for a frame whose contact is open (fit_span's contact_rounds; 0: "
                             "none; default fit.temporal.CONTACT_ROUNDS)")
    parser.add_argument("--contact-tolerance", type=float, default=None,
                        help="a frame's contact is open beyond this region-pair distance, m (default "
                             "fit.temporal.CONTACT_TOLERANCE)")
    parser.add_argument("--backward", choices=("yes", "no"), default=None,
                        help="fit the frames before a first contact frame again backwards from it (fit_span's "
                             "backward; default fit.temporal.BACKWARD)")
    parser.add_argument("--contact-weight", type=float, default=None,
                        help="weight of the frames with contact in the refinement's smoothing (default "
                             "fit.temporal.CONTACT_WEIGHT; 1: as the others)")
    parser.add_argument("--per-frame", action="store_true", help="print each fitted frame's figures")
    parser.add_argument("--busy", action="store_true", help="keep another core busy with a second process")
    parser.add_argument("--warm-steps", type=int, default=None, help="steps of a warm-started frame (0: the full schedule)")
    args = parser.parse_args()
    import cv2

    cv2.setNumThreads(1)
    print(f"OpenCV {cv2.__version__}, one thread, load average {os.getloadavg()[0]:.1f}")
    width, height = (int(v) for v in args.memory_size.lower().split("x"))
    with tempfile.TemporaryDirectory(prefix="bench_video.") as tmp:
        if args.rate_frames:
            path = Path(tmp) / "rate.mp4"
            write_rate_video(path, args.rate_frames)
            busy = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.busy else None
            try:
                bench_rate(path, args.rate_frames)
            finally:
                if busy is not None:
                    busy.kill()
                    busy.wait()
        if args.memory_frames:
            bench_memory(Path(tmp), args.memory_frames, width, height)
    if args.fit_frames:
        from contactlab.fit.temporal import DEFAULT_SMOOTHNESS

        bench_fit(args.fit_frames, args.warm_steps, DEFAULT_SMOOTHNESS if args.smoothness is None else args.smoothness,
                  args.whole, args.per_frame, args.warm_lr_scale, args.carry, args.pose_anchor, args.refine,
                  args.refine_weight, args.smoothing, args.refine_lr, args.refine_basis, not args.fixed_strength,
                  args.seed, args.contact_rounds, args.contact_tolerance,
                  None if args.backward is None else args.backward == "yes", args.contact_weight)


if __name__ == "__main__":
    main()
