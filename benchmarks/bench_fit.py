"""Speed and accuracy of the two-person fitter; prints its figures.

    python benchmarks/bench_fit.py [--speed] [--accuracy N] [--threads T]

Speed: time per iteration of the body forward/backward and of each term, of
the whole step, the first progress event and a converged two-stage fit,
with the interpenetration term on and off. Accuracy: N synthetic scenes
(contactlab.synth when present, else the tests' stand-in scenes) fitted
from the ground truth perturbed (10 cm, 0.1 rad per joint, average shape):
PCC at 5 cm, MPJPE, PA-MPJPE, inside vertices before and after,
reprojection error.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def _timed(fn, repeat: int = 10) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - start) / repeat * 1000.0


def bench_speed(model, scenes) -> None:
    from contactlab.fit.config import FitConfig
    from contactlab.fit.fitter import Fitter

    scene, problem, regions = scenes[0]
    fitter = Fitter(model, problem, region_vertices=regions)
    fitter._enter_stage(1)  # every term active
    params = fitter._current_params()

    def body():
        out = model.forward(params)
        out.vertices.sum().backward()

    print(f"body forward+backward (2 people): {_timed(body):7.1f} ms")
    with torch.no_grad():
        fixed = model.forward(params).vertices
    for term in ("keypoints", "pose_prior", "init_pose", "shape", "contact", "facets", "penetration"):
        vertices = fixed.clone().requires_grad_(True)

        def one():
            values = fitter._term_values(vertices, params)
            if term in values and values[term].requires_grad:
                values[term].backward()

        only = {k: (1.0 if k == term else 0.0) for k in fitter._weights}
        fitter._weights, saved = only, fitter._weights
        print(f"  term {term:12s} forward+backward: {_timed(one):7.2f} ms")
        fitter._weights = saved
    for label, penetration in (("on", True), ("off", False)):
        fitter = Fitter(model, problem, FitConfig(penetration=penetration), region_vertices=regions)
        first = []
        start = time.perf_counter()
        result = fitter.run(lambda e: first.append(time.perf_counter() - start) if not first else None)
        seconds = time.perf_counter() - start
        stage2 = [h for h in result.history if h["stage"] == 1]
        print(f"converged fit, interpenetration {label:3s}: {seconds:5.2f} s, {result.iterations} steps "
              f"({seconds / result.iterations * 1000:.1f} ms/step, stage 2 {len(stage2)} steps), "
              f"first event {first[0] * 1000:.0f} ms, stop: {result.reason}")


def _scenes(model, count: int):
    from fit_scene import Scene, make_scene, perturbed_problem, stand_in_regions

    try:
        from contactlab.annotate.regions import load_region_scheme
        from contactlab.synth.scene import generate_scene
        from contactlab.synth.kinds import KINDS

        scheme = load_region_scheme("anny")
        regions = [scheme.region_vertices(r) for r in range(75)]
        kinds = sorted(KINDS)
        out = []
        for n in range(count):
            s = generate_scene(model, kinds[n % len(kinds)], n, scheme, render=False)
            with torch.no_grad():
                vertices = model.forward(s.params).vertices
            scene = Scene(s.params, vertices, s.camera, [s.keypoints[0], s.keypoints[1]],
                          np.asarray(s.contacts.region_pairs), np.asarray(s.contacts.facet_pairs))
            out.append((scene, perturbed_problem(scene, model, seed=n), regions))
        print(f"scenes: {count} from contactlab.synth ({', '.join(kinds)})")
        return out
    except ImportError as exc:
        print(f"scenes: contactlab.synth unavailable ({exc}); using the tests' stand-in scenes")
    regions, vertex_region = stand_in_regions(model)
    scenes = [make_scene(model, regions, vertex_region, seed=n) for n in range(count)]
    return [(s, perturbed_problem(s, model, seed=n), regions) for n, s in enumerate(scenes)]


def bench_accuracy(model, scenes) -> None:
    from contactlab.body.proxy import load_proxy
    from contactlab.fit import metrics
    from contactlab.fit.fitter import Fitter

    proxy = load_proxy(model)
    rows = []
    for scene, problem, regions in scenes:
        start = time.perf_counter()
        result = Fitter(model, problem, region_vertices=regions).run()
        seconds = time.perf_counter() - start
        rows.append(_scene_row(model, proxy, scene, problem, result, regions, seconds))
        print("  " + " ".join(f"{k}={v:.3g}" for k, v in rows[-1].items()))
    mean = {k: float(np.nanmean([r[k] for r in rows])) for k in rows[0]}
    print("mean: " + " ".join(f"{k}={v:.3g}" for k, v in mean.items()))


def _scene_row(model, proxy, scene, problem, result, regions, seconds) -> dict[str, float]:
    from contactlab.fit import metrics

    row = {}
    with torch.no_grad():
        before = model.forward(problem.init_params).vertices
        after = model.forward(result.params).vertices
    for label, vertices in (("start", before), ("fit", after)):
        d = metrics.region_distances(vertices[0], vertices[1], scene.region_pairs, regions)
        row[f"pcc5_{label}"] = float(metrics.pcc(d)[1]) if len(d) else np.nan
        joints, truth = model.keypoints(vertices, "coco17"), model.keypoints(scene.vertices, "coco17")
        row[f"mpjpe_{label}"] = np.mean([metrics.mpjpe(joints[p], truth[p]) for p in range(2)])
        row[f"pampjpe_{label}"] = np.mean([metrics.pa_mpjpe(joints[p], truth[p]) for p in range(2)])
        row[f"inside_{label}"] = metrics.interpenetration(vertices, model.faces, proxy)["inside_vertices"]
        projected = scene.camera.project(model.keypoints(vertices, "body25"))
        row[f"reproj_px_{label}"] = float(np.nanmean([metrics.reprojection_errors(projected[p], scene.keypoints[p]) for p in range(2)]))
    row["inside_truth"] = metrics.interpenetration(scene.vertices, model.faces, proxy)["inside_vertices"]
    row["steps"], row["seconds"] = result.iterations, seconds
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed", action="store_true")
    parser.add_argument("--accuracy", type=int, default=0, metavar="N")
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    from contactlab.body import load_body_model

    model = load_body_model("anny")
    scenes = _scenes(model, max(1, args.accuracy))
    print(f"torch threads: {torch.get_num_threads()}")
    if args.speed or not args.accuracy:
        bench_speed(model, scenes)
    if args.accuracy:
        bench_accuracy(model, scenes)


if __name__ == "__main__":
    main()
