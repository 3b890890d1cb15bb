"""``contactlab detect PROJECT [--item NAME]``: offline 2D keypoints of the persons of each photo."""

from __future__ import annotations

import argparse
import sys


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "detect", help="find the persons of each photo and their 2D keypoints (offline, BlazePose)",
        description="Persons with a box get keypoints; photos without boxes get their persons found from their "
                    "faces. Imported keypoints and an annotator's edits are never replaced.")
    parser.add_argument("project", metavar="PROJECT", help="project folder")
    parser.add_argument("--item", metavar="NAME", help="only this item (image)")
    parser.add_argument("--overwrite-detected", action="store_true",
                        help="detect again where keypoints were detected before (never imported or edited ones)")
    parser.add_argument("--layout", choices=("body25", "coco17"), default="body25",
                        help="keypoint layout to store (default body25)")
    parser.add_argument("--find-persons", action="store_true",
                        help="also look for persons without a box in photos that have boxes")
    parser.set_defaults(func=run_detect)


def run_detect(args: argparse.Namespace) -> int:
    from contactlab.cli.pair import item_named
    from contactlab.detect.blazepose import load_mediapipe
    from contactlab.detect.project import detect_project
    from contactlab.io.store import Project

    load_mediapipe()  # a missing package is said before any work
    with Project.open(args.project) as project:
        items = [item_named(project, args.item, "--item")] if args.item else None
        results = detect_project(project, items, overwrite_detected=args.overwrite_detected,
                                 find=True if args.find_persons else None, layout=args.layout,
                                 progress=_print_result)
    done = [r for r in results if r.skipped is None]
    print(f"detected keypoints in {sum(r.detected for r in done)} boxed person(s), added "
          f"{sum(r.added for r in done)} person(s), kept {sum(r.kept for r in done)}, made "
          f"{sum(r.pair_id is not None for r in done)} pair(s) in {len(done)} image(s)"
          + (f"; {len(results) - len(done)} skipped" if len(done) < len(results) else ""))
    return 0


def _print_result(result) -> None:
    if result.skipped:
        print(f"{result.item}: skipped, {result.skipped}", file=sys.stderr)
        return
    pair = f", pair {result.pair_id} made" if result.pair_id is not None else ""
    missed = f", nobody found in {result.missed} box(es)" if result.missed else ""
    print(f"{result.item}: {result.detected} detected in boxes, {result.added} added, {result.kept} kept"
          f"{missed}{pair} ({result.seconds:.1f} s)")
