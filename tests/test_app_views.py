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


def _pixel(view, face: int) -> np.ndarray:
    view.render()
    image = view.plotter.screenshot(return_img=True)
    pos = view.widget_position_of_face(face)
    ratio = view.plotter.devicePixelRatioF()
    return image[round(pos.y() * ratio), round(pos.x() * ratio)].astype(int)


def test_a_few_recoloured_faces_are_drawn_as_a_patch_over_the_body(pick_view, anny):
    """Marks recolour few faces: drawn by a small patch mesh (the body's own colours, a large upload,
    stay); many recoloured faces rewrite the body's colours. Both show the same picture."""
    face = _front_facing_face(pick_view, anny)
    body = pick_view._body
    grey = _pixel(pick_view, face)
    colors = pick_view.face_colors.copy()
    colors[face] = (255, 0, 0)
    pick_view.set_face_colors(colors)
    assert body.patch.GetNumberOfCells() == 1 and tuple(body.mesh.cell_data["face_colors"][face]) == (180, 180, 180)
    red = _pixel(pick_view, face)
    assert red[0] > grey[0] + 30 and red[1] < grey[1] - 60  # the patch is seen in front of the body
    colors[:] = (0, 0, 255)  # every face: the body itself is recoloured
    pick_view.set_face_colors(colors)
    assert body.patch.GetNumberOfCells() == 0 and tuple(body.mesh.cell_data["face_colors"][face]) == (0, 0, 255)
    blue = _pixel(pick_view, face)
    assert blue[2] > blue[0] + 60
    colors[face] = (255, 0, 0)  # and a few faces again over that
    pick_view.set_face_colors(colors)
    assert body.patch.GetNumberOfCells() == 1
    assert tuple(_pixel(pick_view, face)) == tuple(red)


def test_a_body_drawn_as_its_display_mesh_picks_the_full_mesh_and_shows_a_mark(qtbot, pick_view, anny):
    """The lighter display mesh is what is drawn; clicks still give the full mesh's faces, and a mark
    (a pick's patch) shows on it in its colour."""
    from PySide6.QtCore import Qt

    from contactlab.app.drawing import BodyPainter
    from contactlab.app.views.mesh_view import display_mesh

    display = display_mesh(anny.neutral_vertices(), anny.faces)
    assert len(display.faces) < len(anny.faces) / 2
    colors = np.full((len(anny.faces), 3), 180, dtype=np.uint8)
    pick_view.set_body(anny.neutral_vertices(), anny.faces, np.arange(len(anny.faces)) % 75, colors, display)
    assert pick_view._body.drawn.n_cells == len(display.faces)
    face = _front_facing_face(pick_view, anny)
    pos = pick_view.widget_position_of_face(face)
    with qtbot.waitSignal(pick_view.picked, timeout=2000) as blocker:
        qtbot.mouseClick(pick_view.plotter, Qt.MouseButton.LeftButton, pos=pos)
    assert blocker.args[0] == face and blocker.args[1] in anny.faces[face]
    grey = _pixel(pick_view, face)
    painter = BodyPainter(type("Scheme", (), {"face_region": np.arange(len(anny.faces)) % 75})(),
                          anny.neutral_vertices(), anny.faces)
    colors[painter.patch(face, 0)] = (255, 0, 0)  # a facet's mark, as a pick paints it
    pick_view.set_face_colors(colors)
    red = _pixel(pick_view, face)
    assert red[0] > grey[0] + 30 and red[1] < grey[1] - 60
    assert tuple(pick_view.face_colors[face]) == (255, 0, 0)


def test_markers_on_the_far_side_are_hidden(pick_view, anny):
    face = _front_facing_face(pick_view, anny)
    vertices = anny.neutral_vertices()
    centre = vertices[anny.faces[face]].mean(axis=0)
    pick_view.set_markers(np.array([centre, centre]), np.array([[0, 0, 1.0], [0, 0, -1.0]]), ["1", "2"],
                          [(230, 25, 75)] * 2, [(255, 255, 255)] * 2)
    pick_view.set_camera_preset("front")
    assert pick_view.markers.shown == ["1"]
    pick_view.set_camera_preset("back")
    assert pick_view.markers.shown == ["2"]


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


def test_image_view_redraws_only_the_persons_whose_look_changed(qtbot):
    from contactlab.app.views import ImageView, PersonOverlay

    view = ImageView()
    qtbot.addWidget(view)
    view.set_image(np.zeros((200, 400, 3), dtype=np.uint8))
    keypoints = np.array([[20.0 + 5 * j, 30.0 + 4 * j, 0.9] for j in range(17)])
    boxes = [(10, 10, 120, 190), (140, 10, 250, 190), (270, 10, 390, 190)]

    def persons(roles):
        return [PersonOverlay(box, keypoints + [130 * k, 0, 0], "coco17", color, role, k, dimmed=not role)
                for k, (box, role, color) in enumerate(zip(boxes, roles, ((255, 0, 0), (0, 0, 255), (200, 200, 200))))]

    view.set_persons(persons(["A", "B", ""]))
    before = [list(view._items_of[k]) for k in range(3)]
    count = len(view._person_items)
    view.set_persons(persons(["", "A", "B"]))  # another pair of the same persons
    assert not any(item in view._person_items for item in before[0])  # person 0 was redrawn (now dimmed)
    assert len(view._person_items) == count and len(view.scene().items()) > 0
    assert view._rects[0].opacity() < 1 and view._rects[2].opacity() == 1
    assert view._rects[2].pen().widthF() > view._rects[0].pen().widthF()  # B is bold now, #0 faint
    unchanged = persons(["", "A", "B"])
    kept = [list(view._items_of[k]) for k in range(3)]
    view.set_persons(unchanged)
    assert [list(view._items_of[k]) for k in range(3)] == kept  # nothing changed: nothing redrawn
    view._points[1][0, 0] += 5  # a drag not stored (refused): the stored persons again redraw it
    view.set_persons(persons(["", "A", "B"]))
    assert view._points[1][0, 0] == keypoints[0, 0] + 130
    kept = [list(view._items_of[k]) for k in range(3)]
    moved = persons(["", "A", "B"])
    moved[1].keypoints[0, 0] += 3  # another frame or an edit: everything drawn anew
    view.set_persons(moved)
    assert all(item not in view._person_items for item in kept[2])
    assert view._points[1][0, 0] == moved[1].keypoints[0, 0]


def test_an_overlay_shown_again_reuses_its_pixmap_and_shows_its_pixels(qtbot):
    from contactlab.app.views import ImageView

    view = ImageView()
    qtbot.addWidget(view)
    view.set_image(np.zeros((20, 30, 3), dtype=np.uint8))
    orange, blue = np.zeros((20, 30, 4), dtype=np.uint8), np.zeros((20, 30, 4), dtype=np.uint8)
    orange[5:10, 5:10] = (255, 120, 60, 255)
    blue[5:10, 5:10] = (70, 170, 255, 255)
    view.set_overlay(orange)
    first = view._overlay_item.pixmap().cacheKey()
    view.set_overlay(blue)  # a swap, then its undo
    assert view._overlay_item.pixmap().toImage().pixelColor(7, 7).blue() == 255
    view.set_overlay(orange)
    assert view._overlay_item.pixmap().cacheKey() == first
    assert view._overlay_item.pixmap().toImage().pixelColor(7, 7).red() == 255
    view.set_overlay(None)
    assert view._overlay_item is None
