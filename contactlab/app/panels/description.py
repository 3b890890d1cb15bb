"""The description panel: the pair's contact class, description and comment, written as they are typed."""

from __future__ import annotations

from PySide6.QtCore import QTimer, Signal
from PySide6.QtWidgets import (
    QButtonGroup, QGroupBox, QHBoxLayout, QLineEdit, QPlainTextEdit, QRadioButton, QVBoxLayout, QWidget,
)

from contactlab.annotate.signature import CONTACT_CLASSES

TEXT_COMMIT_MS = 80  # typed text reaches the store within 100 ms of the last keystroke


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
