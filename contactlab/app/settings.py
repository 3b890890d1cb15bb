"""The one owner of saved settings (QSettings): per-project state, window, shortcuts, reviewer.

Everything the app remembers goes through :class:`AppSettings`:
``projects/<key>/{item,pair,level,mode,preset,region_map}`` and ``projects/<key>/camera/<view>``
(the exact camera of each 3D view) per project folder, ``window/geometry``, ``window/state``
(the dock layout), ``shortcuts/<action>``, ``review/reviewer``, ``team/annotator`` (Edit > Annotator
name...) and ``recent/project``.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from PySide6.QtCore import QSettings


def project_key(folder) -> str:
    from contactlab.io.store.postgres import is_url

    where = str(folder) if is_url(str(folder)) else str(Path(folder).resolve())
    return "projects/" + hashlib.sha1(where.encode()).hexdigest()[:16]


class AppSettings:
    """See the module docstring; ``qsettings`` is the QSettings underneath."""

    def __init__(self, qsettings: QSettings | None = None, project_folder=None) -> None:
        self.qsettings = qsettings if qsettings is not None else QSettings("ContactLab", "ContactLab")
        self.prefix = project_key(project_folder) if project_folder is not None else None

    # -- per project -------------------------------------------------------------
    def state(self, key: str, default=None):
        return self.qsettings.value(f"{self.prefix}/{key}", default)

    def set_state(self, key: str, value) -> None:
        if value is None:
            self.qsettings.remove(f"{self.prefix}/{key}")
        else:
            self.qsettings.setValue(f"{self.prefix}/{key}", value)
        self.qsettings.sync()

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
        self.qsettings.sync()

    def window_state(self):
        """The dock layout as ``QMainWindow.saveState`` wrote it, or None."""
        return self.qsettings.value("window/state")

    def set_window_state(self, state) -> None:
        self.qsettings.setValue("window/state", state)
        self.qsettings.sync()

    def shortcut(self, action: str, default: str) -> str:
        return str(self.qsettings.value(f"shortcuts/{action}", default))

    def set_shortcut(self, action: str, key: str) -> None:
        self.qsettings.setValue(f"shortcuts/{action}", key)

    def reset_shortcuts(self) -> None:
        self.qsettings.remove("shortcuts")
        self.qsettings.sync()

    def sync(self) -> None:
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
        self.qsettings.sync()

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
