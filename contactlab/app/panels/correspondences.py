"""The correspondences panel: the open pair's region and facet correspondences, selection and delete."""

from __future__ import annotations

from PySide6.QtCore import Signal
from PySide6.QtGui import QColor
from PySide6.QtWidgets import QGroupBox, QListWidget, QListWidgetItem, QPushButton, QVBoxLayout, QWidget

from contactlab.annotate.signature import Correspondence
from contactlab.app.drawing import correspondence_color


class CorrespondencesPanel(QGroupBox):
    """Numbered correspondences in their colours; ``selected(index or -1)``, ``delete_requested``."""

    selected = Signal(int)
    delete_requested = Signal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__("Correspondences", parent)
        self.list = QListWidget()
        self.delete = QPushButton("Delete")
        layout = QVBoxLayout(self)
        layout.addWidget(self.list)
        layout.addWidget(self.delete)
        self.list.currentRowChanged.connect(self.selected)
        self.delete.clicked.connect(self.delete_requested)

    def set_correspondences(self, correspondences: tuple[Correspondence, ...], names: list[str],
                            selected: int | None) -> None:
        self.list.blockSignals(True)
        self.list.clear()
        for index, corr in enumerate(correspondences):
            kind = "facet" if corr.facet_level else "region"
            row = QListWidgetItem(f"{index + 1}. A: {names[corr.region_a]}  \u2194  B: {names[corr.region_b]}  ({kind})")
            row.setForeground(QColor(*correspondence_color(index)))
            self.list.addItem(row)
        self.list.setCurrentRow(-1 if selected is None else selected)
        self.list.blockSignals(False)
