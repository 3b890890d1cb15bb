"""``contactlab fit`` and ``contactlab evaluate``: headless fits and their metrics."""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    fit = subparsers.add_parser("fit", help="fit the bodies of every pair (or one item's) and store the fits")
    fit.add_argument("project", metavar="PROJECT", help="project folder or postgresql://host/db")
    fit.add_argument("--item", metavar="NAME", help="only the pairs of this item")
    fit.add_argument("--workers", type=int, default=None, metavar="N",
                     help="parallel worker processes (default: all cores)")
    fit.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                     help="fit as Ray tasks on the cluster at ADDRESS, or on a local Ray of --workers CPUs "
                          "started for the run (needs pip install 'contactlab[ray]')")
    fit.set_defaults(func=run_fit)
    evaluate = subparsers.add_parser("evaluate", help="metrics of the stored fits, per pair and averaged")
    evaluate.add_argument("project", metavar="PROJECT", help="project folder or postgresql://host/db")
    evaluate.add_argument("--json", metavar="OUT", help="also write the metrics as JSON")
    evaluate.set_defaults(func=run_evaluate)


def _jobs(project, item_name: str | None):
    from contactlab.errors import ContactLabError
    from contactlab.fit.jobs import pair_job

    items = project.items()
    if item_name is not None:
        items = [i for i in items if i.name == item_name]
        if not items:
            raise ContactLabError(f"no item named {item_name!r}", file=project.folder, field="--item")
    return [pair_job(project, item, pair) for item in items for pair in project.pairs(item.id)]


def run_fit(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from contactlab.fit.jobs import run_job, worker_init
    from contactlab.cli.common import open_project

    project = open_project(args.project)
    try:
        jobs = _jobs(project, args.item)
        if args.ray is not None:
            from contactlab.fit.cluster import fit_command

            return fit_command(jobs, lambda result: store_result(project, result), args.ray or None, args.workers)
        workers = max(1, min(args.workers or os.cpu_count() or 1, len(jobs) or 1))
        bar = tqdm(total=len(jobs), unit="pair", desc="fitting", file=sys.stderr)
        for result in _results(jobs, workers, run_job, worker_init):
            store_result(project, result)
            bar.update(1)
        bar.close()
        print(f"stored {len(jobs)} fits in {args.project}")
    finally:
        project.close()
    return 0


def store_result(project, result) -> None:
    """Write one job's result (from :func:`contactlab.fit.jobs.run_job`) to the store."""
    project.add_fit(result["pair_id"], result["params"], result["metrics"], kind="fit")


def _results(jobs, workers: int, run_job, worker_init):
    if workers == 1:
        import torch

        threads = torch.get_num_threads()
        worker_init()  # one torch thread as in a worker: a fit set up with two differs in the last bits
        try:
            yield from map(run_job, jobs)
        finally:
            torch.set_num_threads(threads)
        return
    context = multiprocessing.get_context("spawn")
    with context.Pool(workers, initializer=worker_init) as pool:
        yield from pool.imap_unordered(run_job, jobs)


def run_evaluate(args: argparse.Namespace) -> int:
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.body import load_body_model
    from contactlab.body.proxy import load_proxy
    from contactlab.fit.jobs import averaged, evaluate_pair
    from contactlab.atomic import write_json_atomic
    from contactlab.cli.common import open_project

    project = open_project(args.project)
    try:
        model = load_body_model(project.body_model)
        scheme, proxy = load_region_scheme(project.body_model), load_proxy(model)
        per_pair = {}
        for job in _jobs(project, None):
            current = project.current_fit(job.pair_id)
            if current is None:
                continue
            scores = evaluate_pair(model, scheme, proxy, job, current, project.reference_fit(job.pair_id))
            per_pair[job.entry] = dict(scores, fit_id=current.id)
    finally:
        project.close()
    summary = {"pairs": len(per_pair), "mean": averaged(list(per_pair.values())), "per_pair": per_pair}
    _print_summary(summary)
    if args.json:
        write_json_atomic(args.json, summary, indent=1)
    return 0


_SHOWN = ["pcc.0.05", "pcc.0.1", "contact.f1", "contact.iou", "interpenetration.inside_vertices",
          "reprojection_px", "mpjpe_mm", "pa_mpjpe_mm", "pair_pa_mpjpe_mm"]


def _print_summary(summary: dict) -> None:
    from contactlab.fit.jobs import averaged

    print(f"{'pair':30s} " + " ".join(f"{k[-16:]:>16s}" for k in _SHOWN))
    for entry, result in summary["per_pair"].items():
        flat = averaged([result])
        print(f"{entry[:30]:30s} " + " ".join(f"{flat.get(k, float('nan')):16.3f}" for k in _SHOWN))
    mean = summary["mean"]
    print(f"{'mean of ' + str(summary['pairs']) + ' pairs':30s} " + " ".join(f"{mean.get(k, float('nan')):16.3f}" for k in _SHOWN))
