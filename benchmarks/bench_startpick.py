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


def stage0_config():
    """The lead's fourth-pass variant: 25 keypoint-only steps first (lr 0.03), then the default stages."""
    from contactlab.fit.config import FitConfig, StageConfig

    config = FitConfig()
    weights = dict(config.stages[0].weights, contact=0.0, facets=0.0, penetration=0.0)
    config.stages = [StageConfig("stage0", ("global_orient", "transl", "body_pose"), lr=0.03, max_steps=25,
                                 min_steps=25, weights=weights)] + config.stages
    return config


def record_run(model, scheme, project_dir: Path, label: str, out, config=None) -> None:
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
            fitters = F.group_starts(model, sub, config, regions)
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


def record(path: Path, keypoint_sets: list[str], noise_runs: int, seeds: list[int] | None, config=None) -> None:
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
                record_run(model, scheme, project, f"{keypoints}:{seed}", out, config)


def record_synth(path: Path, count: int) -> None:
    """Every start of ``count`` synthetic scenes (bench_real's ``--synth``): criterion, quality, PCC@5, PA-MPJPE."""
    torch.set_num_threads(1)
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.body import load_body_model
    from contactlab.fit import fitter as F
    from contactlab.fit import metrics
    from contactlab.fit import starts as S
    from contactlab.fit.problem import FitProblem
    from contactlab.synth.kinds import KINDS
    from contactlab.synth.scene import generate_scene

    model, scheme = load_body_model("anny"), load_region_scheme("anny")
    regions = [scheme.region_vertices(r) for r in range(75)]
    kinds = sorted(KINDS)
    with open(path, "a") as out:
        for n in range(count):
            scene = generate_scene(model, kinds[n % len(kinds)], n, scheme, render=False)
            problem = FitProblem(keypoints=[scene.keypoints[0], scene.keypoints[1]], camera=scene.camera,
                                 region_pairs=np.asarray(scene.contacts.region_pairs),
                                 facet_pairs=np.asarray(scene.contacts.facet_pairs))
            with torch.no_grad():
                true_joints = model.keypoints(model.forward(scene.params).vertices, "coco17")
            fitters = F.group_starts(model, problem, None, regions)
            starts = []
            for fitter in fitters:
                fitter.advance(PRUNE_AFTER)
                score = fitter.lowest_criterion(PRUNE_SINCE)
                fitter.run()
                with torch.no_grad():
                    vertices = model.forward(fitter.params).vertices
                    joints = model.keypoints(vertices, "coco17")
                d = metrics.region_distances(vertices[0], vertices[1], np.asarray(scene.contacts.region_pairs), regions)
                starts.append({"flip": list(fitter.problem.flip_facing), "order": [list(o) for o in fitter.problem.depth_order],
                               "final": fitter.final_criterion, "score80": score,
                               "quality": dataclasses.asdict(S.start_quality(model, fitter.problem, vertices, regions)),
                               "pcc5": float(100 * (d < 0.05).mean()),
                               "pa_mpjpe": float(np.mean([metrics.pa_mpjpe(joints[p], true_joints[p]) for p in range(2)]))})
            out.write(json.dumps({"run": "synth", "image": kinds[n % len(kinds)], "starts": starts}) + "\n")
            out.flush()
            print(f"synth {kinds[n % len(kinds)]}: {len(starts)} starts, load {os.getloadavg()[0]:.1f}", flush=True)


def evaluate_synth(path: Path) -> None:
    scenes = [json.loads(line) for line in open(path) if line.strip()]
    bound = [min(g["starts"][n]["pa_mpjpe"] for n in _survivors(g)) for g in scenes]
    print(f"lowest PA-MPJPE among the starts run to the end (a bound): {np.mean(bound):.1f} mm ("
          + " / ".join(f"{b:.1f}" for b in bound) + ")")
    for name, rule in rules().items():
        if rule == ORACLE:
            continue
        picked = [g["starts"][_pick(rule, g)] for g in scenes]
        print(f"== {name}: synthetic, {len(scenes)} scenes: PCC@5 {np.mean([s['pcc5'] for s in picked]):.1f} %, "
              f"PA-MPJPE {np.mean([s['pa_mpjpe'] for s in picked]):.1f} mm ("
              + " / ".join(f"{s['pa_mpjpe']:.1f}" for s in picked) + ")")


# -- offline evaluation -----------------------------------------------------------------------------
def _selection_rule(**changes):
    from contactlab.fit.starts import SELECTION, choose_start

    selection = dataclasses.replace(SELECTION, **changes)
    return lambda criteria, qualities: choose_start(criteria, qualities, selection)


