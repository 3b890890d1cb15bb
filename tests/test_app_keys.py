"""Keys in the window: key events through Qt's shortcut machinery, the description box
(Tab leaves it, typed text written at once), the Shortcuts dialog (no clashes,
reset, Tab as a key), Help > Keys, and the actions table against the workbench's
commands.

Keys are sent with pytest-qt's ``qtbot.keyClick`` to the focused widget of the
window (real X keys would need a window manager, see ../shared/docs/stack-notes.md).
"""

from __future__ import annotations

import pytest

from tests.test_app_window import open_window, project  # noqa: F401  (fixture)

pytestmark = pytest.mark.gui


@pytest.fixture
def window(qtbot, project, tmp_path):  # noqa: F811
    from contactlab.annotate.signature import PairAnnotation

    project.add_pair(project.items()[0].id, PairAnnotation(0, 2))
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    window.activateWindow()
    window.scene_view.setFocus()
    return window


def key(qtbot, window, key, modifier=None):
    from PySide6.QtCore import Qt

    target = window.focusWidget() or window
    qtbot.keyClick(target, key, modifier or Qt.KeyboardModifier.NoModifier)


def test_every_action_is_a_workbench_command_or_the_windows_own():
    from contactlab.app.actions import ACTIONS
    from contactlab.workbench.commands import COMMANDS, VIEW_ACTIONS

    names = [spec.name for spec in ACTIONS]
    assert len(names) == len(set(names))
    assert set(names) == set(COMMANDS) | set(VIEW_ACTIONS)
    keys = [spec.key for spec in ACTIONS if spec.key]
    assert len(keys) == len(set(keys)), "two actions share a default key"


def test_pair_item_class_and_description_by_keys(qtbot, window, project):
    from PySide6.QtCore import Qt

    first, second = [i.id for i in project.items()]
    pairs = [p.id for p in project.pairs(first)]
    assert window.controller.pair_key == pairs[0]
    key(qtbot, window, Qt.Key.Key_BracketRight)
    assert window.controller.pair_key == pairs[1]
    key(qtbot, window, Qt.Key.Key_BracketLeft)
    assert window.controller.pair_key == pairs[0]
    key(qtbot, window, Qt.Key.Key_1)
    assert project.annotation(pairs[0]).contact_class == 1
    key(qtbot, window, Qt.Key.Key_D)  # into the description box
    box = window.description_panel.description
    assert window.focusWidget() is box
    qtbot.keyClicks(box, "A holds B")
    qtbot.waitUntil(lambda: project.annotation(pairs[0]).description == "A holds B", timeout=1000)
    qtbot.keyClick(box, Qt.Key.Key_Tab)  # Tab leaves the box, nothing typed
    assert window.focusWidget() is not box
    assert project.annotation(pairs[0]).description == "A holds B"
    window.scene_view.setFocus()
    key(qtbot, window, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier)  # the burst of typing undone at once
    assert project.annotation(pairs[0]).description == ""
    key(qtbot, window, Qt.Key.Key_PageDown)
    assert window.item.item.id == second
    key(qtbot, window, Qt.Key.Key_PageUp)
    key(qtbot, window, Qt.Key.Key_Return, Qt.KeyboardModifier.ControlModifier)  # submit and next
    assert project.item(first).status == "annotated" and window.item.item.id == second
    key(qtbot, window, Qt.Key.Key_2, Qt.KeyboardModifier.AltModifier)  # camera from the back
    assert {view.preset for view in window.cameras.views.values()} == {"back"}


def test_text_is_written_on_focus_change_and_before_the_pair_changes(qtbot, window, project):
    from PySide6.QtCore import Qt

    pair = window.controller.pair_key
    comment = window.description_panel.comment
    comment.setFocus()
    qtbot.keyClicks(comment, "check the left hand")
    window.scene_view.setFocus()  # focus leaves: written at once, no timer needed
    assert project.annotation(pair).comment == "check the left hand"
    window.description_panel.description.setFocus()
    qtbot.keyClicks(window.description_panel.description, "typed")
    window.session.step_pair(1)  # before the pair changes
    assert project.annotation(pair).description == "typed"
    assert Qt  # keys come from Qt's enums above


def test_text_typed_just_before_the_window_closes_is_written(qtbot, window, project):
    pair = window.controller.pair_key
    box = window.description_panel.description
    box.setFocus()
    qtbot.keyClicks(box, "A hugs B")
    window.close()  # within the 100 ms before the timer writes it
    assert project.annotation(pair).description == "A hugs B"


def test_shortcuts_dialog_refuses_clashes_and_resets(qtbot, window, tmp_path):
    from PySide6.QtCore import QSettings, Qt
    from PySide6.QtGui import QKeySequence

    from contactlab.app.dialogs.shortcuts import ShortcutDialog

    dialog = ShortcutDialog(window.settings, window)
    qtbot.addWidget(dialog)
    dialog.edits["mirror"].setKeySequence(QKeySequence("S"))  # already swap's
    dialog.accept()
    assert dialog.result() == 0 and "Swap persons A and B" in dialog.error.text() and "Mirror" in dialog.error.text()
    qtbot.keyClick(dialog.edits["mirror"], Qt.Key.Key_Tab)  # Tab is taken as a key
    assert dialog.edits["mirror"].keySequence().toString() == "Tab"
    dialog.accept()
    assert dialog.result() == 1
    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)
    assert settings.value("shortcuts/mirror") == "Tab"
    again = ShortcutDialog(window.settings, window)
    qtbot.addWidget(again)
    again.reset()
    again.accept()
    assert window.settings.shortcut("mirror", "") == "M"


def test_help_keys_lists_every_action_with_its_key(window):
    from contactlab.app.actions import ACTIONS

    dialog = window.actions["keys"].trigger() or window.keys_dialog
    text = dialog.text.toPlainText()
    for spec in ACTIONS:
        assert spec.text.replace("&", "") in text
    assert "Ctrl+Return" in text and "Alt+1" in text
    dialog.close()


def test_enter_in_the_export_dialog_exports(qtbot, window, tmp_path):
    from PySide6.QtCore import Qt

    dialog = window.open_export_dialog()
    dialog.checks["summary"].setChecked(True)
    dialog.out.setText(str(tmp_path / "out"))
    dialog.out.setFocus()
    with qtbot.waitSignal(dialog.finished_export, timeout=60_000):
        qtbot.keyClick(dialog.out, Qt.Key.Key_Return)
    assert (tmp_path / "out" / "summary.csv").is_file()
    dialog.close()
