"""The persons panel: the item's persons and pairs, the open pair, swap A and B."""

from __future__ import annotations

from PySide6.QtCore import Signal
from PySide6.QtWidgets import QComboBox, QGroupBox, QLabel, QPushButton, QVBoxLayout, QWidget


class PersonsPanel(QGroupBox):
    """The persons of the image and the pairs stored for it; ``pair_chosen(pair_id)``."""

    pair_chosen = Signal(int)
    swap_requested = Signal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__("Persons and pair", parent)
        self.persons = QLabel("")
        self.persons.setWordWrap(True)
        self.pairs = QComboBox()
        self.hint = QLabel("Click two boxes in the image to choose persons A and B.")
        self.hint.setWordWrap(True)
        self.hint.setMinimumHeight(self.hint.fontMetrics().lineSpacing() * 2 + 4)
        self.swap = QPushButton("Swap A and B")
        layout = QVBoxLayout(self)
        layout.addWidget(self.persons)
        layout.addWidget(self.pairs)
        layout.addWidget(self.swap)
        layout.addWidget(self.hint)
        self.pairs.activated.connect(lambda index: self.pair_chosen.emit(int(self.pairs.itemData(index))))
        self.swap.clicked.connect(self.swap_requested)

    def set_state(self, persons: list, pairs: list, pair_id: int | None, roles: dict[int, str]) -> None:
        text = ", ".join(f"#{p.idx}{' (' + roles[p.idx] + ')' if p.idx in roles else ''}" for p in persons)
        self.persons.setText(f"{len(persons)} persons: {text}" if persons else "no persons")
        self.pairs.blockSignals(True)
        self.pairs.clear()
        for pair in pairs:
            ann = pair.annotation
            self.pairs.addItem(f"pair {pair.ord + 1}: A = #{ann.person_a}, B = #{ann.person_b}", pair.id)
            if pair.id == pair_id:
                self.pairs.setCurrentIndex(self.pairs.count() - 1)
        self.pairs.blockSignals(False)
