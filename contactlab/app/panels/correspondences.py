"""The correspondences panel: the open pair's correspondences as a table, selection and delete.

One row per correspondence: its number (the number of its markers on the
pick and scene views, on its colour), the region on A and on B, and the
facets when it is known at facet level. A new row is scrolled into view; the
selected row follows the selection made in the views (Ctrl+click on a mark).
"""

from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QColor
from PySide6.QtWidgets import (
    QAbstractItemView, QGroupBox, QHeaderView, QPushButton, QTableWidget, QTableWidgetItem, QVBoxLayout, QWidget,
)

from contactlab.annotate.signature import Correspondence
from contactlab.app.drawing import correspondence_color, marker_text_color

COLUMNS = ("#", "A region", "B region", "facets A/B")


def facets_text(corr: Correspondence) -> str:
    """``1203 / 877`` (the facet on A and on B; ``-`` for a side known by region only), ``region`` when
    neither side has a facet."""
    if corr.face_a is None and corr.face_b is None:
        return "region"
    return " / ".join("-" if face is None else str(face) for face in (corr.face_a, corr.face_b))


class CorrespondencesPanel(QGroupBox):
    """Numbered correspondences in their colours; ``selected(index or -1)``, ``delete_requested``."""

    selected = Signal(int)
    delete_requested = Signal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__("Correspondences", parent)
        self.table = QTableWidget(0, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.table.verticalHeader().hide()
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.setWordWrap(False)
        self.table.setTextElideMode(Qt.TextElideMode.ElideMiddle)  # "right ... chest": both ends tell
        header = self.table.horizontalHeader()
        header.setSectionResizeMode(QHeaderView.ResizeMode.Stretch)  # the region names share the width
        for column in (0, 3):
            header.setSectionResizeMode(column, QHeaderView.ResizeMode.ResizeToContents)
        self.table.verticalHeader().setDefaultSectionSize(self.fontMetrics().height() + 6)
        self.delete = QPushButton("Delete")
        layout = QVBoxLayout(self)
        layout.addWidget(self.table)
        layout.addWidget(self.delete)
        self._rows: tuple = ()
        self.table.itemSelectionChanged.connect(self._selection_changed)
        self.delete.clicked.connect(self.delete_requested)

    def set_correspondences(self, correspondences: tuple[Correspondence, ...], names: list[str],
                            selected: int | None) -> None:
        """Show the rows (rebuilt only when they changed), select ``selected`` and scroll to it, or to the
        new row when one was added."""
        rows = (tuple(correspondences), tuple(names))
        added = len(correspondences) > len(self._rows[0]) if self._rows else bool(correspondences)
        self.table.blockSignals(True)
        if rows != self._rows:
            shown = self._rows[0] if self._rows and self._rows[1] == rows[1] else ()
            self._rows = rows
            self.table.setRowCount(len(correspondences))
            changed = [index for index, corr in enumerate(correspondences)
                       if index >= len(shown) or shown[index] != corr]  # rows already showing their text stay
            if changed:
                self._fill_rows(changed, correspondences, names)
        self.table.clearSelection()
        if selected is not None and 0 <= selected < self.table.rowCount():
            self.table.selectRow(selected)
            self.table.scrollToItem(self.table.item(selected, 0))
        elif added:
            self.table.scrollToBottom()
        self.table.blockSignals(False)

    def _fill_rows(self, rows: list[int], correspondences, names: list[str]) -> None:
        """Rows ``rows`` show their correspondences; the view hears of it once (a mirror or swap rewrites every
        row: one signal per cell made the table about 3 ms an edit, a range of rows changed once is a tenth)."""
        model = self.table.model()
        model.blockSignals(True)
        try:
            for index in rows:
                self._fill_row(index, correspondences[index], names)
        finally:
            model.blockSignals(False)
        model.dataChanged.emit(model.index(rows[0], 0), model.index(rows[-1], len(COLUMNS) - 1))

    def _fill_row(self, index: int, corr: Correspondence, names: list[str]) -> None:
        """Row ``index`` shows ``corr``: its cells' texts are rewritten (the cells made once per row)."""
        if self.table.item(index, 0) is None:
            color = correspondence_color(index)
            number = QTableWidgetItem(str(index + 1))
            number.setTextAlignment(Qt.AlignmentFlag.AlignCenter)
            number.setBackground(QColor(*color))
            number.setForeground(QColor(*marker_text_color(color)))
            number.setToolTip(number.text())
            self.table.setItem(index, 0, number)
        for column, text in enumerate((names[corr.region_a], names[corr.region_b], facets_text(corr)), start=1):
            cell = self.table.item(index, column)
            if cell is None:
                cell = QTableWidgetItem()
                self.table.setItem(index, column, cell)
            if cell.text() != text:
                cell.setText(text)
                cell.setToolTip(text)

    def _selection_changed(self) -> None:
        rows = self.table.selectionModel().selectedRows()
        self.selected.emit(rows[0].row() if rows else -1)

    @property
    def selected_row(self) -> int:
        """The selected row, or -1."""
        rows = self.table.selectionModel().selectedRows()
        return rows[0].row() if rows else -1
