"""The side panels: items (with status filter), persons and pairs,
correspondences, and the pair's description, contact class and comment.

Panels only display and forward: they emit what the user chose and are
refreshed by the window from the workbench's state.
"""

from __future__ import annotations

from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtGui import QColor
from PySide6.QtWidgets import (
    QButtonGroup, QComboBox, QGroupBox, QHBoxLayout, QLabel, QLineEdit, QListWidget, QListWidgetItem,
    QPlainTextEdit, QPushButton, QRadioButton, QVBoxLayout, QWidget,
)

from contactlab.annotate.signature import CONTACT_CLASSES, Correspondence
from contactlab.app.drawing import correspondence_color
from contactlab.io.store import ITEM_STATUSES

TEXT_COMMIT_MS = 80  # typed text reaches the store within 100 ms of the last keystroke


class ItemsPanel(QGroupBox):
    """The project's items with their status; ``item_chosen(item_id)``."""

    item_chosen = Signal(int)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__("Items", parent)
        self.filter = QComboBox()
        self.filter.addItems(["all", *ITEM_STATUSES])
        self.list = QListWidget()
        layout = QVBoxLayout(self)
        row = QHBoxLayout()
        row.addWidget(QLabel("Status"))
        row.addWidget(self.filter, 1)
        layout.addLayout(row)
        layout.addWidget(self.list)
        self.list.itemActivated.connect(self._chosen)
        self.list.itemClicked.connect(self._chosen)
        self._items: list = []

    @property
    def shown_items(self) -> list:
        """The items the list shows (those passing the status filter), in order."""
        return list(self._items)

    def set_items(self, items: list, current_id: int | None) -> None:
        """Show ``items`` (store Items, already filtered by the session), selecting ``current_id``."""
        self._items = list(items)
        self.list.blockSignals(True)
        self.list.clear()
        for item in self._items:
            row = QListWidgetItem(f"{item.name}   [{item.status}]")
            row.setData(Qt.ItemDataRole.UserRole, item.id)
            self.list.addItem(row)
            if item.id == current_id:
                self.list.setCurrentItem(row)
        self.list.blockSignals(False)

    def _chosen(self, row: QListWidgetItem) -> None:
        self.item_chosen.emit(int(row.data(Qt.ItemDataRole.UserRole)))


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


class _TextBox(QPlainTextEdit):
    """The description box: Tab moves the focus on (never typed), leaving writes the text."""

    left = Signal()

    def __init__(self) -> None:
        super().__init__()
        self.setTabChangesFocus(True)

    def focusOutEvent(self, event) -> None:  # noqa: N802
        self.left.emit()
        super().focusOutEvent(event)


class DescriptionPanel(QGroupBox):
    """Contact class, description and comment of the pair; text is written 80 ms after the last
    keystroke, when the focus leaves a box, and when asked (before another pair opens, on close)."""

    class_chosen = Signal(int)
    description_edited = Signal(str)
    comment_edited = Signal(str)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__("Description", parent)
        self.class_buttons = QButtonGroup(self)
        row = QHBoxLayout()
        for value, name in CONTACT_CLASSES.items():
            button = QRadioButton(f"{value} {name}")
            self.class_buttons.addButton(button, value)
            row.addWidget(button)
        self.description = _TextBox()
        self.description.setPlaceholderText("Describe the contact, naming person A and person B")
        self.comment = QLineEdit()
        self.comment.setPlaceholderText("Comment")
        layout = QVBoxLayout(self)
        layout.addLayout(row)
        layout.addWidget(self.description, 1)
        layout.addWidget(self.comment)
        self.class_buttons.idClicked.connect(self.class_chosen)
        self._timer = QTimer(self, singleShot=True, interval=TEXT_COMMIT_MS)
        self._timer.timeout.connect(self.commit_text)
        self.description.textChanged.connect(self._timer.start)
        self.comment.textEdited.connect(lambda _text: self._timer.start())
        self.description.left.connect(self.commit_text)
        self.comment.editingFinished.connect(self.commit_text)

    def commit_text(self) -> None:
        """Send pending text edits now (also called before switching pairs)."""
        self._timer.stop()
        self.description_edited.emit(self.description.toPlainText())
        self.comment_edited.emit(self.comment.text())

    def set_annotation(self, annotation) -> None:
        enabled = annotation is not None
        self.setEnabled(enabled)
        for widget in (self.description, self.comment):
            widget.blockSignals(True)
        description = annotation.description if enabled else ""
        if self.description.toPlainText() != description:
            self.description.setPlainText(description)
        comment = annotation.comment if enabled else ""
        if self.comment.text() != comment:
            self.comment.setText(comment)
        for widget in (self.description, self.comment):
            widget.blockSignals(False)
        if enabled:
            button = self.class_buttons.button(annotation.contact_class)  # None while the class is unset
            self.class_buttons.setExclusive(False)  # an exclusive group cannot show no choice
            for other in self.class_buttons.buttons():
                other.setChecked(other is button)
            self.class_buttons.setExclusive(True)
