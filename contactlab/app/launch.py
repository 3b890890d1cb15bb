"""Starting the window: the Qt application, the project folder, and ``--screenshot``.

``contactlab open`` and ``contactlab demo`` call :func:`open_window`; with
``screenshot`` it waits until the first item is fully drawn (in review mode:
until its metrics are drawn), saves a picture of the whole window and quits,
and never hangs a script (after :data:`SCREENSHOT_TIMEOUT_MS` it saves what
is shown and fails).
"""

from __future__ import annotations

import sys
from pathlib import Path

from PySide6.QtCore import QTimer
from PySide6.QtWidgets import QApplication, QFileDialog

from contactlab.app.settings import AppSettings

SCREENSHOT_SETTLE_MS = 700
SCREENSHOT_TIMEOUT_MS = 300_000  # a cold Anny build takes up to ~3 minutes


def _choose_folder(settings) -> Path | str | None:
    """The last project opened (a folder or a server URL), else one the user picks."""
    last = settings.recent_project()
    if last is not None:
        return last
    chosen = QFileDialog.getExistingDirectory(None, "ContactLab: open or create a project folder")
    return Path(chosen) if chosen else None


def open_window(folder: Path | str | None, screenshot: str | None, *, review: bool = False,
                open_project=None, user: str | None = None) -> int:
    """Run the window on ``folder`` (or a project URL) until it closes (or the screenshot is saved);
    ``open_project(location)`` opens or creates the project (default: a folder's); ``user``: ``--user``."""
    from contactlab.io.store import Project

    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("ContactLab")
    app.setOrganizationName("ContactLab")
    settings = AppSettings()
    folder = folder if folder is not None else _choose_folder(settings)
    if folder is None:
        return 0
    project = (open_project or Project.open_or_create)(folder)
    settings.set_recent_project(folder)
    from contactlab.app.main_window import MainWindow

    window = MainWindow(project, settings.qsettings, quiet=bool(screenshot), review=review, user=user)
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
