"""``contactlab open [PROJECT]`` and ``contactlab demo``: the annotation window.

``open --review`` starts in review mode (the items waiting for review, their
metrics, heat map and reprojection errors, Accept / Send back / Reject).
``open --screenshot OUT.png`` opens the window, waits until the first item is
fully drawn, saves a picture of the whole window and quits (README picture,
automated checks). ``demo`` builds the demo project from synthetic scenes in
``<cache>/demo`` the first time (via ``contactlab synth``), then opens it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from contactlab import paths
from contactlab.errors import ContactLabError

DEMO_SCENES = 12
DEMO_SEED = 0
SCREENSHOT_SETTLE_MS = 700
SCREENSHOT_TIMEOUT_MS = 300_000  # a cold Anny build takes up to ~3 minutes


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("open", help="open a project in the annotation window")
    parser.add_argument("project", nargs="?", help="project folder (default: the last one opened)")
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
    return open_window(None if args.project is None else Path(args.project), args.screenshot, review=args.review)


def _choose_folder(settings) -> Path | None:
    """The last project opened, else one the user picks."""
    last = settings.recent_project()
    if last is not None:
        return last
    from PySide6.QtWidgets import QFileDialog

    chosen = QFileDialog.getExistingDirectory(None, "ContactLab: open or create a project folder")
    return Path(chosen) if chosen else None


def open_window(folder: Path | None, screenshot: str | None, *, review: bool = False) -> int:
    """Run the window on ``folder`` until it closes (or the screenshot is saved)."""
    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication

    from contactlab.app.settings import AppSettings
    from contactlab.io.store import Project

    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("ContactLab")
    app.setOrganizationName("ContactLab")
    settings = AppSettings()
    folder = folder if folder is not None else _choose_folder(settings)
    if folder is None:
        return 0
    project = Project.open_or_create(folder)
    settings.set_recent_project(folder)
    from contactlab.app.main_window import MainWindow

    window = MainWindow(project, settings.qsettings, quiet=bool(screenshot), review=review)
    window.show()
    result = {"code": 0}
    if screenshot:
        def save(_item_id: int) -> None:
            QTimer.singleShot(SCREENSHOT_SETTLE_MS, lambda: _save_and_quit(window, screenshot, result))

        if review:
            window.review.ready.connect(lambda: save(0))  # review metrics arrive after the item is drawn
        else:
            window.item_shown.connect(save)
        window.load_failed.connect(lambda message: _fail(window, message, result))
        QTimer.singleShot(SCREENSHOT_TIMEOUT_MS, lambda: _timed_out(window, screenshot, result))
    app.exec()
    project.close()
    return result["code"]


def _save_and_quit(window, out: str, result: dict) -> None:
    from contactlab.atomic import atomic_path

    with atomic_path(out) as tmp:
        if not window.screenshot().save(str(tmp), "PNG"):
            result["code"] = 1
    print(f"wrote {out}")
    window.close()


def _timed_out(window, out: str, result: dict) -> None:
    """Never hang a script: after the timeout, save what is shown and fail."""
    if not window.isVisible():
        return
    print(f"contactlab: error: the first item was not fully shown within {SCREENSHOT_TIMEOUT_MS // 1000} s; "
          "saving the window as it is", file=sys.stderr)
    _save_and_quit(window, out, result)
    result["code"] = 1


def _fail(window, message: str, result: dict) -> None:
    print(f"contactlab: error: {message}", file=sys.stderr)
    result["code"] = 1
    window.close()
