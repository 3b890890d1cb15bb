"""The exact camera of each 3D view, kept in QSettings per project.

A view's camera (position, focal point, view-up, view angle) is saved when an
interaction with it ends and when the window closes, under
``<project key>/camera/<view name>``; reopening the project puts each camera
back exactly (the window calls :meth:`CameraMemory.restore` once the view
shows its bodies).
"""

from __future__ import annotations

from PySide6.QtCore import QSettings

from contactlab.app.views import MeshView


class CameraMemory:
    """Saves and restores the cameras of named views (see the module docstring)."""

    def __init__(self, settings: QSettings, prefix: str, views: dict[str, MeshView]) -> None:
        self.settings, self.prefix, self.views = settings, prefix, views
        for name, view in views.items():
            view.plotter.iren.add_observer("EndInteractionEvent", lambda *_args, n=name: self.save(n))

    def _key(self, name: str) -> str:
        return f"{self.prefix}/camera/{name}"

    def save(self, name: str) -> None:
        self.settings.setValue(self._key(name), ",".join(f"{v:.9g}" for v in self.views[name].camera_state()))
        self.settings.sync()

    def save_all(self) -> None:
        """Save every view whose renderer is still open."""
        for name, view in self.views.items():
            if not getattr(view.plotter, "_closed", False):
                self.save(name)

    def restore(self, *names: str) -> list[str]:
        """Put back the saved cameras of ``names``; returns the views restored."""
        restored = []
        for name in names:
            text = self.settings.value(self._key(name))
            try:
                state = [float(v) for v in str(text).split(",")] if text else None
            except ValueError:
                state = None
            if state is not None and self.views[name].set_camera_state(state):
                restored.append(name)
        return restored
