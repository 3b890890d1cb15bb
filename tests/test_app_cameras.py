"""Each 3D view's own reset and preset menu, and the exact cameras restored on reopening."""

from __future__ import annotations

import numpy as np
import pytest

from tests.test_app_window import SHOWN_TIMEOUT_MS, open_window, project  # noqa: F401  (fixture)

pytestmark = pytest.mark.gui


def turned(view, degrees: float = 35.0) -> list[float]:
    """Rotate ``view``'s camera about its focal point and zoom in; returns the new state."""
    camera = view.plotter.renderer.GetActiveCamera()
    camera.Azimuth(degrees)
    camera.Elevation(degrees / 2)
    camera.Dolly(1.4)
    view.render()
    return view.camera_state()


def reopen(qtbot, project, settings_path):  # noqa: F811
    """The window as a new launch shows it (no preset applied afterwards)."""
    from PySide6.QtCore import QSettings

    from contactlab.app.main_window import MainWindow

    window = MainWindow(project, QSettings(str(settings_path), QSettings.Format.IniFormat), quiet=True)
    qtbot.addWidget(window, before_close_func=lambda w: w.close_views())
    with qtbot.waitSignal(window.item_shown, timeout=SHOWN_TIMEOUT_MS):
        window.show()
    qtbot.waitExposed(window)
    return window


def test_per_view_reset_and_preset(qtbot, project, tmp_path):  # noqa: F811
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    framed = {name: view.camera_state() for name, view in window.cameras.views.items()}
    moved = {name: turned(view) for name, view in window.cameras.views.items()}
    window.pick_b.reset_button.click()
    np.testing.assert_allclose(window.pick_b.camera_state(), framed["pick_b"], atol=1e-6)
    np.testing.assert_allclose(window.pick_a.camera_state(), moved["pick_a"], atol=1e-6)  # the others stay
    np.testing.assert_allclose(window.scene_view.camera_state(), moved["scene"], atol=1e-6)
    back = next(a for a in window.pick_a.view_button.menu().actions() if a.text() == "from the back")
    back.trigger()
    assert window.pick_a.preset == "back" and window.pick_b.preset == "front"
    assert window.pick_a.camera_state()[2] < window.pick_a.camera_state()[5]  # camera behind the body (-z)
    window.set_camera_preset("left")  # the toolbar: every view
    assert {view.preset for view in window.cameras.views.values()} == {"left"}
    window.reset_views()
    for name, view in window.cameras.views.items():
        assert view.camera_state()[0] > view.camera_state()[3]  # looking from +x


def test_cameras_restored_on_reopening(qtbot, project, tmp_path):  # noqa: F811
    settings = tmp_path / "settings.ini"
    window = open_window(qtbot, project, settings)
    moved = {name: turned(view, 20.0 + 10 * k) for k, (name, view) in enumerate(window.cameras.views.items())}
    window.close()  # saves the cameras
    again = reopen(qtbot, project, settings)
    for name, view in again.cameras.views.items():
        np.testing.assert_allclose(view.camera_state(), moved[name], rtol=1e-6, atol=1e-6)


def test_a_saved_camera_that_misses_the_bodies_is_not_restored(qtbot, project, tmp_path):  # noqa: F811
    settings = tmp_path / "settings.ini"
    window = open_window(qtbot, project, settings)
    framing = {name: view.camera_state() for name, view in window.cameras.views.items()}
    scene = window.cameras.views["scene"]
    camera = scene.plotter.renderer.GetActiveCamera()
    away = np.asarray(camera.GetPosition()) - np.asarray(camera.GetFocalPoint())
    side = np.cross(away, camera.GetViewUp())
    camera.SetFocalPoint(*(np.asarray(camera.GetFocalPoint()) + 3 * side))  # looks 3 distances to the side
    scene.render()
    assert not scene.sees_what_it_draws()
    window.close()  # saves the cameras: the scene's misses the bodies (as when a project is made again)
    again = reopen(qtbot, project, settings)
    view = again.cameras.views["scene"]
    assert view.sees_what_it_draws()
    np.testing.assert_allclose(view.camera_state(), framing["scene"], rtol=1e-6, atol=1e-6)
