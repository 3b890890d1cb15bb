"""``contactlab fit``, ``contactlab fit-hint`` and ``contactlab evaluate``: headless fits and their metrics.

``fit`` fits every image's pairs together (one body per person, see
:mod:`contactlab.fit.jobs`) and :func:`store_result` writes each job's
result (one fit per pair). ``fit-hint`` stores the annotator's facing /
depth-order hint of a pair, used by every later fit (CLI and app).
"""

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
    hint = subparsers.add_parser("fit-hint", help="store a pair's facing / depth-order hint for later fits")
    hint.add_argument("project", metavar="PROJECT", help="project folder or postgresql://host/db")
    hint.add_argument("pair", metavar="PAIR", help="pair name: ITEM_ORD, as fit and evaluate print it (e.g. girls_250416_0)")
    hint.add_argument("--flip", type=int, action="append", default=None, metavar="PERSON",
                      help="person id (in the image) whose facing the keypoints got wrong; repeat for both")
    hint.add_argument("--front", type=int, default=None, metavar="PERSON",
                      help="person id (in the image) nearer the camera")
    hint.add_argument("--clear", action="store_true", help="remove the pair's hint")
    hint.set_defaults(func=run_fit_hint)
    evaluate = subparsers.add_parser("evaluate", help="metrics of the stored fits, per pair and averaged")
    evaluate.add_argument("project", metavar="PROJECT", help="project folder or postgresql://host/db")
    evaluate.add_argument("--json", metavar="OUT", help="also write the metrics as JSON")
    evaluate.set_defaults(func=run_evaluate)


def _items(project, item_name: str | None):
    from contactlab.errors import ContactLabError

    items = project.items()
    if item_name is not None:
        items = [i for i in items if i.name == item_name]
        if not items:
            raise ContactLabError(f"no item named {item_name!r}", file=project.location, field="--item")
    return items


def _jobs(project, item_name: str | None):
    """The fit jobs of the project (one per image); prints a line for each skipped pair."""
    from contactlab.fit.jobs import image_jobs

    skipped: list[str] = []
    jobs = image_jobs(project, _items(project, item_name), skipped)
    for message in skipped:
        print(f"contactlab: {message}", file=sys.stderr)
    return jobs


def _pair_jobs(project, item_name: str | None):
    from contactlab.fit.jobs import pair_job

    return [pair_job(project, item, pair) for item in _items(project, item_name) for pair in project.pairs(item.id)]


def store_result(project, result: dict) -> int:
    """Write one job's result (``run_job``'s plain data) to the store, each fit with its review measures
    (one transaction); returns the number of fits stored."""
    for fit in result["fits"]:
        with project.edits():
            fit_id = project.add_fit(fit["pair_id"], fit["params"], fit["metrics"], kind="fit")
            for role, (state, measures) in fit.get("measures", {}).items():
                project.store_fit_measures(fit_id, role, state, measures)
    return len(result["fits"])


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
        bar = tqdm(total=len(jobs), unit="image", desc="fitting", file=sys.stderr)
        stored = 0
        for result in _results(jobs, workers, run_job, worker_init):
            stored += store_result(project, result)
            bar.update(1)
        bar.close()
        print(f"stored {stored} fits of {len(jobs)} images in {args.project}")
    finally:
        project.close()
    return 0


def run_fit_hint(args: argparse.Namespace) -> int:
    from contactlab.errors import ContactLabError
    from contactlab.fit.jobs import HINT_KEY, pair_hint
    from contactlab.cli.common import open_project

    with open_project(args.project) as project:
        found = [(item, pair) for item in project.items() for pair in project.pairs(item.id)
                 if f"{item.name}_{pair.ord}" == args.pair]
        if not found:
            raise ContactLabError(f"no pair named {args.pair!r} (ITEM_ORD)", file=project.location, field="PAIR")
        _, pair = found[0]
        persons = (pair.annotation.person_a, pair.annotation.person_b)
        for pid in (args.flip or []) + ([args.front] if args.front is not None else []):
            if pid not in persons:
                raise ContactLabError(f"person {pid} is not in pair {args.pair} (persons {persons[0]}, {persons[1]})",
                                      entry=args.pair, field="--flip/--front")
        hint = {"flip": [], "front": None} if args.clear else pair_hint(pair)
        if args.flip is not None:
            hint["flip"] = sorted(set(args.flip))
        if args.front is not None:
            hint["front"] = args.front
        project.set_pair_extra(pair.id, HINT_KEY, None if hint == {"flip": [], "front": None} else hint)
    print(f"{args.pair}: hint {hint}")
    return 0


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
        for job in _pair_jobs(project, None):
            current = project.current_fit(job.pair_id)
            if current is not None:
                scores = evaluate_pair(model, scheme, proxy, job, current, project.reference_fit(job.pair_id))
                per_pair[job.entry] = dict(scores, fit_id=current.id)
            per_pair |= _evaluate_frames(project, model, scheme, proxy, job)
    finally:
        project.close()
    summary = {"pairs": len(per_pair), "mean": averaged(list(per_pair.values())), "per_pair": per_pair}
    _print_summary(summary)
    if args.json:
        write_json_atomic(args.json, summary, indent=1)
    return 0


def _evaluate_frames(project, model, scheme, proxy, job) -> dict:
    """A video's pair: each fitted frame's current fit, against that frame's keypoints, signature, reference."""
    from contactlab.fit.jobs import evaluate_pair
    from contactlab.fit.temporal import frame_job

    pair = project.pair(job.pair_id)
    item = project.item(pair.item_id)
    scores = {}
    for frame, fit in project.frame_fits(pair.id).items():
        framed = frame_job(project, item, pair, job, frame)
        scores[framed.entry] = dict(evaluate_pair(model, scheme, proxy, framed, fit,
                                                  project.reference_fit(pair.id, frame)), fit_id=fit.id, frame=frame)
    return scores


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
