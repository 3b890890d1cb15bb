"""The window's one thread helper: workbench jobs off the GUI thread, results back on it.

:class:`Job` runs a plain function (a :mod:`contactlab.workbench.jobs` job, a
review's metrics) in a QThread and emits ``progress(label, done, total)``,
``done(result)`` or ``failed(message)`` on the GUI thread. :class:`QtRunner`
is the workbench's :class:`~contactlab.workbench.jobs.Runner` made of jobs.
:class:`GuiCall` turns a call from any thread into a call on the GUI thread
(the live fit's ``notify``). :func:`thread_for` moves a QObject worker with a
``run`` slot to a new thread (the body loader).
"""

from __future__ import annotations

from typing import Any, Callable

from PySide6.QtCore import QObject, QThread, Signal

from contactlab.errors import ContactLabError


class Job(QThread):
    """``work(progress)`` in a thread; ``progress(label, done, total)`` (total 0: unknown), then
    ``done(result)`` or ``failed(message)``."""

    progress = Signal(str, int, int)
    done = Signal(object)
    failed = Signal(str)

    def __init__(self, work: Callable[[Callable[[str, int, int], None]], Any], parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._work = work

    def run(self) -> None:  # noqa: D102
        try:
            result = self._work(self.progress.emit)
        except (ContactLabError, OSError, ValueError) as exc:
            self.failed.emit(str(exc))
            return
        except Exception as exc:  # noqa: BLE001 - shown to the user; the window keeps running
            self.failed.emit(f"{type(exc).__name__}: {exc}")
            return
        self.done.emit(result)


class QtRunner(QObject):
    """Runs workbench work in :class:`Job` threads; callbacks arrive on the GUI thread."""

    def __init__(self, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.jobs: list[Job] = []

    def run(self, work, done, failed) -> None:
        job = Job(lambda _progress: work(), self)
        job.done.connect(done)
        job.failed.connect(failed)
        job.finished.connect(lambda j=job: self.jobs.remove(j) if j in self.jobs else None)
        self.jobs.append(job)
        job.start()

    def wait(self, timeout_ms: int = 60_000) -> None:
        """Wait for the running jobs (before the window's renderers go)."""
        for job in list(self.jobs):
            job.wait(timeout_ms)


class GuiCall(QObject):
    """``GuiCall(fn)()`` from any thread calls ``fn()`` on the GUI thread (queued)."""

    _call = Signal()

    def __init__(self, fn: Callable[[], None], parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._call.connect(fn)

    def __call__(self) -> None:
        self._call.emit()


def thread_for(worker: QObject, parent: QObject) -> QThread:
    """A new thread owned by ``parent`` that calls ``worker.run`` when started (not started yet);
    it quits when the worker emits ``loaded`` or ``failed``."""
    thread = QThread(parent)
    worker.moveToThread(thread)
    thread.started.connect(worker.run)
    for signal in (worker.loaded, worker.failed):
        signal.connect(thread.quit)
    return thread
