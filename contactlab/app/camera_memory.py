"""The exact camera of each 3D view, kept per project in the app's settings.

A view's camera (position, focal point, view-up, view angle) is saved when an
interaction with it ends and when the window closes
(:meth:`~contactlab.app.settings.AppSettings.set_camera`); reopening the
project puts each camera back exactly (the window calls
:meth:`CameraMemory.restore` once the view shows its bodies).
"""

from __future__ import annotations

from contactlab.app.settings import AppSettings
from contactlab.app.views import MeshView


class CameraMemory:
    """Saves and restores the cameras of named views (see the module docstring)."""

    def __init__(self, settings: AppSettings, views: dict[str, MeshView]) -> None:
        self.settings, self.views = settings, views
        for name, view in views.items():
            view.plotter.iren.add_observer("EndInteractionEvent", lambda *_args, n=name: self.save(n))

    def save(self, name: str) -> None:
        self.settings.set_camera(name, self.views[name].camera_state())

    def save_all(self) -> None:
        """Save every view whose renderer is still open."""
        for name, view in self.views.items():
            if not getattr(view.plotter, "_closed", False):
                self.save(name)

    def restore(self, *names: str) -> list[str]:
        """Put back the saved cameras of ``names``; returns the views restored. A saved camera that does
        not see the view's bodies (saved for other bodies: a project made again at the same path, with
        other fits) is not restored: the view keeps its framing."""
        restored = []
        for name in names:
            view, state = self.views[name], self.settings.camera(name)
            framing = view.camera_state()
            if state is None or not view.set_camera_state(state):
                continue
            if view.sees_what_it_draws():
                restored.append(name)
            else:
                view.set_camera_state(framing)
        return restored
