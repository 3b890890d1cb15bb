"""A running fit's steps are drawn on the bodies' proxy; the result on the full bodies.

The proxy's parent faces (which full face colours each proxy face) are
checked without Qt; the window test follows a short fit of one synthetic
scene: during the fit the scene shows the proxy posed as the newest step (the
full bodies hidden, ``body_vertices`` giving the step's full vertices), after
it the full bodies posed as the candidate and the proxy hidden.
"""

from __future__ import annotations

import numpy as np
import pytest

from fit_scene import short_config

from tests.test_app_window import open_window

FIT_TIMEOUT_MS = 120_000
CAMERA_TO_VIEW = np.array([1.0, -1.0, -1.0])


def test_parent_faces_touch_their_proxy_face(anny):
    from contactlab.body.proxy import load_proxy

    proxy = load_proxy(anny)
    faces = np.asarray(anny.faces)
    parents = proxy.parent_faces(faces)
    assert parents.shape == (proxy.num_faces,) and parents.min() >= 0 and parents.max() < len(faces)
    corner = proxy.vertex_index[proxy.faces[:, 0]]
    assert (faces[parents] == corner[:, None]).any(axis=1).all()


@pytest.fixture
def project(scene_project):
    """The synthetic handshake's project (conftest ``scene_project``)."""
    return scene_project


@pytest.mark.gui
def test_steps_on_the_proxy_and_the_result_on_the_full_bodies(qtbot, project, tmp_path):
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    window.fitting.live_fit.worker.config = short_config()
    view = window.scene_view
    full_actor = view._bodies[0].actor
    seen = []

    def on_step(_iteration) -> None:
        shown = window.session.shown
        seen.append((view.previewing, full_actor.GetVisibility(), view._proxies[0].actor.GetVisibility(),
                     np.allclose(view.body_vertices(0), shown[0] * CAMERA_TO_VIEW, atol=1e-5),
                     np.allclose(np.asarray(view._proxies[0].mesh.points),
                                 (shown[0] * CAMERA_TO_VIEW)[view._proxy_of[0]], atol=1e-5)))

    window.fitting.updated.connect(on_step)
    with qtbot.waitSignal(window.fitting.finished, timeout=FIT_TIMEOUT_MS) as done:
        window.actions["refit"].trigger()
    candidate = done.args[0]
    assert seen and all(step == (True, False, True, True, True) for step in seen)
    assert not view.previewing and full_actor.GetVisibility() and not view._proxies[0].actor.GetVisibility()
    assert view._bodies[0].actor is full_actor
    np.testing.assert_allclose(np.asarray(view._meshes[0].points), candidate.vertices[0] * CAMERA_TO_VIEW,
                               atol=1e-4)
    np.testing.assert_allclose(view.body_vertices(1), candidate.vertices[1] * CAMERA_TO_VIEW, atol=1e-4)


@pytest.mark.gui
def test_warming_makes_the_proxy_bodies_before_the_first_fit(qtbot, project, tmp_path):
    """Warmed (as Live on or a user's window does), the scene has the proxy bodies, hidden, and the
    fit's steps are drawn on those very bodies."""
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    window.fitting.live_fit.worker.config = short_config()
    view = window.scene_view
    assert view._proxies == [None, None]
    window.live.warm()
    made = list(view._proxies)
    assert all(proxy is not None and not proxy.actor.GetVisibility() for proxy in made)
    assert not view.previewing and view._bodies[0].actor.GetVisibility()
    drawn_on = []
    window.fitting.updated.connect(lambda _i: drawn_on.append((view._proxies[0], view._proxies[0].actor.GetVisibility())))
    with qtbot.waitSignal(window.fitting.finished, timeout=FIT_TIMEOUT_MS):
        window.actions["refit"].trigger()
    assert drawn_on and all(proxy is made[0] and visible for proxy, visible in drawn_on)
    assert view._proxies == made and not made[0].actor.GetVisibility()
