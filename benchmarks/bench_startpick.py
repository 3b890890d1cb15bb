"""Which start should a group keep? Every start's criterion and outcome, recorded once, rules compared offline.

    python benchmarks/bench_startpick.py --record FILE [--keypoints openpose] [--noise-runs 5]
    python benchmarks/bench_startpick.py --evaluate FILE [FILE ...]

``--record``: on the real FlickrCI3D sample (as ``bench_real.py`` imports
it, clean and with N(0, 0.5 px) keypoint noise, seeds 1..N, the same noise
as bench_real's runs), every distinct plausible start of every group of
persons (as ``contactlab fit`` makes them) runs to its end, without pruning.
Per start it writes (one JSON line per group, appended as it goes): the
final criterion and the unweighted terms at the best iterate, the pruning
score at step 80, what :mod:`contactlab.fit.starts` measures (the
fitter-side quantities), and the outcome as ``bench_real.py`` evaluates it:
every annotated region pair's distance (PCC@5), vertices inside the other
body outside the annotated regions and the deepest (full-mesh winding
number), reprojection of the confident keypoints in % of the person's box
height (the signature's box).

``--evaluate``: for each selection rule (``RULES``), the pooled PCC@5 per
run, the worst pair, the summed inside count and deepest overlap, the
reprojection, and how often it keeps the start with the best outcome.
Needs ../shared/fixtures/flickrci3d-signatures-sample.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_real  # noqa: E402

PRUNE_AFTER, PRUNE_SINCE = 80, 40


def _outcome(model, scheme, sub, persons: list[int], vertices: torch.Tensor, boxes: list[float]) -> dict:
    """What bench_real measures, for one group's bodies (image-level person indices)."""
    from contactlab.fit import metrics

    regions = [scheme.region_vertices(r) for r in range(75)]
    rows = []
    people = np.asarray(sub.region_people, dtype=np.int64).reshape(-1, 2)
    pairs = np.asarray(sub.region_pairs, dtype=np.int64).reshape(-1, 2)
    for a, b in sorted({(int(a), int(b)) for a, b in people}):
        mask = (people[:, 0] == a) & (people[:, 1] == b)
        distances = metrics.region_distances(vertices[a], vertices[b], pairs[mask], regions)
        depths = metrics.outside_contact(metrics.penetration_depths(vertices[[a, b]], model.faces), pairs[mask],
                                         scheme.vertex_region)
        rows.append({"persons": [persons[a], persons[b]], "distances": distances.tolist(),
                     "inside": int((depths > 0).sum()), "deepest_cm": 100 * float(depths.max())})
    reproj = []
    for p, (target, layout) in enumerate(zip(sub.keypoints, sub.layouts)):
        with torch.no_grad():
            projected = sub.camera.project(model.keypoints(vertices[p:p + 1], layout))[0]
        errors = metrics.reprojection_errors(projected, target)
        confident = np.asarray(target)[:, 2] >= bench_real.CONFIDENT
        reproj.append(100.0 * float(np.nanmean(errors[confident])) / boxes[p])
    return {"pairs": rows, "reproj_pct": reproj}


def record_run(model, scheme, project_dir: Path, label: str, out) -> None:
    from contactlab.fit import fitter as F
    from contactlab.fit import starts as S
    from contactlab.fit.jobs import image_jobs, job_problem
    from contactlab.io.store import Project

    regions = F.model_regions(model)
    with Project.open(project_dir) as project:
        jobs = image_jobs(project, project.items())
        boxes = {}
        for item in project.items():
            for person in project.persons(item.id):
                boxes[(item.id, person.idx)] = float(person.box[3] - person.box[1])
    for job in jobs:
        problem = job_problem(job, model)
        for persons in F.person_groups(problem):
            sub = F.group_problem(problem, persons)
            fitters = []
            for flip, order in F.plausible_starts(model, sub):
                fitter = F.Fitter(model, dataclasses.replace(sub, flip_facing=flip, depth_order=order),
                                  region_vertices=regions)
                if not any(F._same_start(fitter, other) for other in fitters):
                    fitters.append(fitter)
            starts = []
            for fitter in fitters:
                fitter.advance(PRUNE_AFTER)
                score = fitter.lowest_criterion(PRUNE_SINCE)
                fitter.run()
                best = min((h for h in fitter.history if h["stage"] == len(fitter.config.stages) - 1),
                           key=lambda h: h["criterion"])
                with torch.no_grad():
                    vertices = model.forward(fitter.params).vertices
                quality = S.start_quality(model, fitter.problem, vertices, regions)
                starts.append({
                    "flip": list(fitter.problem.flip_facing), "order": [list(o) for o in fitter.problem.depth_order],
                    "final": fitter.final_criterion, "score80": score, "terms": best, "steps": fitter.iteration,
                    "quality": dataclasses.asdict(quality),
                    "outcome": _outcome(model, scheme, sub, persons, vertices,
                                        [boxes[(job.item_id, job.person_ids[p])] for p in persons]),
                })
            out.write(json.dumps({"run": label, "image": job.entry, "persons": persons, "starts": starts}) + "\n")
            out.flush()
            print(f"{label} {job.entry} {persons}: {len(starts)} starts, load {os.getloadavg()[0]:.1f}", flush=True)


