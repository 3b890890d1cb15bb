"""Live re-fitting in the window: the scene moves while the worker fits, cancel,
restart on edits, stale results dropped, keep/revert as undoable steps.

The project holds one synthetic scene (keypoints, ground-truth signature and
reference bodies); fits use a short schedule so each test takes seconds.
"""

from __future__ import annotations

import numpy as np
import pytest

from fit_scene import short_config

from tests.test_app_window import open_window

pytestmark = pytest.mark.gui

FIT_TIMEOUT_MS = 120_000


@pytest.fixture
def project(scene_project):
    """The synthetic handshake's project (conftest ``scene_project``)."""
    return scene_project


@pytest.fixture
def window(qtbot, project, tmp_path):
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    window.fitting.live_fit.worker.config = short_config()
    return window


def wait_finished(qtbot, window):
    with qtbot.waitSignal(window.fitting.finished, timeout=FIT_TIMEOUT_MS) as blocker:
        pass
    return blocker.args[0]


def test_refit_moves_the_scene_meshes_in_place(qtbot, window):
    mesh = window.scene_view._meshes[0]
    before = np.array(mesh.points)
    with qtbot.waitSignal(window.fitting.finished, timeout=FIT_TIMEOUT_MS) as done:
        assert window.actions["refit"].trigger() is None and window.fitting.running
    candidate = done.args[0]
    assert window.scene_view._meshes[0] is mesh  # same mesh, points written in place
    assert window.fitting.updates >= 1
    assert not np.allclose(np.asarray(mesh.points), before)
    assert window.controller.candidate is candidate
    assert candidate.iterations == 18
    assert window.fit_panel.plot.series["total"]


def test_keep_stores_the_fit_and_undo_redo(qtbot, window, project):
    pair = window.controller.pair_key
    with qtbot.waitSignal(window.fitting.finished, timeout=FIT_TIMEOUT_MS):
        window.fitting.refit()
    candidate = window.controller.candidate
    window.actions["keep_fit"].trigger()
    (fit,) = project.fits(pair, "fit")
    assert fit.accepted and fit.metrics["iterations"] == 18
    assert "inside_vertices" in fit.metrics["interpenetration"]
    assert window.controller.candidate is None
    shown = np.asarray(window.scene_view.body_vertices(0))
    np.testing.assert_allclose(shown, candidate.vertices[0] * np.array([1.0, -1.0, -1.0]), atol=1e-4)
    window.actions["undo"].trigger()
    assert project.fits(pair, "fit") == []
    assert window.controller.candidate is candidate
    assert "Keep or Revert" in window.fit_panel.status.text() and window.fit_panel.keep.isEnabled()
    window.actions["redo"].trigger()
    assert [f.id for f in project.fits(pair, "fit")] == [fit.id]
    assert f"stored fit {fit.id}" in window.fit_panel.status.text() and not window.fit_panel.keep.isEnabled()


def test_revert_drops_the_fit_and_undo_offers_it_again(qtbot, window, project):
    reference = np.array(window.scene_view.body_vertices(0))
    with qtbot.waitSignal(window.fitting.finished, timeout=FIT_TIMEOUT_MS):
        window.fitting.refit()
    candidate = window.controller.candidate
    window.actions["revert_fit"].trigger()
    assert window.controller.candidate is None
    np.testing.assert_allclose(window.scene_view.body_vertices(0), reference, atol=1e-5)
    assert project.fits(window.controller.pair_key, "fit") == []
    window.actions["undo"].trigger()
    assert window.controller.candidate is candidate


def test_cancel_stops_the_fit_and_nothing_lands(qtbot, window, project):
    window.fitting.live_fit.worker.config = short_config(400, 200)
    reference = np.array(window.scene_view.body_vertices(0))
    with qtbot.waitSignal(window.fitting.updated, timeout=FIT_TIMEOUT_MS):
        window.fitting.refit()
    with qtbot.waitSignal(window.fitting.cancelled, timeout=3000):
        window.actions["cancel_fit"].trigger()
    assert not window.fitting.running
    qtbot.wait(500)
    assert window.controller.candidate is None
    assert project.fits(window.controller.pair_key, "fit") == []
    np.testing.assert_allclose(window.scene_view.body_vertices(0), reference, atol=1e-5)


