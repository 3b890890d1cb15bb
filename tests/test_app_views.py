"""The app's 3D and image views: picking at a screen position, highlights, boxes."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.gui


@pytest.fixture
def pick_view(qtbot, anny):
    from contactlab.app.views import PickView

    view = PickView()
    qtbot.addWidget(view, before_close_func=lambda w: w.close_plotter())
    view.resize(400, 600)
    view.show()
    qtbot.waitExposed(view)
    face_region = np.arange(len(anny.faces)) % 75
    colors = np.full((len(anny.faces), 3), 180, dtype=np.uint8)
    view.set_body(anny.neutral_vertices(), anny.faces, face_region, colors)
    return view


def _front_facing_face(view, anny) -> int:
    """A face on the chest, facing the front camera, that the picker can see."""
    vertices = anny.neutral_vertices()
    centers = vertices[anny.faces].mean(axis=1)
    normals = np.cross(vertices[anny.faces[:, 1]] - vertices[anny.faces[:, 0]],
                       vertices[anny.faces[:, 2]] - vertices[anny.faces[:, 0]])
    candidates = np.flatnonzero((np.abs(centers[:, 0]) < 0.05) & (centers[:, 1] > 0.2) & (centers[:, 1] < 0.35)
                                & (normals[:, 2] > 0))
    return int(candidates[np.argmax(centers[candidates, 2])])


def test_click_on_face_emits_that_face(qtbot, pick_view, anny):
    from PySide6.QtCore import Qt

    face = _front_facing_face(pick_view, anny)
    pos = pick_view.widget_position_of_face(face)
    with qtbot.waitSignal(pick_view.picked, timeout=2000) as blocker:
        qtbot.mouseClick(pick_view.plotter, Qt.MouseButton.LeftButton, pos=pos)
    picked_face, vertex, region = blocker.args
    assert picked_face == face
    assert vertex in anny.faces[face]
    assert region == face % 75


def test_click_beside_the_body_emits_nothing(qtbot, pick_view):
    from PySide6.QtCore import QPoint, Qt

    with qtbot.assertNotEmitted(pick_view.picked):
        qtbot.mouseClick(pick_view.plotter, Qt.MouseButton.LeftButton, pos=QPoint(3, 3))


def test_face_colors_update_in_place(pick_view):
    before = pick_view.face_colors
    colors = before.copy()
    colors[:10] = (255, 0, 0)
    pick_view.set_face_colors(colors)
    assert np.shares_memory(before, pick_view.face_colors)
    assert tuple(pick_view.face_colors[5]) == (255, 0, 0)


def test_image_view_box_click_selects_person(qtbot):
    from PySide6.QtCore import Qt

    from contactlab.app.views import ImageView, PersonOverlay

    view = ImageView()
    qtbot.addWidget(view)
    view.resize(500, 400)
    view.show()
    qtbot.waitExposed(view)
    view.set_image(np.zeros((200, 300, 3), dtype=np.uint8))
    view.set_persons([
        PersonOverlay((10, 10, 140, 190), None, "coco17", (255, 0, 0), "A"),
        PersonOverlay((160, 10, 290, 190), None, "coco17", (0, 0, 255)),
    ])
    with qtbot.waitSignal(view.person_clicked, timeout=1000) as blocker:
        qtbot.mouseClick(view.viewport(), Qt.MouseButton.LeftButton, pos=view.scene_to_widget(220, 100))
    assert blocker.args == [1]