def record(path: Path, keypoint_sets: list[str], noise_runs: int, seeds: list[int] | None) -> None:
    torch.set_num_threads(1)
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.body import load_body_model

    model, scheme = load_body_model("anny"), load_region_scheme("anny")
    with tempfile.TemporaryDirectory() as tmp, open(path, "a") as out:
        for keypoints in keypoint_sets:
            clean = bench_real.imported_project(Path(tmp), keypoints)
            for seed in seeds if seeds is not None else range(noise_runs + 1):
                project = clean
                if seed:
                    project = Path(tmp) / f"{keypoints}-noise{seed}"
                    shutil.copytree(clean, project)
                    bench_real.add_noise(project, 0.5, seed)
                record_run(model, scheme, project, f"{keypoints}:{seed}", out)


# -- offline evaluation -----------------------------------------------------------------------------
def _loss_rule(group: dict) -> int:
    return int(np.argmin([s["final"] for s in group["starts"]]))


def _quality_rule(**kw):
    from contactlab.fit.starts import StartQuality, choose_start

    def rule(group: dict) -> int:
        starts = group["starts"]
        return choose_start([s["final"] for s in starts], [StartQuality(**s["quality"]) for s in starts], **kw)
    return rule


def rules() -> dict:
    from contactlab.fit.starts import SELECTION

    out = {"lowest criterion (main)": _loss_rule, "choose_start (default)": _quality_rule()}
    for margin in (0.25, 0.5, 1.0, 2.0, np.inf):
        out[f"choose_start margin {margin}"] = _quality_rule(selection=dataclasses.replace(SELECTION, margin=margin))
    return out


def _pcc_count(start: dict) -> tuple[int, int]:
    d = np.concatenate([p["distances"] for p in start["outcome"]["pairs"]])
    return int((d < 0.05).sum()), len(d)


def _outcome_rank(start: dict) -> tuple:
    """Best outcome first: more annotated pairs within 5 cm, then less penetration outside contact, then reprojection."""
    hits, _ = _pcc_count(start)
    o = start["outcome"]
    deepest = max(p["deepest_cm"] for p in o["pairs"])
    return (-hits, deepest > 1.0, sum(p["inside"] for p in o["pairs"]), np.mean(o["reproj_pct"]))


def evaluate(paths: list[Path]) -> None:
    groups = [json.loads(line) for path in paths for line in open(path) if line.strip()]
    runs = sorted({g["run"] for g in groups}, key=lambda r: (r.split(":")[0], int(r.split(":")[1])))
    for name, rule in rules().items():
        print(f"== {name}")
        picked_best = total_multi = 0
        per_set: dict[str, list[float]] = defaultdict(list)
        for run in runs:
            hits = total = 0
            pair_pcc, inside, deepest, reproj = [], [], [], []
            for g in (g for g in groups if g["run"] == run):
                n = rule(g)
                s = g["starts"][n]
                if len(g["starts"]) > 1:
                    total_multi += 1
                    best = min(_outcome_rank(t) for t in g["starts"])
                    picked_best += int(_outcome_rank(s) == best)
                h, t = _pcc_count(s)
                hits, total = hits + h, total + t
                for p in s["outcome"]["pairs"]:
                    d = np.asarray(p["distances"])
                    pair_pcc.append(100 * (d < 0.05).mean())
                    inside.append(p["inside"])
                    deepest.append(p["deepest_cm"])
                reproj += s["outcome"]["reproj_pct"]
            per_set[run.split(":")[0]].append(100 * hits / total)
            print(f"  {run:12s} PCC@5 {100 * hits / total:5.1f}  worst pair {min(pair_pcc):5.1f}  inside max {max(inside):3d}  "
                  f"deepest max {max(deepest):.2f} cm  reprojection mean {np.mean(reproj):.2f} %")
        for keypoints, scores in per_set.items():
            print(f"  {keypoints}: PCC@5 runs {' / '.join(f'{s:.1f}' for s in scores)}; spread {max(scores) - min(scores):.1f}, "
                  f"mean {np.mean(scores):.1f}")
        print(f"  keeps the start with the best outcome in {picked_best}/{total_multi} groups with several starts")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--record", type=Path, metavar="FILE")
    parser.add_argument("--evaluate", type=Path, nargs="+", metavar="FILE")
    parser.add_argument("--keypoints", default="openpose,vitpose")
    parser.add_argument("--noise-runs", type=int, default=5)
    parser.add_argument("--seeds", help="comma-separated noise seeds to record (0: clean), instead of 0..N")
    args = parser.parse_args()
    if args.record:
        if not bench_real.SAMPLE.is_dir():
            raise SystemExit(f"{bench_real.SAMPLE} is not present")
        seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else None
        record(args.record, [k for k in args.keypoints.split(",") if k], args.noise_runs, seeds)
    if args.evaluate:
        evaluate(args.evaluate)


if __name__ == "__main__":
    sys.exit(main())
