"""``contactlab relink PROJECT FOLDER``: point the items whose image is missing at a folder."""

from __future__ import annotations

import argparse

MAX_LISTED = 10


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("relink", help="point the items whose image file is missing at a folder")
    parser.add_argument("project", metavar="PROJECT", help="project folder")
    parser.add_argument("folder", metavar="FOLDER", help="folder holding the images (matched by file name)")
    parser.set_defaults(func=run_relink)


def run_relink(args: argparse.Namespace) -> int:
    from contactlab.io.relink import relink_images
    from contactlab.io.store import Project

    with Project.open(args.project) as project:
        result = relink_images(project, args.folder)
    print(f"relinked {len(result.relinked)} image(s) of {args.project} to {args.folder}")
    if result.still_missing:
        listed = ", ".join(result.still_missing[:MAX_LISTED]) + (" ..." if len(result.still_missing) > MAX_LISTED else "")
        print(f"warning: {len(result.still_missing)} image(s) still missing: {listed}")
    return 0
