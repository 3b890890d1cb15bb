"""The fit on the real FlickrCI3D sample, as a user runs it; prints the issue-10 figures.

    python benchmarks/bench_real.py [--keypoints openpose,vitpose] [--noise-runs 5] [--synth 6] [--synth-detail]
                                    [--synth-basins]

For each keypoint set: a fresh project (``contactlab import`` of the
signature with its images, then of the keypoints), ``contactlab fit
--workers 1`` from keypoints only, then per pair and pooled:

- PCC at 5 cm over the annotated region correspondences;
- outside the annotated contact regions: vertices inside the other body and
  the deepest one (generalised winding number on the full mesh, both
  directions: ``fit.metrics.penetration_depths``);
- mean reprojection of the confident keypoints (confidence >= 0.5) as % of
  the person's box height (the signature's box);
- fitting seconds per pair (the fits' own ``seconds``, one torch thread).

``--noise-runs N``: N more fits with N(0, 0.5 px) keypoint noise (seeds
1..N), the spread of the pooled PCC at 5 cm. ``--synth N``: N synthetic
scenes fitted from their keypoints only: PCC at 5 cm and PA-MPJPE
(``--synth-detail``: also per person, per kind and per COCO-17 joint;
``--synth-basins``: also fits started from the truth, at the default rates
and at 0.1x them, with every fit's criterion at one common evaluation:
whether the search or the objective loses the accuracy).
Needs ../shared/fixtures/flickrci3d-signatures-sample.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

SAMPLE = Path(__file__).resolve().parents[1].parent / "shared" / "fixtures" / "flickrci3d-signatures-sample"
KEYPOINT_FOLDERS = {"openpose": "keypoints", "vitpose": "vitpose"}
CONFIDENT = 0.5
TARGETS = "targets: PCC@5 >= 95 % pooled, every pair >= 80 %; outside contact <= 1 cm deepest, <= 50 inside; " \
          "reprojection <= 2 % of box height; noise spread <= 3 points; <= 5 s per pair"


def _cli(*argv: str) -> None:
    from contactlab.cli import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()) as err:
        code = main(list(argv))
    if code:
        raise SystemExit(f"contactlab {' '.join(argv)} failed: {err.getvalue().strip()}")


def imported_project(folder: Path, keypoints: str) -> Path:
    """A fresh project of the sample with ``keypoints`` (openpose / vitpose) attached."""
    project = folder / f"real-{keypoints}"
    _cli("import", str(project), str(SAMPLE / "interaction_contact_signature.json"), "--format", "flickrci3d")
    _cli("import", str(project), str(SAMPLE / KEYPOINT_FOLDERS[keypoints]), "--format", "openpose")
    return project


def add_noise(project_dir: Path, sigma: float, seed: int) -> None:
    """Add N(0, sigma) pixels to every detected keypoint of the project's persons."""
    from contactlab.io.store import Project

    rng = np.random.default_rng(seed)
    with Project.open(project_dir) as project:
        for item in project.items():
            for person in project.persons(item.id):
                if not person.keypoints:
                    continue
                kp = np.asarray(person.keypoints, dtype=np.float64)
                seen = kp[:, 2] > 0
                kp[seen, :2] += rng.normal(0.0, sigma, (int(seen.sum()), 2))
                project.update_person(person.id, keypoints=kp.tolist())


def fitted_pairs(project_dir: Path, model):
    """For every pair with a current fit: (item, its persons by idx, its camera, the pair, the fit, the
    two persons' ids, their posed (2, V, 3) vertices)."""
    from contactlab.body.posing import posed_vertices, stored_params
    from contactlab.fit.camera import item_camera
    from contactlab.io.store import Project

    with Project.open(project_dir) as project:
        for item in project.items():
            persons = {p.idx: p for p in project.persons(item.id)}
            camera = item_camera(item)
            for pair in project.pairs(item.id):
                fit = project.current_fit(pair.id)
                if fit is None:
                    continue
                ids = (pair.annotation.person_a, pair.annotation.person_b)
                yield item, persons, camera, pair, fit, ids, posed_vertices(model, stored_params(fit.params, ids, model))


