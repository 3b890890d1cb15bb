"""Long jobs without Qt: import, export, and running work off the caller's thread.

:func:`run_import` and :func:`run_export` are what ``contactlab import`` and
``contactlab export`` run, on their own connection to the project (its folder
or server URL, :attr:`~contactlab.io.store.Project.location`), reporting
``progress(label, done, total)`` (total 0: unknown). A :class:`Runner` runs a
function somewhere and calls back on the owner's thread: :class:`InlineRunner`
at once, :class:`ThreadRunner` in a thread with the callbacks delivered by
:meth:`ThreadRunner.poll`; the window brings its own (``contactlab.app.threads``).
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any, Callable, Protocol

from contactlab.errors import ContactLabError

Progress = Callable[[str, int, int], None]
# Where a job opens the project: its folder, or its postgresql:// URL (``Project.location``; a Path would fold the //).
Location = str | Path


def local_folder(project: Location) -> Path:
    """The folder files of the project go to by default (an export): its own, or the current one for a server project."""
    from contactlab.io.store.postgres import is_url

    return Path.cwd() if is_url(str(project)) else Path(project)


def counter(progress: Progress, label: str, total: int) -> Callable[[int], None]:
    """A tqdm-like ``advance(n=1)`` callback for the io layer that reports ``progress``."""
    done = [0]

    def advance(n: int = 1) -> None:
        done[0] += n
        progress(label, done[0], total)

    progress(label, 0, total)
    return advance


def run_import(project: Location, source: Path, fmt: str, images: Path | None, copy: bool,
               progress: Progress) -> tuple[dict, list[str]]:
    """Import ``source`` as ``contactlab import`` does; returns (stats, missing images)."""
    from contactlab.io.importer import copy_images, read_source, still_missing
    from contactlab.io.store import Project

    with Project.open(project) as project:
        progress(f"reading {Path(source).name}", 0, 0)
        batch = read_source(project, source, fmt, images)
        if copy:
            copy_images(project, batch, counter(progress, "copying images", len(batch.items)))
        stats = project.import_batch(batch, counter(progress, "importing", len(batch.items)))
        missing = still_missing(project, batch)
    return dict(stats), missing


def run_export(project: Location, out: Path, formats: list[str], mesh_format: str, progress: Progress) -> list[str]:
    """Export as ``contactlab export`` does; returns the paths written."""
    from contactlab.io.export import export_project
    from contactlab.io.store import Project

    with Project.open(project) as project:
        return [str(p) for p in export_project(project, out, formats, mesh_format=mesh_format,
                                               progress=lambda label, total: counter(progress, label, total))]


def run_relink(project: Location, folder: Path):
    """Point the items whose image is missing at ``folder``'s files, as ``contactlab relink`` does;
    returns the :class:`~contactlab.io.relink.RelinkResult`."""
    from contactlab.io.relink import relink_images
    from contactlab.io.store import Project

    with Project.open(project) as project:
        return relink_images(project, folder)


def run_detect(project: Location, item_id: int):
    """Detect item ``item_id``'s persons and keypoints, keeping what was already detected;
    returns the :class:`~contactlab.detect.project.ItemDetection`."""
    from contactlab.detect.project import default_model, detect_item
    from contactlab.io.store import Project

    model = default_model()  # loaded once per process; ContactLabError without mediapipe
    with Project.open(project) as project:
        return detect_item(project, project.item(item_id), overwrite_detected=False, model=model)


class Runner(Protocol):
    """Runs ``work()`` and calls ``done(result)`` or ``failed(message)`` on the owner's thread."""

    def run(self, work: Callable[[], Any], done: Callable[[Any], None], failed: Callable[[str], None]) -> None: ...


def _message(exc: BaseException) -> str | None:
    return str(exc) if isinstance(exc, (ContactLabError, OSError, ValueError)) else None


class InlineRunner:
    """Runs at once, on the caller's thread."""

    def run(self, work, done, failed) -> None:
        try:
            result = work()
        except Exception as exc:  # noqa: BLE001 - reported, like a worker thread's
            failed(_message(exc) or f"{type(exc).__name__}: {exc}")
            return
        done(result)


class ThreadRunner:
    """Runs in a thread; :meth:`poll` (on the owner's thread) delivers the callbacks."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._results: list[tuple[Callable, Any]] = []
        self._threads: list[threading.Thread] = []

    def run(self, work, done, failed) -> None:
        def target() -> None:
            try:
                outcome = (done, work())
            except Exception as exc:  # noqa: BLE001
                outcome = (failed, _message(exc) or f"{type(exc).__name__}: {exc}")
            with self._lock:
                self._results.append(outcome)

        thread = threading.Thread(target=target, daemon=True)
        self._threads.append(thread)
        thread.start()

    def poll(self) -> int:
        with self._lock:
            results, self._results = self._results, []
        for callback, value in results:
            callback(value)
        return len(results)

    def wait(self, timeout_s: float = 120.0) -> None:
        for thread in self._threads:
            thread.join(timeout_s)
        self._threads = [t for t in self._threads if t.is_alive()]
        self.poll()
