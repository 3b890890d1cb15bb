"""Review mode: metrics of the fit before and after, heat map, reprojection
errors, and decisions stored with the reviewer and time; `open --review`."""

from __future__ import annotations

import time

import numpy as np
import pytest

from tests.test_app_fitting import project  # noqa: F401  (fixture: a project of the synthetic scene)
from tests.test_app_window import open_window

pytestmark = pytest.mark.gui

METRICS_TIMEOUT_MS = 120_000


@pytest.fixture
def window(qtbot, project, tmp_path):  # noqa: F811
    from PySide6.QtCore import QSettings

    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)
    settings.setValue("review/reviewer", "alice")
    settings.sync()
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    with qtbot.waitSignal(window.review.ready, timeout=METRICS_TIMEOUT_MS):
        window.actions["review_mode"].trigger()
    return window


def test_penetration_depths_are_zero_apart_and_positive_overlapping(anny):
    from contactlab.fit.metrics import penetration_depths
    from contactlab.body.proxy import load_proxy

    neutral = anny.neutral_vertices()
    proxy = load_proxy(anny)
    apart = np.stack([neutral, neutral + np.array([1.5, 0.0, 0.0])])
    assert not penetration_depths(apart, anny.faces, proxy).any()
    overlapping = np.stack([neutral, neutral + np.array([0.0, 0.0, 0.06])])
    depths = penetration_depths(overlapping, anny.faces, proxy)
    assert (depths[0] > 0).sum() > 50 and (depths[1] > 0).sum() > 50
    assert depths.max() < 0.08


def test_review_mode_shows_metrics_heat_map_and_errors(window, anny):
    from contactlab.app.drawing import depth_face_colors

    assert window.review.active and window.review_panel.isVisible() and not window.fit_panel.isVisible()
    assert set(window.review.views) == {"before", "after"}
    table = window.review_panel.table
    names = [table.item(r, 0).text() for r in range(table.rowCount())]
    assert "PCC@0.05 m" in names and "inside vertices" in names and "reprojection A" in names
    assert any(n.startswith("residual corr.") for n in names)
    after = window.review.views["after"]
    expected = depth_face_colors(anny.faces, after.depths[0])
    np.testing.assert_array_equal(window.scene_view._meshes[0].cell_data["face_colors"], expected)
    assert window.image_view.num_error_lines > 20
    window.review_panel.shown.setCurrentText("before")
    before = window.review.views["before"]
    assert before.label == "start from keypoints"
    np.testing.assert_allclose(window.scene_view.body_vertices(0), before.vertices[0] * [1, -1, -1], atol=1e-4)


def test_decisions_are_stored_with_reviewer_and_time(qtbot, window, project):  # noqa: F811
    pair = window.controller.pair_key
    item = window.item.item.id
    assert not window.review.decide("send_back", "")  # a comment is needed
    assert project.reviews(pair) == []
    start = time.time()
    window.review_panel.comment.setText("left hand floats")
    with qtbot.waitSignal(window.review.ready, timeout=METRICS_TIMEOUT_MS):  # the same item, still to review
        window.actions["review_send_back"].trigger()
    (review,) = project.reviews(pair)
    assert (review.status, review.comment, review.reviewer) == ("needs_changes", "left hand floats", "alice")
    assert start - 1 <= review.time <= time.time() + 1
    assert project.item(item).status == "in_progress"
    assert project.pair(pair).review_status == "needs_changes"
    window.actions["review_accept"].trigger()
    assert [r.status for r in project.reviews(pair)] == ["needs_changes", "accepted"]
    assert project.item(item).status == "reviewed"
    assert "reviewed" in window.items_panel.list.item(0).text()


def test_leaving_review_mode_restores_annotation_colours(window):
    window.actions["review_mode"].trigger()
    assert not window.review.active and window.fit_panel.isVisible()
    assert window.scene_color_override is None and window.image_view.num_error_lines == 0


def test_open_review_flag_reaches_the_window(project, tmp_path):  # noqa: F811
    import argparse

    from contactlab.cli import app as cli_app

    parser = argparse.ArgumentParser()
    cli_app.register(parser.add_subparsers())
    args = parser.parse_args(["open", str(project.folder), "--review", "--screenshot", str(tmp_path / "r.png")])
    assert args.review and args.func is cli_app.run_open
