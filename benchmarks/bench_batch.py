"""A group's starts one after another against one batch (``fit.fitter.advance_together``), on the real sample.

    python benchmarks/bench_batch.py [--keypoints openpose] [--rounds 1]

For every group of persons of every image of the real FlickrCI3D sample
(as ``contactlab fit`` makes them: ``person_groups``, ``group_starts``,
``StartPruning``), the same starts are fitted twice in one process,
alternating (the machine is shared: CPU seconds grow with its load, so
before and after are timed side by side): each start alone, one after
another (the former loop: ``Fitter.advance`` per start), and all of them as
one batch (``advance_together``: one body forward and backward per step for
every start). Printed per group: CPU seconds, steps, the chosen start and
its final criterion for both. Needs ../shared/fixtures/flickrci3d-signatures-sample.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_real  # noqa: E402


def one_after_another(fitters, pruning) -> None:
    from contactlab.fit.fitter import start_survivors

    for fitter in fitters:
        fitter.advance(pruning.after)
    kept = [fitters[n] for n in start_survivors([f.lowest_criterion(pruning.since) for f in fitters], pruning.margin)]
    for fitter in kept:
        fitter.advance(None)
    return kept


def together(fitters, pruning):
    from contactlab.fit.fitter import _pruned, advance_together

    kept = _pruned(fitters, pruning, None)
    advance_together(kept)
    return kept


def timed(model, problem, regions, way) -> dict:
    from contactlab.fit.fitter import PRUNING, chosen_start, group_starts

    fitters = group_starts(model, problem, None, regions)
    cpu = time.process_time()
    kept = way(fitters, PRUNING)
    cpu = time.process_time() - cpu
    best = chosen_start(model, kept)
    return {"cpu": cpu, "steps": sum(f.iteration for f in fitters), "starts": len(fitters),
            "chosen": fitters.index(best), "criterion": best.final_criterion}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keypoints", default="openpose")
    parser.add_argument("--rounds", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(1)
    from contactlab.body import load_body_model
    from contactlab.fit import fitter as F
    from contactlab.fit.jobs import image_jobs, job_problem
    from contactlab.io.store import Project

    model = load_body_model("anny")
    regions = F.model_regions(model)
    totals = {"alone": [0.0, 0], "batch": [0.0, 0]}
    with tempfile.TemporaryDirectory() as tmp:
        for keypoints in (k for k in args.keypoints.split(",") if k):
            project_dir = bench_real.imported_project(Path(tmp), keypoints)
            with Project.open(project_dir) as project:
                jobs = image_jobs(project, project.items())
            for job in jobs:
                problem = job_problem(job, model)
                for persons in F.person_groups(problem):
                    sub = F.group_problem(problem, persons)
                    for round_ in range(args.rounds):
                        ways = [("alone", one_after_another), ("batch", together)]
                        for name, way in ways if round_ % 2 == 0 else ways[::-1]:
                            row = timed(model, sub, regions, way)
                            totals[name][0] += row["cpu"]
                            totals[name][1] += row["steps"]
                            print(f"{keypoints} {job.entry} persons {persons} {name:5s}: {row['cpu']:6.1f} CPU s, "
                                  f"{row['steps']} steps of {row['starts']} starts, chosen start {row['chosen']} "
                                  f"criterion {row['criterion']:.5f} (load {os.getloadavg()[0]:.1f})", flush=True)
    for name, (cpu, steps) in totals.items():
        print(f"{name}: {cpu:.1f} CPU s, {steps} steps")


if __name__ == "__main__":
    sys.exit(main())