def evaluate(project_dir: Path, model, scheme) -> dict:
    """Per pair: region distances, penetration outside contact, reprojection % of box."""
    from contactlab.fit import metrics

    regions = [scheme.region_vertices(r) for r in range(75)]
    rows = {}
    for item, persons, camera, pair, fit, ids, vertices in fitted_pairs(project_dir, model):
        ann = pair.annotation
        pairs = np.asarray(ann.region_pairs()).reshape(-1, 2)
        distances = metrics.region_distances(vertices[0], vertices[1], pairs, regions)
        depths = metrics.outside_contact(metrics.penetration_depths(vertices, model.faces), pairs,
                                         scheme.vertex_region)
        reproj = []
        for p, pid in enumerate(ids):
            person = persons[pid]
            target = np.asarray(person.keypoints, dtype=np.float64)
            with torch.no_grad():
                projected = camera.project(model.keypoints(vertices[p:p + 1], person.layout or "body25"))[0]
            errors = metrics.reprojection_errors(projected, target)
            confident = target[:, 2] >= CONFIDENT
            height = person.box[3] - person.box[1]
            reproj.append(100.0 * float(np.nanmean(errors[confident])) / height)
        rows[f"{item.name}_{pair.ord}"] = {
            "distances": distances, "inside": int((depths > 0).sum()), "deepest_cm": 100 * float(depths.max()),
            "reproj_pct": float(np.mean(reproj)), "seconds": float(fit.metrics.get("seconds_per_pair", fit.metrics.get("seconds", np.nan))),
        }
    return rows


def fit_and_evaluate(project_dir: Path, model, scheme) -> tuple[dict, float]:
    start, cpu = time.perf_counter(), time.process_time()
    _cli("fit", str(project_dir), "--workers", "1")
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    rows = evaluate(project_dir, model, scheme)
    for row in rows.values():
        row["cpu"] = cpu  # the fit command's CPU seconds: steadier than wall time under load
    return rows, wall


def pooled_pcc5(rows: dict) -> float:
    distances = np.concatenate([r["distances"] for r in rows.values()])
    return float((distances < 0.05).mean() * 100)


def print_rows(label: str, rows: dict, wall: float) -> None:
    print(f"== {label}")
    print(f"{'pair':22s} {'n':>3s} {'PCC@5':>6s} {'max cm':>7s} {'inside':>7s} {'deep cm':>8s} {'reproj %':>9s} {'s':>6s}")
    for name, r in rows.items():
        d = r["distances"]
        print(f"{name:22s} {len(d):3d} {100 * (d < 0.05).mean():6.1f} {100 * d.max():7.1f} {r['inside']:7d} "
              f"{r['deepest_cm']:8.2f} {r['reproj_pct']:9.2f} {r['seconds']:6.2f}")
    per_pair = [100 * (r["distances"] < 0.05).mean() for r in rows.values()]
    print(f"pooled PCC@5 {pooled_pcc5(rows):.1f} %  (mean of pairs {np.mean(per_pair):.1f}, worst pair {min(per_pair):.1f}); "
          f"inside outside contact max {max(r['inside'] for r in rows.values())} (mean {np.mean([r['inside'] for r in rows.values()]):.0f}); "
          f"deepest max {max(r['deepest_cm'] for r in rows.values()):.2f} cm; "
          f"reprojection mean {np.mean([r['reproj_pct'] for r in rows.values()]):.2f} % (max {max(r['reproj_pct'] for r in rows.values()):.2f}); "
          f"{np.nanmean([r['seconds'] for r in rows.values()]):.2f} s per pair (fit command wall {wall:.1f} s, "
          f"CPU {next(iter(rows.values()))['cpu']:.1f} s for {len(rows)} pairs = {next(iter(rows.values()))['cpu'] / len(rows):.1f} "
          f"CPU s per pair, model load included; load average {os.getloadavg()[0]:.1f})")


def bench_real(keypoints: str, noise_runs: int, model, scheme, render: tuple[str, Path] | None = None) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        clean = imported_project(Path(tmp), keypoints)
        pristine = Path(tmp) / "pristine"
        shutil.copytree(clean, pristine)
        rows, wall = fit_and_evaluate(clean, model, scheme)
        print_rows(f"{keypoints}: fit from keypoints only", rows, wall)
        if render is not None:
            render_fit(clean, model, *render)
        scores = []
        for seed in range(1, noise_runs + 1):
            noisy = Path(tmp) / f"noise{seed}"
            shutil.copytree(pristine, noisy)
            add_noise(noisy, 0.5, seed)
            noisy_rows, _ = fit_and_evaluate(noisy, model, scheme)
            scores.append(pooled_pcc5(noisy_rows))
            cpu = next(iter(noisy_rows.values()))["cpu"]
            print(f"  noise seed {seed}: pooled PCC@5 {scores[-1]:.1f} %, per pair "
                  + " / ".join(f"{100 * (r['distances'] < 0.05).mean():.0f}" for r in noisy_rows.values())
                  + f"; fit CPU {cpu:.1f} s ({cpu / len(noisy_rows):.1f} per pair, load average {os.getloadavg()[0]:.1f})")
        if scores:
            print(f"  {noise_runs} runs with 0.5 px noise: PCC@5 {min(scores):.1f} .. {max(scores):.1f} "
                  f"(spread {max(scores) - min(scores):.1f} points; clean {pooled_pcc5(rows):.1f})")


