"""Edit > Annotator name...: who the window's edits are attributed to, saved in the app's settings.

The name is stored by :meth:`contactlab.app.settings.AppSettings.set_annotator`
and used from then on (and by the next windows, unless ``contactlab open
--user NAME`` or ``CONTACTLAB_USER`` names someone else).
"""

from __future__ import annotations

from PySide6.QtWidgets import QDialog, QDialogButtonBox, QFormLayout, QLabel, QLineEdit, QWidget


class AnnotatorDialog(QDialog):
    """A name box with OK and Cancel; :meth:`name` is the stripped text (OK stays off while it is empty)."""

    def __init__(self, current: str, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Annotator name")
        self.edit = QLineEdit(current)
        self.edit.selectAll()
        self.buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel)
        self.buttons.accepted.connect(self.accept)
        self.buttons.rejected.connect(self.reject)
        self.edit.textChanged.connect(
            lambda text: self.buttons.button(QDialogButtonBox.StandardButton.Ok).setEnabled(bool(text.strip())))
        layout = QFormLayout(self)
        layout.addRow(QLabel("Every edit you make is attributed to this name; the item list shows the items "
                             "assigned to it."))
        layout.addRow("Annotator", self.edit)
        layout.addRow(self.buttons)

    def name(self) -> str:
        return self.edit.text().strip()
