"""Does a start's criterion after K steps predict which start ends lowest? The data behind fit.fitter.StartPruning.

    python benchmarks/bench_starts.py [--keypoints openpose,vitpose] [--noise-runs 3]

On the real FlickrCI3D sample (as ``bench_real.py`` imports it, clean and
with N(0, 0.5 px) keypoint noise, seeds 1..N), every plausible start of every
group of persons (``fit.fitter.person_groups`` / ``plausible_starts``, as
``contactlab fit`` makes them) runs to its end. Printed: for checkpoints K
and margins m, how often the start that ends lowest would be dropped by
"lowest criterion from step 40 to K above (1 + m) x the best", the steps
(stage-1 steps weighted 1.7, their measured cost against a stage-2 step) left
of running every start to the end, how often the best start at K is the one
that ends lowest, and the largest ratio the final winner had at K.
Needs ../shared/fixtures/flickrci3d-signatures-sample.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_real  # noqa: E402

CHECKPOINTS = (50, 60, 70, 80, 90, 100)
MARGINS = (0.25, 0.5, 0.75, 1.0)
SINCE = 40
STAGE1_COST = 1.7


def group_runs(model, project_dir: Path) -> list[list[dict]]:
    """Per group of every image job: each distinct start's criterion per step, stages and final criterion."""
    from contactlab.fit import fitter as F
    from contactlab.fit.jobs import image_jobs, job_problem
    from contactlab.io.store import Project

    regions = F.model_regions(model)
    with Project.open(project_dir) as project:
        jobs = image_jobs(project, project.items())
    groups = []
    for job in jobs:
        problem = job_problem(job, model)
        for persons in F.person_groups(problem):
            sub = F.group_problem(problem, persons)
            fitters = F.group_starts(model, sub, None, regions)
            starts = []
            for fitter in fitters:
                fitter.run()
                starts.append({"criterion": np.asarray([h["criterion"] for h in fitter.history]),
                               "stage": np.asarray([h["stage"] for h in fitter.history]),
                               "final": fitter.final_criterion})
            groups.append(starts)
    return groups


def _cost(start: dict, upto: int | None = None) -> float:
    stage = start["stage"][:upto]
    return float(np.where(stage == 0, STAGE1_COST, 1.0).sum())


def _score(start: dict, k: int) -> float:
    return float(start["criterion"][SINCE:k].min()) if len(start["criterion"]) > SINCE else float(start["criterion"].min())


def report(groups: list[list[dict]]) -> None:
    groups = [g for g in groups if len(g) > 1]
    total = sum(_cost(s) for g in groups for s in g)
    print(f"{len(groups)} groups with more than one start, {sum(len(g) for g in groups)} starts")
    for k in CHECKPOINTS:
        agree, worst = 0, 1.0
        cells = []
        for g in groups:
            scores = np.asarray([_score(s, k) for s in g])
            winner = int(np.argmin([s["final"] for s in g]))
            agree += int(np.argmin(scores) == winner)
            worst = max(worst, scores[winner] / scores.min())
        for margin in MARGINS:
            dropped, cost = 0, 0.0
            for g in groups:
                scores = np.asarray([_score(s, k) for s in g])
                winner = int(np.argmin([s["final"] for s in g]))
                keep = scores <= scores.min() * (1 + margin)
                dropped += int(not keep[winner])
                cost += sum(_cost(s) if keep[n] else _cost(s, k) for n, s in enumerate(g))
            cells.append(f"m {margin}: winner dropped {dropped}, cost {100 * cost / total:.0f} %")
        print(f"K {k:3d}: best at K ends lowest in {agree}/{len(groups)}, winner's ratio at K <= {worst:.2f}; "
              + "; ".join(cells))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keypoints", default="openpose,vitpose")
    parser.add_argument("--noise-runs", type=int, default=3)
    args = parser.parse_args()
    if not bench_real.SAMPLE.is_dir():
        raise SystemExit(f"{bench_real.SAMPLE} is not present")
    torch.set_num_threads(1)
    from contactlab.body import load_body_model

    model = load_body_model("anny")
    groups = []
    with tempfile.TemporaryDirectory() as tmp:
        for keypoints in (k for k in args.keypoints.split(",") if k):
            clean = bench_real.imported_project(Path(tmp), keypoints)
            for seed in range(args.noise_runs + 1):
                project = clean
                if seed:
                    project = Path(tmp) / f"{keypoints}-noise{seed}"
                    shutil.copytree(clean, project)
                    bench_real.add_noise(project, 0.5, seed)
                found = group_runs(model, project)
                print(f"{keypoints} {'clean' if not seed else f'noise seed {seed}'}: {len(found)} groups, "
                      f"{sum(len(g) for g in found)} starts", flush=True)
                groups += found
    report(groups)


if __name__ == "__main__":
    sys.exit(main())
