"""The view state waits in memory for a moment (AppSettings.set_state), then reaches the disk; a closing
window writes it at once."""

from __future__ import annotations


def _on_disk(path, key):
    from PySide6.QtCore import QSettings

    return QSettings(str(path), QSettings.Format.IniFormat).value(key)


def test_view_state_is_read_back_at_once_and_written_within_the_sync_delay(qtbot, tmp_path):
    from PySide6.QtCore import QSettings

    from contactlab.app.settings import STATE_SYNC_MS, AppSettings

    path = tmp_path / "settings.ini"
    settings = AppSettings(QSettings(str(path), QSettings.Format.IniFormat), tmp_path)
    settings.set_state("item", 7)
    settings.set_state("pair", 3)
    settings.set_state("pair", None)  # forgotten
    assert settings.state("item") == 7 and settings.state("pair", "none") == "none"
    qtbot.wait(50)  # an event-loop turn: QSettings alone would have written the file now
    assert _on_disk(path, f"{settings.prefix}/item") is None
    qtbot.waitUntil(lambda: _on_disk(path, f"{settings.prefix}/item") in (7, "7"), timeout=STATE_SYNC_MS * 5)
    assert _on_disk(path, f"{settings.prefix}/pair") is None


def test_sync_writes_the_pending_state_now(qtbot, tmp_path):
    from PySide6.QtCore import QSettings

    from contactlab.app.settings import AppSettings

    path = tmp_path / "settings.ini"
    settings = AppSettings(QSettings(str(path), QSettings.Format.IniFormat), tmp_path)
    settings.set_state("level", "17")
    settings.sync()  # what closing the window does
    assert _on_disk(path, f"{settings.prefix}/level") == "17"
