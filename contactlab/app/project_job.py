"""A worker thread that runs one long project operation (import, export) and reports progress."""

from __future__ import annotations

from typing import Callable

from PySide6.QtCore import QThread, Signal


class ProjectJob(QThread):
    """Base of the import and export jobs: ``progress(label, done, total)``, total 0 meaning unknown."""

    progress = Signal(str, int, int)

    def progress_counter(self, label: str, total: int) -> Callable[[int], None]:
        """A tqdm-like ``advance(n=1)`` callback for the io layer that emits ``progress``."""
        done = [0]

        def advance(n: int = 1) -> None:
            done[0] += n
            self.progress.emit(label, done[0], total)

        self.progress.emit(label, 0, total)
        return advance