PERSON_COLOURS = np.array([[230, 120, 60], [70, 140, 230], [90, 190, 110], [200, 90, 200], [220, 200, 70]], np.uint8)


def render_fit(project_dir: Path, model, item_name: str, out: Path) -> None:
    """The photo with the fitted bodies of every pair of ``item_name`` over it (PNG)."""
    from PIL import Image

    from contactlab.body.posing import posed_vertices, stored_params
    from contactlab.fit.camera import item_camera
    from contactlab.io.store import Project
    from contactlab.synth.render import render_scene

    with Project.open(project_dir) as project:
        item = project.item_by_name(item_name)
        photo = np.asarray(Image.open(project.image_path(item)).convert("RGB"))
        camera = item_camera(item, (photo.shape[1], photo.shape[0]))
        bodies = {}
        for pair in project.pairs(item.id):
            fit = project.current_fit(pair.id)
            ids = (pair.annotation.person_a, pair.annotation.person_b)
            vertices = posed_vertices(model, stored_params(fit.params, ids, model))
            for p, pid in enumerate(ids):
                bodies[pid] = vertices[p].numpy()
    colours = np.stack([np.broadcast_to(PERSON_COLOURS[n % len(PERSON_COLOURS)], bodies[pid].shape)
                        for n, pid in enumerate(sorted(bodies))])
    key = (1.0, 0.0, 1.0)
    image = render_scene(np.stack([bodies[pid] for pid in sorted(bodies)]), np.asarray(model.faces), colours,
                         camera.matrix, (photo.shape[1], photo.shape[0]),
                         background=(key, key))
    body = np.any(np.abs(image.astype(int) - np.array([255, 0, 255])) > 12, axis=-1)[..., None]
    blended = np.where(body, 0.35 * photo + 0.65 * image, photo).astype(np.uint8)
    Image.fromarray(np.concatenate([photo, blended], axis=1)).save(out, optimize=True)
    print(f"rendered {item_name} with {len(bodies)} fitted bodies to {out}")


def criterion_at(model, problem, params, regions) -> float:
    """The fit's criterion (final weights, without the stage-2 pose anchor) of ``params`` on ``problem``:
    one evaluation for fits that ended in different fitters."""
    import dataclasses

    from contactlab.fit.fitter import Fitter

    fitter = Fitter(model, dataclasses.replace(problem, init_params=params), region_vertices=regions)
    with torch.no_grad():
        start = fitter.params
        losses, _ = fitter.step_losses(model.forward(start).vertices, start)
    return losses["criterion"]


def basins(model, problem, truth, regions, fitted) -> str:
    """Fits of ``problem`` started from ``truth`` at the default rates and at 0.1x them: their PA-MPJPE
    and criteria beside the criterion of ``fitted`` (the default fit's parameters)."""
    import dataclasses

    from contactlab.fit.config import FitConfig
    from contactlab.fit.fitter import Fitter

    slow = FitConfig()
    for stage in slow.stages:
        stage.lr *= 0.1
    parts = [f"criterion {criterion_at(model, problem, fitted, regions):.4f}"]
    for label, config in (("from truth", None), ("from truth at 0.1x rates", slow)):
        fitter = Fitter(model, dataclasses.replace(problem, init_params=truth), config, region_vertices=regions)
        params = fitter.run().params
        parts.append(f"{label}: PA-MPJPE {mean_person_pa(model, params, truth):5.1f} mm, criterion "
                     f"{criterion_at(model, problem, params, regions):.4f}")
    return "; ".join(parts)


def mean_person_pa(model, params, truth) -> float:
    """Mean over the two persons of their own PA-MPJPE (mm, COCO-17 joints; not metrics.pair_pa_mpjpe, one
    alignment of both)."""
    from contactlab.fit import metrics

    with torch.no_grad():
        joints = model.keypoints(model.forward(params).vertices, "coco17")
        true_joints = model.keypoints(model.forward(truth).vertices, "coco17")
    return float(np.mean([metrics.pa_mpjpe(joints[p], true_joints[p]) for p in range(2)]))


