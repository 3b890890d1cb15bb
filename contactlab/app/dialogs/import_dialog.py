"""The import dialog: the formats of ``contactlab import``, a source, an images
folder, progress, and a summary (items added, images missing).

The import runs what ``contactlab import`` runs
(:func:`contactlab.workbench.jobs.run_import`) in a worker thread on its own connection to the
project, so the window keeps responding and the result is the command line's.
"""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Signal
from PySide6.QtWidgets import (
    QCheckBox, QComboBox, QDialog, QFileDialog, QHBoxLayout, QLabel, QLineEdit, QPlainTextEdit, QProgressBar,
    QPushButton, QVBoxLayout, QWidget,
)

from contactlab.app.threads import Job
from contactlab.io.formats.registry import import_formats
from contactlab.workbench.jobs import run_import

MAX_LISTED_MISSING = 10
KEYPOINT_FORMATS = tuple(f.name for f in import_formats().values() if "--images" in f.options)  # the ones --images applies to


class ImportJob(Job):
    """Runs one import (:func:`~contactlab.workbench.jobs.run_import`); ``progress(label, done, total)``
    (total 0: unknown), then ``imported(stats, missing)`` or ``failed(message)``."""

    imported = Signal(dict, list)

    def __init__(self, project: str | Path, source: Path, fmt: str, images: Path | None, copy: bool,
                 parent: QWidget | None = None) -> None:
        super().__init__(lambda progress: run_import(project, source, fmt, images, copy, progress), parent)
        self.done.connect(lambda result: self.imported.emit(*result))


def summary_text(source: Path, fmt: str, stats: dict, missing: list[str]) -> str:
    """What was imported (as ``contactlab import`` prints it) and the images not found."""
    lines = [f"imported {source} ({fmt}): {stats.get('items', 0)} new items, "
             f"{stats.get('persons', 0)} persons, {stats.get('pairs', 0)} pairs"]
    if missing:
        listed = ", ".join(missing[:MAX_LISTED_MISSING]) + (" ..." if len(missing) > MAX_LISTED_MISSING else "")
        lines.append(f"{len(missing)} image(s) missing: {listed}")
    else:
        lines.append("no image missing")
    return "\n".join(lines)


class ImportDialog(QDialog):
    """See the module docstring. ``finished_import(stats, missing)`` fires when the import is stored."""

    finished_import = Signal(dict, list)

    def __init__(self, project: str | Path, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Import into the project")
        self.project = project  # the project's folder or postgresql:// URL (Project.location)
        self.job: ImportJob | None = None
        self.format = QComboBox()
        self.format.addItems(list(import_formats()))
        self.format.setToolTip("Format of the source, as `contactlab import --format`")
        self.source, self.images = QLineEdit(), QLineEdit()
        self.images.setPlaceholderText("folder of the images (keypoint and annotation formats)")
        self.copy_images = QCheckBox("copy the images into the project's images/ folder")
        self.bar = QProgressBar()
        self.stage = QLabel("")
        self.summary = QPlainTextEdit()
        self.summary.setReadOnly(True)
        self.import_button = QPushButton("Import")
        self.import_button.setDefault(True)  # Enter imports
        self.import_button.clicked.connect(self.start)
        close = QPushButton("Close")
        close.clicked.connect(self.close)
        layout = QVBoxLayout(self)
        self._row(layout, "Format", self.format)
        self._row(layout, "Source", self.source, self._browse_button(self.source, folder=False))
        self._row(layout, "Images", self.images, self._browse_button(self.images, folder=True))
        layout.addWidget(self.copy_images)
        layout.addWidget(self.stage)
        layout.addWidget(self.bar)
        layout.addWidget(self.summary, 1)
        buttons = QHBoxLayout()
        buttons.addStretch(1)
        buttons.addWidget(self.import_button)
        buttons.addWidget(close)
        layout.addLayout(buttons)
        self.format.currentTextChanged.connect(self._format_changed)
        self._format_changed(self.format.currentText())
        self.resize(620, 420)

    @staticmethod
    def _row(layout: QVBoxLayout, label: str, *widgets: QWidget) -> None:
        row = QHBoxLayout()
        row.addWidget(QLabel(label))
        for widget in widgets:
            row.addWidget(widget, 1 if isinstance(widget, (QLineEdit, QComboBox)) else 0)
        layout.addLayout(row)

    def _browse_button(self, target: QLineEdit, folder: bool) -> QPushButton:
        button = QPushButton("Browse...")
        button.setAutoDefault(False)
        button.clicked.connect(lambda: self._browse(target, folder))
        return button

    def _browse(self, target: QLineEdit, folder: bool) -> None:
        if folder:
            chosen = QFileDialog.getExistingDirectory(self, "Choose a folder", target.text())
        else:
            chosen, _ = QFileDialog.getOpenFileName(self, "Choose the source file (or cancel and type a folder)",
                                                    target.text())
        if chosen:
            target.setText(chosen)

    def _format_changed(self, fmt: str) -> None:
        self.images.setEnabled(fmt in KEYPOINT_FORMATS)

    def start(self) -> bool:
        """Import the source in the chosen format (in a thread); False when the form is incomplete."""
        text = self.source.text().strip()
        if not text:
            self.summary.setPlainText("Choose a source file or folder.")
            return False
        fmt = self.format.currentText()
        images = self.images.text().strip() if self.images.isEnabled() else ""
        source = Path(text).expanduser()
        self.import_button.setEnabled(False)
        self.summary.setPlainText("importing...")
        self.job = ImportJob(self.project, source, fmt, Path(images).expanduser() if images else None,
                             self.copy_images.isChecked(), self)
        self.job.progress.connect(self._progress)
        self.job.imported.connect(lambda stats, missing: self._imported(source, fmt, stats, missing))
        self.job.failed.connect(self._failed)
        self.job.start()
        return True

    def _progress(self, label: str, done: int, total: int) -> None:
        self.stage.setText(label)
        self.bar.setRange(0, total)  # 0..0: a busy bar while the source is read
        self.bar.setValue(done)

    def _imported(self, source: Path, fmt: str, stats: dict, missing: list) -> None:
        self.import_button.setEnabled(True)
        self.bar.setRange(0, 1)
        self.bar.setValue(1)
        self.stage.setText("done")
        self.summary.setPlainText(summary_text(source, fmt, stats, missing))
        self.finished_import.emit(stats, missing)

    def _failed(self, message: str) -> None:
        self.import_button.setEnabled(True)
        self.bar.setRange(0, 1)
        self.bar.setValue(0)
        self.stage.setText("failed")
        self.summary.setPlainText(f"import failed: {message}")

    def closeEvent(self, event) -> None:  # noqa: N802
        if self.job is not None:
            self.job.wait(120_000)  # the import is one transaction; let it finish
        super().closeEvent(event)
