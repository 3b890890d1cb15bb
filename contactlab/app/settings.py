"""The one owner of saved settings (QSettings): per-project state, window, shortcuts, reviewer.

Everything the app remembers goes through :class:`AppSettings`:
``projects/<key>/{item,pair,level,mode,preset,region_map}`` and ``projects/<key>/camera/<view>``
(the exact camera of each 3D view) per project folder, ``window/geometry``, ``window/state``
(the dock layout), ``shortcuts/<action>``, ``review/reviewer``, ``team/annotator`` (Edit > Annotator
name...) and ``recent/project``.

The per-project view state (:meth:`AppSettings.set_state`, written on every item or pair switch) is held
in memory and written to disk at most every :data:`STATE_SYNC_MS` and when the window closes (a write
to disk takes about 16 ms); a crash loses at most that last moment of view state. Everything else (the
annotator's name, shortcuts, the window's layout) is written at once.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from PySide6.QtCore import QCoreApplication, QSettings, QTimer

STATE_SYNC_MS = 1000  # the view state reaches the disk at most this long after it changed
_REMOVED = object()  # a pending removal

def project_key(folder) -> str:
    from contactlab.io.store.postgres import is_url

    where = str(folder) if is_url(str(folder)) else str(Path(folder).resolve())
    return "projects/" + hashlib.sha1(where.encode()).hexdigest()[:16]


class AppSettings:
    """See the module docstring; ``qsettings`` is the QSettings underneath."""

    def __init__(self, qsettings: QSettings | None = None, project_folder=None) -> None:
        self.qsettings = qsettings if qsettings is not None else QSettings("ContactLab", "ContactLab")
        self.prefix = project_key(project_folder) if project_folder is not None else None
        self._pending: dict[str, object] = {}  # view state not yet handed to QSettings
        self._timer: QTimer | None = None

    # -- per project -------------------------------------------------------------
    def state(self, key: str, default=None):
        value = self._pending.get(f"{self.prefix}/{key}")
        if value is _REMOVED:
            return default
        return value if value is not None else self.qsettings.value(f"{self.prefix}/{key}", default)

    def set_state(self, key: str, value) -> None:
        """Remember ``value`` (None: forget it); written to disk within :data:`STATE_SYNC_MS`, see
        :meth:`sync`. (QSettings itself writes the file at the next event-loop turn after any change,
        so changes are kept here until then.)"""
        self._pending[f"{self.prefix}/{key}"] = _REMOVED if value is None else value
        app = QCoreApplication.instance()
        if app is None:
            self.sync()
            return
        if self._timer is None:
            self._timer = QTimer(singleShot=True, interval=STATE_SYNC_MS)
            self._timer.timeout.connect(self.sync)
            app.aboutToQuit.connect(self.sync)
        if not self._timer.isActive():
            self._timer.start()

    def camera(self, view: str) -> list[float] | None:
        text = self.state(f"camera/{view}")
        try:
            return [float(v) for v in str(text).split(",")] if text else None
        except ValueError:
            return None

    def set_camera(self, view: str, state) -> None:
        self.set_state(f"camera/{view}", ",".join(f"{v:.9g}" for v in state))

    # -- application-wide ----------------------------------------------------------
    def geometry(self):
        return self.qsettings.value("window/geometry")

    def set_geometry(self, geometry) -> None:
        self.qsettings.setValue("window/geometry", geometry)
        self.sync()

    def window_state(self):
        """The dock layout as ``QMainWindow.saveState`` wrote it, or None."""
        return self.qsettings.value("window/state")

    def set_window_state(self, state) -> None:
        self.qsettings.setValue("window/state", state)
        self.sync()

    def shortcut(self, action: str, default: str) -> str:
        return str(self.qsettings.value(f"shortcuts/{action}", default))

    def set_shortcut(self, action: str, key: str) -> None:
        self.qsettings.setValue(f"shortcuts/{action}", key)

    def reset_shortcuts(self) -> None:
        self.qsettings.remove("shortcuts")
        self.sync()

    def sync(self) -> None:
        """Write everything to disk now (the pending view state too)."""
        pending, self._pending = self._pending, {}
        for key, value in pending.items():
            if value is _REMOVED:
                self.qsettings.remove(key)
            else:
                self.qsettings.setValue(key, value)
        if self._timer is not None:
            self._timer.stop()
        self.qsettings.sync()

    def reviewer(self, annotator: str | None = None) -> str:
        """The reviewer's saved name, else ``annotator`` (the window's user), else :meth:`annotator`."""
        name = self.qsettings.value("review/reviewer", "")
        if name:
            return str(name)
        return annotator or self.annotator()

    def annotator(self, given: str | None = None) -> str:
        """Who the window's edits are attributed to: ``given`` (``--user``), else ``CONTACTLAB_USER``, else the name
        saved by Edit > Annotator name..., else the login name."""
        from contactlab.io.store.project import default_actor

        if given:
            return given
        saved = self.qsettings.value("team/annotator", "")
        return str(saved) if saved and not os.environ.get("CONTACTLAB_USER") else default_actor()

    def set_annotator(self, name: str) -> None:
        self.qsettings.setValue("team/annotator", name)
        self.sync()

    def recent_project(self) -> Path | str | None:
        """The last project opened: a folder that still exists, or a server URL."""
        from contactlab.io.store.postgres import is_url

        last = self.qsettings.value("recent/project")
        if last and is_url(str(last)):
            return str(last)
        return Path(str(last)) if last and Path(str(last)).is_dir() else None

    def set_recent_project(self, folder) -> None:
        from contactlab.io.store.postgres import is_url

        self.qsettings.setValue("recent/project", str(folder) if is_url(str(folder)) else str(Path(folder).resolve()))
