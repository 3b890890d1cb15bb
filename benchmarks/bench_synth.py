"""Synthetic scenes: time per scene, reached target distances, signature sizes, interpenetration.

``python benchmarks/bench_synth.py [--seeds N] [--sheet docs/synth.png]`` generates N
scenes of every kind and prints one line per scene and a summary; with
``--sheet`` it also writes a contact sheet of the first scene of each kind.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
import torch

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


def inside_counts(model, proxy, params) -> list[int]:
    """Vertices of each person inside the other (winding number on the proxy)."""
    with torch.no_grad():
        verts = model.forward(params).vertices
    return [int(proxy.inside(verts[p:p + 1], verts[1 - p:2 - p]).sum()) for p in (0, 1)]


def contact_sheet(images: list[np.ndarray], labels: list[str], columns: int = 3) -> np.ndarray:
    """The images on a grid, each labelled in its top-left corner."""
    import cv2

    height, width = images[0].shape[:2]
    rows = (len(images) + columns - 1) // columns
    sheet = np.full((rows * height, columns * width, 3), 255, np.uint8)
    for index, (image, label) in enumerate(zip(images, labels)):
        tile = image.copy()
        cv2.putText(tile, label, (12, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (20, 20, 20), 2, cv2.LINE_AA)
        row, col = divmod(index, columns)
        sheet[row * height:(row + 1) * height, col * width:(col + 1) * width] = tile
    return sheet


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2, help="scenes per kind")
    parser.add_argument("--sheet", help="write a contact sheet PNG of the first scene of each kind")
    args = parser.parse_args()

    from contactlab.annotate.regions import load_region_scheme
    from contactlab.body import load_body_model
    from contactlab.body.proxy import load_proxy
    from contactlab.synth import KINDS, generate_scene
    from contactlab.synth.project import write_png

    model, scheme = load_body_model("anny"), load_region_scheme("anny")
    proxy = load_proxy(model)
    generate_scene(model, "handshake", 10_000, scheme=scheme)  # warm-up (render context, caches)
    times, worst_target, worst_pair, insides, firsts = [], [], [], [], []
    for kind in KINDS:
        for seed in range(args.seeds):
            start = time.perf_counter()
            scene = generate_scene(model, kind, seed, scheme=scheme)
            times.append(time.perf_counter() - start)
            inside = inside_counts(model, proxy, scene.params)
            worst_target.append(float(scene.target_distances.max()))
            worst_pair.append(float(scene.contacts.distances.max()) if len(scene.contacts) else float("nan"))
            insides.append(max(inside))
            print(f"{kind:17s} seed {seed}: {times[-1]:5.2f} s  targets max {1000 * worst_target[-1]:5.1f} mm  "
                  f"signature {len(scene.contacts):2d} pairs (max {1000 * worst_pair[-1]:4.1f} mm)  inside {inside}")
            if seed == 0:
                firsts.append(scene)
    print(f"time per scene: median {np.median(times):.2f} s, max {np.max(times):.2f} s "
          f"(torch threads during generation: 1; machine load {os.getloadavg()[0]:.1f})")
    print(f"designed targets reached (< 1.3 cm): {np.mean(np.array(worst_target) < 0.013):.0%} of scenes; "
          f"worst {1000 * max(worst_target):.1f} mm")
    print(f"vertices inside the other body: median {np.median(insides):.0f}, max {max(insides)} (of {model.num_vertices})")
    if args.sheet:
        write_png(args.sheet, contact_sheet([s.image for s in firsts], [s.kind.replace("_", " ") for s in firsts]))
        print(f"wrote {args.sheet}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
