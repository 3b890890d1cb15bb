"""The export dialog: the formats of ``contactlab export`` as checkboxes, an output
folder, progress, and a summary of what was written.

The export runs :func:`contactlab.io.export.export_project` (what the command
line runs) in a worker thread on its own connection to the project, so the
files are the same as ``contactlab export PROJECT OUT --format ...`` writes.
"""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Signal
from PySide6.QtWidgets import (
    QCheckBox, QComboBox, QDialog, QFileDialog, QGridLayout, QHBoxLayout, QLabel, QLineEdit, QPlainTextEdit,
    QProgressBar, QPushButton, QVBoxLayout, QWidget,
)

from contactlab.app.threads import Job
from contactlab.io.formats.meshes import MESH_FORMATS
from contactlab.io.formats.registry import export_formats
from contactlab.workbench.jobs import local_folder, run_export

LISTED_FILES = 30


class ExportJob(Job):
    """Runs one export (:func:`~contactlab.workbench.jobs.run_export`); ``progress(label, done, total)``,
    then ``written(paths)`` or ``failed(message)``."""

    written = Signal(list)

    def __init__(self, project: str | Path, out: Path, formats: list[str], mesh_format: str,
                 parent: QWidget | None = None) -> None:
        super().__init__(lambda progress: run_export(project, out, formats, mesh_format, progress), parent)
        self.done.connect(self.written.emit)


def summary_text(out: Path, paths: list[str], formats: list[str]) -> str:
    """What was written: the count and size of the files, then the first few of them."""
    files = [Path(p) for p in paths]
    size = sum(f.stat().st_size for f in files if f.is_file())
    lines = [f"exported {', '.join(formats)} to {out}: {len(files)} file(s), {size / 1e6:.2f} MB"]
    for f in files[:LISTED_FILES]:
        lines.append(f"  {f.relative_to(out) if f.is_relative_to(out) else f}")
    if len(files) > LISTED_FILES:
        lines.append(f"  ... and {len(files) - LISTED_FILES} more")
    return "\n".join(lines)


class ExportDialog(QDialog):
    """See the module docstring. ``finished_export(paths)`` fires when the files are written."""

    finished_export = Signal(list)

    def __init__(self, project: str | Path, parent: QWidget | None = None, default_out: Path | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Export project")
        self.project = project  # the project's folder or postgresql:// URL (Project.location)
        self.job: ExportJob | None = None
        self.checks = {name: QCheckBox(name) for name in export_formats()}
        grid = QGridLayout()
        for k, box in enumerate(self.checks.values()):
            grid.addWidget(box, k // 3, k % 3)
        self.mesh_format = QComboBox()
        self.mesh_format.addItems(MESH_FORMATS)
        self.out = QLineEdit(str(default_out or local_folder(project) / "export"))
        browse = QPushButton("Browse...")
        browse.setAutoDefault(False)  # Enter exports
        browse.clicked.connect(self._browse)
        self.bar = QProgressBar()
        self.stage = QLabel("")
        self.summary = QPlainTextEdit()
        self.summary.setReadOnly(True)
        self.export_button = QPushButton("Export")
        self.export_button.setDefault(True)
        self.export_button.clicked.connect(self.start)
        close = QPushButton("Close")
        close.clicked.connect(self.close)
        layout = QVBoxLayout(self)
        layout.addWidget(QLabel("Formats"))
        layout.addLayout(grid)
        for label, widgets in (("Mesh files", (self.mesh_format,)), ("Output folder", (self.out, browse))):
            row = QHBoxLayout()
            row.addWidget(QLabel(label))
            for widget in widgets:
                row.addWidget(widget, 1 if widget is self.out else 0)
            layout.addLayout(row)
        layout.addWidget(self.stage)
        layout.addWidget(self.bar)
        layout.addWidget(self.summary, 1)
        buttons = QHBoxLayout()
        buttons.addStretch(1)
        buttons.addWidget(self.export_button)
        buttons.addWidget(close)
        layout.addLayout(buttons)
        self.resize(620, 460)

    @property
    def formats(self) -> list[str]:
        return [name for name, box in self.checks.items() if box.isChecked()]

    def _browse(self) -> None:
        folder = QFileDialog.getExistingDirectory(self, "Export into", self.out.text())
        if folder:
            self.out.setText(folder)

    def start(self) -> bool:
        """Export the checked formats into the output folder (in a thread)."""
        formats, out = self.formats, Path(self.out.text()).expanduser()
        if not formats or not self.out.text().strip():
            self.summary.setPlainText("Choose at least one format and an output folder.")
            return False
        self.export_button.setEnabled(False)
        self.summary.setPlainText("exporting...")
        self.job = ExportJob(self.project, out, formats, self.mesh_format.currentText(), self)
        self.job.progress.connect(self._progress)
        self.job.written.connect(lambda paths: self._written(out, paths, formats))
        self.job.failed.connect(self._failed)
        self.job.start()
        return True

    def _progress(self, label: str, done: int, total: int) -> None:
        self.stage.setText(label)
        self.bar.setRange(0, max(total, 1))
        self.bar.setValue(done)

    def _written(self, out: Path, paths: list, formats: list[str]) -> None:
        self.export_button.setEnabled(True)
        self.bar.setValue(self.bar.maximum())
        self.stage.setText("done")
        self.summary.setPlainText(summary_text(out, paths, formats))
        self.finished_export.emit(paths)

    def _failed(self, message: str) -> None:
        self.export_button.setEnabled(True)
        self.stage.setText("failed")
        self.summary.setPlainText(f"export failed: {message}")

    def closeEvent(self, event) -> None:  # noqa: N802
        if self.job is not None:
            self.job.wait(120_000)  # files are written atomically; let the running one finish
        super().closeEvent(event)
