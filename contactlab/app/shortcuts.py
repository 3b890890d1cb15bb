"""The window's actions and their default shortcuts, remappable in QSettings.

Shortcuts are stored under ``shortcuts/<action name>``; the settings dialog
edits them and the window re-reads them at once.
"""

from __future__ import annotations

from PySide6.QtCore import QSettings
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import QDialog, QDialogButtonBox, QFormLayout, QKeySequenceEdit, QVBoxLayout, QWidget

DEFAULT_SHORTCUTS: dict[str, str] = {
    "next_item": "PgDown",
    "previous_item": "PgUp",
    "submit_next": "Ctrl+Return",
    "region_mode": "R",
    "facet_mode": "F",
    "delete": "Delete",
    "undo": "Ctrl+Z",
    "redo": "Ctrl+Shift+Z",
    "class_0": "0",
    "class_1": "1",
    "class_2": "2",
    "mirror": "M",
    "swap": "S",
    "next_pair": "Tab",
    "deselect": "Escape",
    "refit": "Ctrl+F",
    "live_fit": "L",
    "cancel_fit": "Ctrl+.",
    "keep_fit": "K",
    "revert_fit": "Backspace",
    "review_mode": "Ctrl+Shift+R",
    "review_accept": "Ctrl+1",
    "review_send_back": "Ctrl+2",
    "review_reject": "Ctrl+3",
    "suggest_contacts": "G",
    "suggestion_accept": "Y",
    "suggestion_dismiss": "N",
    "import": "Ctrl+I",
    "export": "Ctrl+E",
}


def shortcut_for(settings: QSettings, name: str) -> str:
    return str(settings.value(f"shortcuts/{name}", DEFAULT_SHORTCUTS[name]))


def apply_shortcut(action: QAction, name: str, settings: QSettings) -> None:
    """Set ``action``'s shortcut from the settings and show it in its tooltip."""
    sequence = QKeySequence(shortcut_for(settings, name))
    action.setShortcut(sequence)
    text = action.text().replace("&", "")
    hint = sequence.toString(QKeySequence.SequenceFormat.NativeText)
    action.setToolTip(f"{text} ({hint})" if hint else text)


class ShortcutDialog(QDialog):
    """Edit every shortcut; OK writes them to the settings."""

    def __init__(self, actions: dict[str, QAction], settings: QSettings, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("ContactLab shortcuts")
        self._settings = settings
        self._edits: dict[str, QKeySequenceEdit] = {}
        form = QFormLayout()
        for name, action in actions.items():
            edit = QKeySequenceEdit(QKeySequence(shortcut_for(settings, name)))
            self._edits[name] = edit
            form.addRow(action.text().replace("&", ""), edit)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        layout = QVBoxLayout(self)
        layout.addLayout(form)
        layout.addWidget(buttons)

    def accept(self) -> None:
        for name, edit in self._edits.items():
            self._settings.setValue(f"shortcuts/{name}", edit.keySequence().toString())
        super().accept()
