"""Frames on demand (contactlab.video.frames): scrub rate of a 1080p video, memory over 10,000 frames.

Makes its own synthetic videos with OpenCV's VideoWriter (mp4v, else MJPG),
in a temporary folder:

- rate: a ``--rate-frames``-frame 1920x1080 video, read forward (playback),
  stepped back one frame at a time, and at random frames (scrubbing); frames
  per second of decoded RGB frames, target >= 25 (issue 16).
- memory: a ``--memory-frames``-frame video at ``--memory-size`` read through
  once with the frame source's cache; RSS before and after (flat: the cache
  holds at most 32 frames).

    .venv/bin/python benchmarks/bench_video.py [--rate-frames 120] [--memory-frames 10000] [--memory-size 640x360]
"""

from __future__ import annotations

import argparse
import os
import random
import tempfile
import time
from pathlib import Path

import numpy as np

from contactlab.video.frames import open_frames, write_video

RATE_TARGET = 25.0


def rss_mb() -> float:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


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


def rate(frames, indices) -> float:
    start = time.perf_counter()
    for index in indices:
        frames.frame(index)
    return len(indices) / (time.perf_counter() - start)


def bench_rate(folder: Path, count: int) -> None:
    path = folder / "rate.mp4"
    start = time.perf_counter()
    codec = write_video(path, synthetic_frames(count, 1920, 1080), fps=25)
    print(f"1080p video: {count} frames, {codec}, written in {time.perf_counter() - start:.1f} s, "
          f"{path.stat().st_size / 1e6:.1f} MB")
    rng = random.Random(0)
    plans = {
        "forward (playback)": list(range(count)),
        "step back": list(range(count - 1, -1, -1)),
        "scrub (jumps of 1..8)": scrub_plan(rng, count),
        "random frames": [rng.randrange(count) for _ in range(min(count, 60))],
    }
    for label, indices in plans.items():
        with open_frames(path) as frames:  # a fresh source: only what the plan itself caches
            fps = rate(frames, indices)
        verdict = "ok" if fps >= RATE_TARGET else "BELOW"
        print(f"  {label:20s} {fps:7.1f} frames/s decoded  (target >= {RATE_TARGET:.0f}: {verdict})")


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate-frames", type=int, default=120)
    parser.add_argument("--memory-frames", type=int, default=10000)
    parser.add_argument("--memory-size", default="640x360", help="WIDTHxHEIGHT of the memory video")
    args = parser.parse_args()
    import cv2

    cv2.setNumThreads(1)
    print(f"OpenCV {cv2.__version__}, one thread, load average {os.getloadavg()[0]:.1f}")
    width, height = (int(v) for v in args.memory_size.lower().split("x"))
    with tempfile.TemporaryDirectory(prefix="bench_video.") as tmp:
        bench_rate(Path(tmp), args.rate_frames)
        if args.memory_frames:
            bench_memory(Path(tmp), args.memory_frames, width, height)


if __name__ == "__main__":
    main()
