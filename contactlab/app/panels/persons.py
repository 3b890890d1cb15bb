"""The persons panel: every person of the item (a scrolling list), its pairs, the open pair, swap A and B,
and the buttons that pair two listed persons or delete a pair or a person."""

from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QColor
from PySide6.QtWidgets import (
    QAbstractItemView, QComboBox, QGroupBox, QHBoxLayout, QLabel, QListWidget, QListWidgetItem, QPushButton,
    QVBoxLayout, QWidget,
)

LIST_ROWS = 5  # rows shown before the list scrolls
ROLE_TEXT_COLORS = {"A": QColor(255, 120, 60), "B": QColor(70, 170, 255)}


def person_text(person, role: str) -> str:
    """``#5 A  box, 25 keypoints (openpose)``: one row of the list."""
    points = "no keypoints" if not person.keypoints else \
        f"{sum(1 for p in person.keypoints if len(p) < 3 or p[2] > 0.1)}/{len(person.keypoints)} keypoints"
    source = f" ({person.source})" if person.source else ""
    return f"#{person.idx}{' ' + role if role else ''}  {'box, ' if person.box else ''}{points}{source}"


class PersonsPanel(QGroupBox):
    """The persons of the image and the pairs stored for it.

    Signals: ``pair_chosen(pair_id)``, ``swap_requested()``, ``person_selected(idx)`` (a row clicked),
    ``pair_requested(a, b)`` (two rows selected, "Pair selected"), ``delete_pair_requested()``,
    ``delete_person_requested(idx)``.
    """

    pair_chosen = Signal(int)
    swap_requested = Signal()
    person_selected = Signal(int)
    pair_requested = Signal(int, int)
    delete_pair_requested = Signal()
    delete_person_requested = Signal(int)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__("Persons and pair", parent)
        self.persons = QListWidget()
        self.persons.setSelectionMode(QAbstractItemView.SelectionMode.ExtendedSelection)
        self.persons.setMinimumHeight(self.persons.fontMetrics().lineSpacing() * LIST_ROWS + 8)
        self.persons.setToolTip("Every person of the image; select two (Ctrl+click) and Pair selected")
        self.pairs = QComboBox()
        self.hint = QLabel("Click two boxes in the image (or select two persons) to pair them as A and B.")
        self.hint.setWordWrap(True)
        self.hint.setMinimumHeight(self.hint.fontMetrics().lineSpacing() * 2 + 4)
        self.swap = QPushButton("Swap A and B")
        self.pair_selected = QPushButton("Pair selected")
        self.pair_selected.setToolTip("Make the two selected persons a pair (contact class unset until chosen)")
        self.delete_pair = QPushButton("Delete pair")
        self.delete_pair.setToolTip("Delete the open pair (undoable)")
        self.delete_person = QPushButton("Delete person")
        self.delete_person.setToolTip("Delete the selected person (undoable; not while a pair names it)")
        buttons = QHBoxLayout()
        for button in (self.pair_selected, self.delete_pair, self.delete_person):
            buttons.addWidget(button)
        layout = QVBoxLayout(self)
        layout.addWidget(self.persons, 1)
        layout.addLayout(buttons)
        layout.addWidget(self.pairs)
        layout.addWidget(self.swap)
        layout.addWidget(self.hint)
        self.pairs.activated.connect(lambda index: self.pair_chosen.emit(int(self.pairs.itemData(index))))
        self.swap.clicked.connect(self.swap_requested)
        self.persons.itemClicked.connect(lambda row: self.person_selected.emit(int(row.data(Qt.ItemDataRole.UserRole))))
        self.persons.itemSelectionChanged.connect(self._selection_changed)
        self.pair_selected.clicked.connect(self._pair_selected)
        self.delete_pair.clicked.connect(self.delete_pair_requested)
        self.delete_person.clicked.connect(self._delete_person)
        self._selection_changed()

    def selected_ids(self) -> list[int]:
        return [int(row.data(Qt.ItemDataRole.UserRole)) for row in self.persons.selectedItems()]

    def _selection_changed(self) -> None:
        self.pair_selected.setEnabled(len(self.selected_ids()) == 2)
        self.delete_person.setEnabled(len(self.selected_ids()) == 1)

    def _pair_selected(self) -> None:
        ids = [self.persons.row(row) for row in self.persons.selectedItems()]
        if len(ids) == 2:  # in list order: the upper one is A
            a, b = (int(self.persons.item(r).data(Qt.ItemDataRole.UserRole)) for r in sorted(ids))
            self.pair_requested.emit(a, b)

    def _delete_person(self) -> None:
        ids = self.selected_ids()
        if len(ids) == 1:
            self.delete_person_requested.emit(ids[0])

    def set_state(self, persons: list, pairs: list, pair_id: int | None, roles: dict[int, str],
                  selected: int | None = None) -> None:
        """Show ``persons`` (all of them), ``pairs`` with ``pair_id`` open, and the ``selected`` person."""
        keep = set(self.selected_ids())  # a Ctrl+click selection of two rows stays
        if selected is not None and selected not in keep:
            keep = {selected}
        self.persons.blockSignals(True)
        self.persons.clear()
        for person in persons:
            role = roles.get(person.idx, "")
            row = QListWidgetItem(person_text(person, role))
            row.setData(Qt.ItemDataRole.UserRole, person.idx)
            if role:
                row.setForeground(ROLE_TEXT_COLORS[role])
                font = row.font()
                font.setBold(True)
                row.setFont(font)
            self.persons.addItem(row)
            if person.idx in keep:
                row.setSelected(True)
            if person.idx == selected or (selected is None and role == "A"):
                self.persons.scrollToItem(row, QAbstractItemView.ScrollHint.PositionAtCenter)
        self.persons.blockSignals(False)
        self._selection_changed()
        self.setTitle(f"Persons ({len(persons)}) and pair" if persons else "Persons and pair (no persons)")
        self.pairs.blockSignals(True)
        self.pairs.clear()
        for pair in pairs:
            ann = pair.annotation
            self.pairs.addItem(f"pair {pair.ord + 1}: A = #{ann.person_a}, B = #{ann.person_b}", pair.id)
            if pair.id == pair_id:
                self.pairs.setCurrentIndex(self.pairs.count() - 1)
        self.pairs.blockSignals(False)
        self.delete_pair.setEnabled(pair_id is not None)