def test_edit_during_a_live_fit_restarts_it_and_the_result_matches_the_edit(qtbot, window):
    window.actions["live_fit"].trigger()
    assert window.fitting.live
    window.fitting.live_fit.worker.config = short_config(40, 10)
    c = window.controller
    with qtbot.waitSignal(window.fitting.updated, timeout=FIT_TIMEOUT_MS):
        c.delete_correspondence(0)  # an edit while Live is on starts a fit
    first = window.fitting.live_fit.generation
    with qtbot.waitSignal(window.fitting.finished, timeout=FIT_TIMEOUT_MS) as done:
        c.delete_correspondence(0)  # an edit during the fit restarts it
    assert window.fitting.live_fit.generation == first + 1
    candidate = done.args[0]
    assert candidate.generation == first + 1
    assert candidate.correspondences == c.annotation.correspondences


def test_a_stale_result_never_lands(qtbot, window):
    with qtbot.waitSignal(window.fitting.finished, timeout=FIT_TIMEOUT_MS):
        window.fitting.refit()
    old = window.controller.candidate
    window.controller.revert_fit()
    window.fitting.live_fit.worker.config = short_config(400, 200)
    with qtbot.waitSignal(window.fitting.updated, timeout=FIT_TIMEOUT_MS):
        window.fitting.refit()
    dropped = window.fitting.live_fit.dropped
    window.fitting.live_fit.worker.post_outcome("finished", old.generation, old)  # a late result of an older fit
    qtbot.wait(200)
    assert window.fitting.live_fit.dropped == dropped + 1
    assert window.controller.candidate is None and window.fitting.running
    window.fitting.cancel()


def test_keep_refuses_a_fit_of_older_correspondences(qtbot, window, project):
    with qtbot.waitSignal(window.fitting.finished, timeout=FIT_TIMEOUT_MS):
        window.fitting.refit()
    window.controller.delete_correspondence(0)  # Live is off: no new fit, the proposal is stale
    assert not window.controller.keep_fit()
    assert project.fits(window.controller.pair_key, "fit") == []


def test_suggestions_are_accepted_and_dismissed_with_one_key(qtbot, window, project):
    c = window.controller
    pair = c.pair_key
    while c.annotation.correspondences:  # the reference bodies touch where the annotation said: forget it
        c.delete_correspondence(0)
    count = window.suggestions.suggest()
    assert count >= 2 and c.pending["a"] is not None and c.pending["b"] is not None
    first, second = window.suggestions.suggestions[:2]
    dismiss, accept = window.actions["suggestion_dismiss"], window.actions["suggestion_accept"]
    assert (dismiss.shortcut().toString(), accept.shortcut().toString()) == ("N", "Y")
    dismiss.trigger()
    assert window.suggestions.current == second
    accept.trigger()
    assert project.annotation(pair).correspondences == (second.correspondence,)
    assert len(window.suggestions.suggestions) == count - 2
    assert first.correspondence not in project.annotation(pair).correspondences


def test_a_kept_fit_is_measured_at_once_and_review_mode_shows_it_from_memory(qtbot, window, project):
    from contactlab.workbench.review import review_key

    pair = window.controller.pair_key
    with qtbot.waitSignal(window.fitting.finished, timeout=FIT_TIMEOUT_MS):
        window.fitting.refit()
    window.actions["keep_fit"].trigger()
    key = review_key(project, pair, window.model.name)
    qtbot.waitUntil(lambda: key in window.reviewing._cache, timeout=FIT_TIMEOUT_MS)  # measured in the background
    (fit,) = project.fits(pair, "fit")
    assert window.reviewing._cache[key]["after"].label.startswith(f"fit {fit.id}")
    assert set(project.fit_measures([fit.id])) == {(fit.id, "fit"), (fit.id, "start")}  # kept with the project
    window.actions["review_mode"].trigger()
    assert window.reviewing.views["after"] is window.reviewing._cache[key]["after"]  # no new measurement


def test_the_loss_plot_never_continues_another_pairs_curve(qtbot):
    """Switching pairs shows the new pair's curve from its start, however long the shown one was."""
    from contactlab.app.panels.loss_plot import LossPlot

    plot = LossPlot()
    qtbot.addWidget(plot)
    first = [(i, {"total": 1.0 + i}) for i in range(5)]
    second = [(i, {"total": 10.0 + i}) for i in range(6)]
    plot.set_curve(first, key=1)
    assert plot.series["total"] == [(i, 1.0 + i) for i in range(5)]
    plot.set_curve(second, key=2)  # longer than the shown one: still not appended to it
    assert plot.series["total"] == [(i, 10.0 + i) for i in range(6)]
    plot.set_curve(first, key=1)
    assert plot.series["total"] == [(i, 1.0 + i) for i in range(5)]
    first.append((5, {"total": 6.0}))  # the running fit's next step
    plot.set_curve(first, key=1)
    assert plot.series["total"][-2:] == [(4, 5.0), (5, 6.0)] and len(plot.series["total"]) == 6
