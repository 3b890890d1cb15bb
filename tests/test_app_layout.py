"""The window's layout and marks: fits a 1280x720 screen, dock panels closed, moved, saved and reset,
numbered markers and the correspondences table agree, the calm colouring and the full region map."""

from __future__ import annotations

import numpy as np
import pytest

from tests.test_app_window import click_face, open_window, project, visible_belly_face, visible_chest_face  # noqa: F401

pytestmark = pytest.mark.gui


@pytest.fixture
def window(qtbot, project, tmp_path):  # noqa: F811
    return open_window(qtbot, project, tmp_path / "settings.ini")


def test_the_window_fits_a_1280x720_screen(qtbot, window):
    hint = window.minimumSizeHint()
    assert hint.width() <= 1280 and hint.height() <= 720
    window.resize(1280, 720)
    qtbot.waitUntil(lambda: window.size().toTuple() == (1280, 720), timeout=3000)
    for name in ("items", "correspondences", "description", "fit"):  # every panel still on screen
        dock = window.docks[name]
        assert dock.isVisible() and dock.height() >= dock.minimumSizeHint().height()
        assert window.rect().contains(dock.geometry())


def test_docks_close_move_and_come_back_as_saved(qtbot, project, tmp_path):  # noqa: F811
    from PySide6.QtCore import Qt

    settings = tmp_path / "settings.ini"
    first = open_window(qtbot, project, settings)
    first.docks["correspondences"].close()  # its title bar's x
    assert not first.actions["show_correspondences"].isChecked()
    first.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, first.docks["items"])  # moved to the right
    first.close()

    again = open_window(qtbot, project, settings)
    assert again.docks["correspondences"].isHidden() and not again.actions["show_correspondences"].isChecked()
    assert again.dockWidgetArea(again.docks["items"]) == Qt.DockWidgetArea.RightDockWidgetArea
    assert again.docks["review"].isHidden()  # only review mode shows it
    again.actions["show_correspondences"].trigger()  # View > Correspondences panel
    assert again.docks["correspondences"].isVisible()

    again.docks["fit"].close()
    again.actions["reset_layout"].trigger()
    assert all(again.docks[name].isVisible() for name in ("items", "persons", "correspondences", "description", "fit"))
    assert again.dockWidgetArea(again.docks["items"]) == Qt.DockWidgetArea.LeftDockWidgetArea
    assert again.actions["show_fit"].isChecked()


def test_review_mode_takes_the_panels_and_gives_them_back(qtbot, window):
    window.docks["persons"].close()
    window.reviewing.set_active(True)
    assert window.docks["review"].isVisible() and window.docks["fit"].isHidden()
    assert window.docks["description"].isHidden()
    window.reviewing.set_active(False)
    assert window.docks["review"].isHidden() and window.docks["fit"].isVisible()
    assert window.docks["description"].isVisible() and window.docks["persons"].isHidden()  # as the annotator left it


def _two_correspondences(qtbot, window, anny):
    neutral = anny.neutral_vertices()
    chest, belly = visible_chest_face(neutral, anny.faces), visible_belly_face(neutral, anny.faces)
    for face_a, face_b in ((chest, belly), (belly, chest)):
        click_face(qtbot, window.pick_a, face_a)
        click_face(qtbot, window.pick_b, face_b)
    return chest, belly


def test_markers_and_table_rows_carry_the_same_numbers(qtbot, window, anny):
    from PySide6.QtCore import Qt

    from contactlab.app.drawing import correspondence_color

    _chest, belly = _two_correspondences(qtbot, window, anny)
    table = window.corr_panel.table
    assert [table.item(row, 0).text() for row in range(table.rowCount())] == ["1", "2"]
    assert table.item(1, 0).background().color().getRgb()[:3] == correspondence_color(1)
    names = window.scheme.names
    ann = window.controller.annotation
    assert table.item(1, 1).text() == names[ann.correspondences[1].region_a]
    window.pick_a.render()
    assert window.pick_a.markers.shown == ["1", "2"]  # both on the front, seen by the front camera
    assert sorted(window.scene_view.markers.shown) == ["1", "1", "2", "2"]  # both ends of each line
    window.set_camera_preset("back")
    assert window.pick_a.markers.shown == []  # the far side of the body: hidden
    window.set_camera_preset("front")
    view = window.pick_a  # Ctrl+click on mark 2 selects row 2
    with qtbot.waitSignal(view.ctrl_clicked, timeout=3000):
        qtbot.mouseClick(view.plotter, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.ControlModifier,
                         view.widget_position_of_face(belly))
    assert window.controller.selected == 1 and window.corr_panel.selected_row == 1
    table.selectRow(0)  # and the table selects in the views
    assert window.controller.selected == 0


def test_the_table_scrolls_to_a_new_row(qtbot, window):
    from contactlab.annotate.signature import Correspondence

    many = tuple(Correspondence(k % 75, (k * 7) % 75) for k in range(40))
    window.corr_panel.set_correspondences(many, window._region_names(), None)
    table = window.corr_panel.table
    window.corr_panel.set_correspondences(many[:1], window._region_names(), None)
    window.corr_panel.set_correspondences(many, window._region_names(), None)  # 39 rows added at once
    qtbot.waitUntil(lambda: table.rowViewportPosition(39) < table.viewport().height(), timeout=3000)
    assert table.rowViewportPosition(0) < 0  # the first rows scrolled away


def test_calm_colours_draw_the_hovered_and_annotated_regions_and_the_full_map_on_request(qtbot, window, anny):
    from contactlab.app.drawing import NEUTRAL_BODY

    colors = window.pick_a.face_colors
    assert (colors == NEUTRAL_BODY).all()  # no correspondence, nothing under the cursor
    region = int(window.scheme.face_region[visible_chest_face(anny.neutral_vertices(), anny.faces)])
    window.pick_a.hovered.emit(region)
    hovered = window.scheme.face_region == region
    assert (window.pick_a.face_colors[hovered] != NEUTRAL_BODY).any(axis=1).all()
    assert (window.pick_a.face_colors[~hovered] == NEUTRAL_BODY).all()
    assert (window.pick_b.face_colors == NEUTRAL_BODY).all()  # the other view is not hovered
    window.pick_a.hovered.emit(-1)
    assert (window.pick_a.face_colors == NEUTRAL_BODY).all()

    window.actions["region_map"].trigger()  # View > Full region map
    assert len({tuple(c) for c in window.pick_a.face_colors}) > 50
    np.testing.assert_array_equal(window.pick_a.face_colors, window.drawing.painter.base(window.level))
    assert window.settings.state("region_map") in (1, "1")
    window.actions["region_map"].trigger()
    assert (window.pick_a.face_colors == NEUTRAL_BODY).all()


def test_a_swap_relabels_the_scene_bodies_without_moving_them(qtbot, window):
    before = [window.scene_view.body_vertices(i).copy() for i in (0, 1)]
    window.actions["swap"].trigger()
    np.testing.assert_array_equal(window.scene_view.body_vertices(0), before[1])
    np.testing.assert_array_equal(window.scene_view.body_vertices(1), before[0])
    window.scene_view.set_opacity(0, 0.5)  # the A opacity slider now acts on the new A
    assert window.scene_view._bodies[0].actor.GetProperty().GetOpacity() == 0.5
    window.actions["undo"].trigger()
    np.testing.assert_array_equal(window.scene_view.body_vertices(0), before[0])
    assert window.scene_view._bodies[0].actor.GetProperty().GetOpacity() == 0.5
    assert window.scene_view._bodies[1].actor.GetProperty().GetOpacity() == 1.0
