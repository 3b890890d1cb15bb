"""The Shortcuts dialog and Help > Keys, both read from the actions table.

The dialog edits every action's key; OK refuses a key given to two actions
(naming both) and writes the keys to the settings, *Reset to defaults* puts
back the table's keys. Keys are taken by the edit as typed, Tab included.
"""

from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtGui import QKeySequence
from PySide6.QtWidgets import (
    QDialog, QDialogButtonBox, QFormLayout, QKeySequenceEdit, QLabel, QPushButton, QScrollArea, QTextBrowser,
    QVBoxLayout, QWidget,
)

from contactlab.app.actions import ACTIONS, MENUS


def label_of(name: str) -> str:
    spec = next(s for s in ACTIONS if s.name == name)
    return spec.text.replace("&", "")


def clashes(keys: dict[str, str]) -> list[tuple[str, str, str]]:
    """(key, first action, second action) for every key given to two actions."""
    seen: dict[str, str] = {}
    out = []
    for name, key in keys.items():
        if not key:
            continue
        if key in seen:
            out.append((key, seen[key], name))
        else:
            seen[key] = name
    return out


class KeyEdit(QKeySequenceEdit):
    """A key edit that takes Tab and Backtab as keys instead of moving the focus (or ending the edit)."""

    def __init__(self, sequence: QKeySequence) -> None:
        super().__init__(sequence)
        self.setFinishingKeyCombinations([])
        self.setMaximumSequenceLength(1)

    def event(self, event):  # noqa: D102
        if event.type() == event.Type.KeyPress and event.key() in (Qt.Key.Key_Tab, Qt.Key.Key_Backtab):
            self.keyPressEvent(event)
            return True
        return super().event(event)


class ShortcutDialog(QDialog):
    """Edit every shortcut; see the module docstring."""

    def __init__(self, settings, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("ContactLab shortcuts")
        self._settings = settings
        self.edits: dict[str, QKeySequenceEdit] = {}
        form = QFormLayout()
        for spec in ACTIONS:
            edit = KeyEdit(QKeySequence(settings.shortcut(spec.name, spec.key)))
            self.edits[spec.name] = edit
            form.addRow(spec.text.replace("&", ""), edit)
        holder = QWidget()
        holder.setLayout(form)
        scroll = QScrollArea()
        scroll.setWidget(holder)
        scroll.setWidgetResizable(True)
        self.error = QLabel("")
        self.error.setStyleSheet("color: rgb(220, 60, 60);")
        self.error.setWordWrap(True)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel)
        reset = QPushButton("Reset to defaults")
        buttons.addButton(reset, QDialogButtonBox.ButtonRole.ResetRole)
        reset.clicked.connect(self.reset)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        layout = QVBoxLayout(self)
        layout.addWidget(scroll, 1)
        layout.addWidget(self.error)
        layout.addWidget(buttons)
        self.resize(460, 640)

    def keys(self) -> dict[str, str]:
        return {name: edit.keySequence().toString() for name, edit in self.edits.items()}

    def reset(self) -> None:
        """Put every edit back to the table's default key (written on OK)."""
        for spec in ACTIONS:
            self.edits[spec.name].setKeySequence(QKeySequence(spec.key))
        self.error.setText("")

    def accept(self) -> None:
        found = clashes(self.keys())
        if found:
            key, first, second = found[0]
            self.error.setText(f"{key} is already the key of \u201c{label_of(first)}\u201d; "
                               f"choose another for \u201c{label_of(second)}\u201d")
            self.edits[second].setFocus()
            return
        for name, key in self.keys().items():
            self._settings.set_shortcut(name, key)
        self._settings.sync()
        super().accept()


def keys_html(actions: dict) -> str:
    """The cheat sheet: every action of each menu with its current key."""
    rows = []
    for menu, title in MENUS.items():
        specs = [s for s in ACTIONS if s.menu == menu]
        if not specs:
            continue
        rows.append(f"<tr><td colspan=2><b>{title.replace('&', '')}</b></td></tr>")
        for spec in specs:
            key = actions[spec.name].shortcut().toString(QKeySequence.SequenceFormat.NativeText) if spec.name in actions else ""
            rows.append(f"<tr><td>{spec.text.replace('&', '')}</td><td><code>{key or '-'}</code></td></tr>")
    picks = ("<p>Picks: click a body in view A, then in view B (a correspondence); Ctrl+click a mark to edit "
             "it. Click two persons' boxes in the image to make them a pair. Shift+Tab leaves the description.</p>")
    return f"<table cellspacing=4>{''.join(rows)}</table>{picks}"


class KeysDialog(QDialog):
    """Help > Keys: the cheat sheet of :func:`keys_html`."""

    def __init__(self, actions: dict, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("ContactLab keys")
        self.text = QTextBrowser()
        self.text.setHtml(keys_html(actions))
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Close)
        buttons.rejected.connect(self.reject)
        layout = QVBoxLayout(self)
        layout.addWidget(self.text, 1)
        layout.addWidget(buttons)
        self.resize(440, 620)