def _by_key(key, margin: float):
    """Among starts within ``margin`` of the lowest criterion, the lowest ``key(criterion, quality)``."""
    def rule(criteria, qualities):
        lowest = min(criteria)
        close = [n for n, c in enumerate(criteria) if c <= lowest * (1 + margin)]
        return min(close, key=lambda n: key(criteria[n], qualities[n]))
    return rule


def rules() -> dict:
    out = {"lowest criterion (main)": lambda criteria, qualities: int(np.argmin(criteria)),
           "choose_start (default)": _selection_rule()}
    for margin in (0.25, 0.5, 2.0, np.inf):
        out[f"choose_start margin {margin}"] = _selection_rule(margin=margin)
    for tol in (0.03, 0.08):
        out[f"choose_start contact_tol {tol}"] = _selection_rule(contact_tol=tol)
    for veto in (0.015, 0.02, 0.025):
        out[f"choose_start deep_veto {veto}"] = _selection_rule(deep_veto=veto)
        out[f"choose_start deep_veto {veto} margin 0.5"] = _selection_rule(deep_veto=veto, margin=0.5)
    out["choose_start deep_tol inf (contacts, then criterion)"] = _selection_rule(deep_tol=np.inf)
    for margin in (0.5, 1.0):
        out[f"worst contact residual, margin {margin}"] = _by_key(lambda c, q: max(q.contact_m + q.facet_m, default=0), margin)
        out[f"summed full-region contact, margin {margin}"] = _by_key(lambda c, q: sum(q.contact_m + q.facet_m), margin)
        out[f"deepest outside contact, margin {margin}"] = _by_key(lambda c, q: (q.deepest_outside_m, c), margin)
        out[f"reprojection, margin {margin}"] = _by_key(lambda c, q: (np.mean(q.reprojection), c), margin)
    out[ORACLE] = ORACLE
    return out


def _pcc_count(start: dict) -> tuple[int, int]:
    d = np.concatenate([p["distances"] for p in start["outcome"]["pairs"]])
    return int((d < 0.05).sum()), len(d)


def _outcome_rank(start: dict) -> tuple:
    """Best outcome first: more annotated pairs within 5 cm, then no overlap deeper than 1 cm outside contact,
    then fewer vertices inside outside contact, then reprojection."""
    hits, _ = _pcc_count(start)
    o = start["outcome"]
    deepest = max(p["deepest_cm"] for p in o["pairs"])
    return (-hits, deepest > 1.0, sum(p["inside"] for p in o["pairs"]), np.mean(o["reproj_pct"]))


def _survivors(group: dict, margin: float = 0.5) -> list[int]:
    """The starts StartPruning lets run to their end (lowest criterion of steps 40-80 within 1.5x the best)."""
    scores = [s["score80"] for s in group["starts"]]
    return [n for n, score in enumerate(scores) if score <= min(scores) * (1 + margin)]


ORACLE = "best outcome among the starts run to the end (uses the evaluation: a bound, not a rule)"


def _pick(rule, group: dict, pruned: bool = True) -> int:
    from contactlab.fit.starts import StartQuality

    alive = _survivors(group) if pruned and len(group["starts"]) > 1 else list(range(len(group["starts"])))
    starts = [group["starts"][n] for n in alive]
    if rule == ORACLE:
        return alive[min(range(len(starts)), key=lambda n: _outcome_rank(starts[n]))]
    return alive[rule([s["final"] for s in starts], [StartQuality(**s["quality"]) for s in starts])]