def bench_synth(count: int, model, scheme, detail: bool = False, with_basins: bool = False) -> None:
    """``count`` synthetic scenes (kinds in turn, seeds 0..count-1) fitted from their keypoints as
    ``contactlab fit`` does; with ``detail`` also PA-MPJPE per person, per kind and per COCO-17 joint;
    with ``with_basins`` also :func:`basins`."""
    from contactlab.body.keypoints import COCO17
    from contactlab.fit import metrics
    from contactlab.fit.fitter import fit_from_best_start
    from contactlab.fit.problem import FitProblem
    from contactlab.synth.kinds import KINDS
    from contactlab.synth.scene import generate_scene

    regions = [scheme.region_vertices(r) for r in range(75)]
    kinds = sorted(KINDS)
    all_distances, pa, per_joint, by_kind = [], [], [], {}
    for n in range(count):
        kind = kinds[n % len(kinds)]
        scene = generate_scene(model, kind, n, scheme, render=False)
        problem = FitProblem(keypoints=[scene.keypoints[0], scene.keypoints[1]], camera=scene.camera,
                             region_pairs=np.asarray(scene.contacts.region_pairs),
                             facet_pairs=np.asarray(scene.contacts.facet_pairs))
        result = fit_from_best_start(model, problem, region_vertices=regions)  # as contactlab fit does
        with torch.no_grad():
            fitted = model.forward(result.params).vertices
            truth = model.forward(scene.params).vertices
            joints, true_joints = model.keypoints(fitted, "coco17"), model.keypoints(truth, "coco17")
        d = metrics.region_distances(fitted[0], fitted[1], np.asarray(scene.contacts.region_pairs), regions)
        all_distances.append(d)
        errors = [metrics.pa_mpjpe_per_joint(joints[p], true_joints[p]) for p in range(2)]
        per_joint += errors
        pa.append(float(np.mean([e.mean() for e in errors])))
        by_kind.setdefault(kind, []).append(pa[-1])
        print(f"  synth {kind:17s} seed {n:2d} PCC@5 {100 * (d < 0.05).mean():5.1f}  PA-MPJPE {pa[-1]:5.1f} mm"
              + (f" (persons {errors[0].mean():.1f} / {errors[1].mean():.1f}; depth fitted / true "
                 f"{result.params.transl[0, 2]:.2f} / {scene.params.transl[0, 2]:.2f}, "
                 f"{result.params.transl[1, 2]:.2f} / {scene.params.transl[1, 2]:.2f} m)" if detail else "")
              + f"  {result.iterations} steps {result.seconds:.1f} s")
        if with_basins:
            print("    " + basins(model, problem, scene.params, regions, result.params), flush=True)
    pooled = np.concatenate(all_distances)
    print(f"synthetic, {count} scenes from keypoints only: PCC@5 {100 * (pooled < 0.05).mean():.1f} % pooled, "
          f"PA-MPJPE {np.mean(pa):.1f} mm (load average {os.getloadavg()[0]:.1f})")
    if detail:
        print("  PA-MPJPE per kind (mm): " + ", ".join(f"{k} {np.mean(v):.1f}" for k, v in by_kind.items()))
        mean_joint = np.mean(per_joint, axis=0)
        print("  PA-MPJPE per COCO-17 joint over the persons (mm): "
              + ", ".join(f"{name} {e:.0f}" for name, e in zip(COCO17, mean_joint)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keypoints", default="openpose,vitpose")
    parser.add_argument("--noise-runs", type=int, default=5)
    parser.add_argument("--synth", type=int, default=6, metavar="N")
    parser.add_argument("--synth-detail", action="store_true",
                        help="print the synthetic PA-MPJPE per person, per kind and per COCO-17 joint")
    parser.add_argument("--synth-basins", action="store_true",
                        help="also fit each synthetic scene from its truth (default and 0.1x rates) and print "
                             "every fit's criterion")
    parser.add_argument("--render", metavar="ITEM:PNG", help="also render the first keypoint set's fit of ITEM over its photo")
    args = parser.parse_args()
    if not SAMPLE.is_dir():
        raise SystemExit(f"{SAMPLE} is not present")
    torch.set_num_threads(1)
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.body import load_body_model

    model, scheme = load_body_model("anny"), load_region_scheme("anny")
    print(TARGETS)
    render = None
    if args.render:
        name, _, png = args.render.partition(":")
        render = (name, Path(png))
    for n, keypoints in enumerate(k for k in args.keypoints.split(",") if k):
        bench_real(keypoints, args.noise_runs, model, scheme, render if n == 0 else None)
    if args.synth:
        bench_synth(args.synth, model, scheme, args.synth_detail, args.synth_basins)


if __name__ == "__main__":
    sys.exit(main())
