"""``contactlab open [PROJECT]`` and ``contactlab demo``: the annotation window.

``open --user NAME`` edits as NAME (else CONTACTLAB_USER, else the name of
Edit > Annotator name..., else the login name). ``open --review`` starts in review mode (the items waiting for review, their
metrics, heat map and reprojection errors, Accept / Send back / Reject).
``open --screenshot OUT.png`` opens the window, waits until the first item is
fully drawn, saves a picture of the whole window and quits (README picture,
automated checks). ``demo`` builds the demo project from synthetic scenes in
``<cache>/demo`` the first time (via ``contactlab synth``), then opens it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from contactlab import paths
from contactlab.errors import ContactLabError

DEMO_SCENES = 12
DEMO_SEED = 0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("open", help="open a project in the annotation window")
    parser.add_argument("project", nargs="?",
                        help="project folder or postgresql://host/db (default: the last one opened)")
    parser.add_argument("--screenshot", metavar="OUT.png",
                        help="save a picture of the window once the first item is shown, then quit")
    parser.add_argument("--review", action="store_true", help="open in review mode")
    parser.set_defaults(func=run_open)
    demo = subparsers.add_parser("demo", help="build the demo project (first time) and open it")
    demo.add_argument("--screenshot", metavar="OUT.png", help="as for `open`")
    demo.set_defaults(func=run_demo)


def demo_folder() -> Path:
    return paths.cache_dir() / "demo"


def build_demo(folder: Path) -> None:
    """Write the synthetic demo scenes into a new project at ``folder``."""
    from contactlab.cli import main as cli_main

    print(f"Building the demo project in {folder} ({DEMO_SCENES} synthetic scenes)...", flush=True)
    code = cli_main(["synth", str(folder), "--scenes", str(DEMO_SCENES), "--seed", str(DEMO_SEED)])
    if code != 0:
        raise ContactLabError("could not build the demo project", file=folder)


def run_demo(args: argparse.Namespace) -> int:
    from contactlab.io.store import DB_NAME

    folder = demo_folder()
    if not (folder / DB_NAME).is_file():
        build_demo(folder)
    return open_window(folder, args.screenshot)


def run_open(args: argparse.Namespace) -> int:
    from contactlab.cli.common import project_location

    return open_window(None if args.project is None else project_location(args.project), args.screenshot,
                       review=args.review, user=getattr(args, "user", None))


def open_window(folder: Path | str | None, screenshot: str | None, *, review: bool = False,
                user: str | None = None) -> int:
    """Run the window on ``folder`` (or a project URL) until it closes (see :func:`contactlab.app.launch.open_window`)."""
    from contactlab.app.launch import open_window as launch
    from contactlab.cli.common import open_project

    return launch(folder, screenshot, review=review, open_project=lambda location: open_project(location, create=True),
                  user=user)