def evaluate(paths: list[Path], verbose: bool = False, pruned: bool = True) -> None:
    groups = [json.loads(line) for path in paths for line in open(path) if line.strip()]
    runs = sorted({g["run"] for g in groups}, key=lambda r: (r.split(":")[0], int(r.split(":")[1])))
    complete = [r for r in runs if sum(g["run"] == r for g in groups) == 5]
    print(f"{len(groups)} groups, {sum(len(g['starts']) for g in groups)} starts; complete runs: {', '.join(complete)}")
    for name, rule in rules().items():
        picked_best = total_multi = 0
        per_set: dict[str, list[str]] = defaultdict(list)
        pccs: dict[str, list[float]] = defaultdict(list)
        for run in complete:
            hits = total = 0
            pair_pcc, inside, deepest, reproj = [], [], [], []
            for g in (g for g in groups if g["run"] == run):
                s = g["starts"][_pick(rule, g, pruned)]
                if len(g["starts"]) > 1:
                    total_multi += 1
                    picked_best += int(_outcome_rank(s) == min(_outcome_rank(t) for t in g["starts"]))
                h, t = _pcc_count(s)
                hits, total = hits + h, total + t
                for p in s["outcome"]["pairs"]:
                    pair_pcc.append(100 * (np.asarray(p["distances"]) < 0.05).mean())
                    inside.append(p["inside"])
                    deepest.append(p["deepest_cm"])
                reproj += s["outcome"]["reproj_pct"]
            keypoints = run.split(":")[0]
            pccs[keypoints].append(100 * hits / total)
            per_set[keypoints].append(f"{100 * hits / total:.1f} (worst {min(pair_pcc):.1f}, {max(inside)} / "
                                      f"{max(deepest):.2f} cm, {np.mean(reproj):.2f} %)")
        print(f"== {name}{'' if pruned else ' (no pruning)'}: keeps the best outcome in {picked_best}/{total_multi} groups with several starts")
        for keypoints, cells in per_set.items():
            scores = pccs[keypoints]
            print(f"  {keypoints}: spread {max(scores) - min(scores):.1f}, mean {np.mean(scores):.1f}, min {min(scores):.1f}; "
                  + ("; ".join(f"{r.split(':')[1]}: {c}" for r, c in zip([r for r in complete if r.startswith(keypoints)], cells))
                     if verbose else ""))


def table(paths: list[Path]) -> None:
    """Every start of every group: criterion, pruning score, fitter-side quantities, outcome."""
    for path in paths:
        for line in open(path):
            g = json.loads(line)
            if len(g["starts"]) < 2:
                continue
            print(f"{g['run']} {g['image']} {g['persons']}  survivors {_survivors(g)}")
            for n, s in enumerate(g["starts"]):
                q, o = s["quality"], s["outcome"]
                hits, total = _pcc_count(s)
                print(f"   {n} flip {s['flip']} order {s['order']}: crit {s['final']:.4f} s80 {s['score80']:.4f} "
                      f"kp {s['terms'].get('keypoints', 0):.4f} con {s['terms'].get('contact', 0):.3f} "
                      f"pen {s['terms'].get('penetration', 0):.4f} | met {sum(d < 0.05 for d in q['contact_m'])}"
                      f"/{len(q['contact_m'])} worst {100 * max(q['contact_m'], default=0):.1f} cm, deep {100 * q['deepest_outside_m']:.2f} cm "
                      f"({q['inside_outside']}), reproj {100 * np.mean(q['reprojection']):.2f} % | PCC {hits}/{total} "
                      f"reproj {np.mean(o['reproj_pct']):.2f} %")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--record", type=Path, metavar="FILE")
    parser.add_argument("--evaluate", type=Path, nargs="+", metavar="FILE")
    parser.add_argument("--stage0", action="store_true", help="with --record: the schedule with a keypoint-only stage 0")
    parser.add_argument("--synth", type=int, metavar="N", help="with --record: N synthetic scenes instead of the real sample")
    parser.add_argument("--evaluate-synth", type=Path, metavar="FILE")
    parser.add_argument("--table", action="store_true", help="with --evaluate: also print every start")
    parser.add_argument("--no-pruning", action="store_true", help="with --evaluate: also with every start run to its end")
    parser.add_argument("--verbose", action="store_true", help="with --evaluate: every run's figures per rule")
    parser.add_argument("--keypoints", default="openpose,vitpose")
    parser.add_argument("--noise-runs", type=int, default=5)
    parser.add_argument("--seeds", help="comma-separated noise seeds to record (0: clean), instead of 0..N")
    args = parser.parse_args()
    if args.record and args.synth:
        record_synth(args.record, args.synth)
    elif args.record:
        if not bench_real.SAMPLE.is_dir():
            raise SystemExit(f"{bench_real.SAMPLE} is not present")
        seeds = [int(s) for s in args.seeds.split(",")] if args.seeds else None
        record(args.record, [k for k in args.keypoints.split(",") if k], args.noise_runs, seeds,
               stage0_config() if args.stage0 else None)
    if args.evaluate:
        if args.table:
            table(args.evaluate)
        evaluate(args.evaluate, args.verbose)
        if args.no_pruning:
            evaluate(args.evaluate, args.verbose, pruned=False)
    if args.evaluate_synth:
        evaluate_synth(args.evaluate_synth)


if __name__ == "__main__":
    sys.exit(main())
