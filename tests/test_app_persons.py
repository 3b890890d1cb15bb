"""Persons, keypoints and pairs edited with real mouse clicks on the image view's viewport: each edit
is in the store and undone by Undo; the pair in focus stands out and is framed; the persons list
holds every person (the 30-person photo of the real sample too)."""

from __future__ import annotations

import numpy as np
import pytest

from contactlab.annotate.signature import UNSET_CLASS
from tests.test_app_window import open_window, project  # noqa: F401  (fixture)

pytestmark = pytest.mark.gui
SAMPLE = "fixtures/flickrci3d-signatures-sample"


def with_keypoints(project, person_idx: int = 0):  # noqa: F811
    """Give person ``person_idx`` of the first item a 25-point skeleton inside its box."""
    item = project.items()[0]
    person = next(p for p in project.persons(item.id) if p.idx == person_idx)
    x0, y0, x1, y1 = person.box
    points = [[x0 + (x1 - x0) * (0.3 + 0.4 * (j % 2)), y0 + (y1 - y0) * (0.05 + 0.9 * j / 24), 0.9] for j in range(25)]
    project.update_person(person.id, keypoints=points, layout="body25")
    return points


def drag(qtbot, view, start, end, steps: int = 6) -> None:
    """A left-button drag on the view's viewport from ``start`` to ``end`` (viewport points)."""
    from PySide6.QtCore import QPoint, Qt

    viewport = view.viewport()
    qtbot.mousePress(viewport, Qt.MouseButton.LeftButton, pos=start)
    for k in range(1, steps + 1):
        qtbot.mouseMove(viewport, QPoint(start.x() + (end.x() - start.x()) * k // steps,
                                         start.y() + (end.y() - start.y()) * k // steps))
    qtbot.mouseRelease(viewport, Qt.MouseButton.LeftButton, pos=end)


def key(qtbot, window, key, modifier=None) -> None:
    """A key press as the annotator makes it: to the focused widget of the active window."""
    from PySide6.QtCore import Qt

    window.activateWindow()
    window.image_view.setFocus()
    qtbot.waitUntil(lambda: window.isActiveWindow(), timeout=3000)
    target = window.focusWidget() or window.image_view
    qtbot.keyClick(target, key, modifier or Qt.KeyboardModifier.NoModifier)


def click_box(qtbot, view, box) -> None:
    from PySide6.QtCore import Qt

    x0, y0, x1, y1 = box
    qtbot.mouseClick(view.viewport(), Qt.MouseButton.LeftButton, pos=view.scene_to_widget((x0 + x1) / 2, y0 + 0.3 * (y1 - y0)))


def test_create_and_delete_a_pair_with_clicks_and_undo(qtbot, project, tmp_path):  # noqa: F811
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    view, item_id = window.image_view, window.item.item.id
    view.fit_image()
    first = window.controller.pair_key
    boxes = [p.box for p in window.item.persons]
    click_box(qtbot, view, boxes[2])
    click_box(qtbot, view, boxes[0])
    pairs = project.pairs(item_id)
    assert len(pairs) == 2
    new = window.controller.pair_key
    ann = project.annotation(new)
    assert new != first and (ann.person_a, ann.person_b) == (2, 0) and ann.contact_class == UNSET_CLASS
    assert window.actions["undo"].text() == "&Undo add pair #2-#0"
    from PySide6.QtCore import Qt

    key(qtbot, window, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier)
    assert [p.id for p in project.pairs(item_id)] == [first] and window.controller.pair_key == first
    window.actions["redo"].trigger()
    assert window.controller.pair_key == new
    assert window.persons_panel.delete_pair.isEnabled()
    qtbot.mouseClick(window.persons_panel.delete_pair, Qt.MouseButton.LeftButton)
    assert [p.id for p in project.pairs(item_id)] == [first] and window.controller.pair_key == first
    assert window.persons_panel.pairs.count() == 1
    window.actions["undo"].trigger()
    assert len(project.pairs(item_id)) == 2 and window.controller.pair_key == new


def test_pair_from_the_persons_list(qtbot, project, tmp_path):  # noqa: F811
    from PySide6.QtCore import Qt

    window = open_window(qtbot, project, tmp_path / "settings.ini")
    panel, item_id = window.persons_panel, window.item.item.id
    assert panel.persons.count() == 3
    for row, modifier in ((1, Qt.KeyboardModifier.NoModifier), (2, Qt.KeyboardModifier.ControlModifier)):
        rect = panel.persons.visualItemRect(panel.persons.item(row))
        qtbot.mouseClick(panel.persons.viewport(), Qt.MouseButton.LeftButton, modifier, rect.center())
    assert panel.selected_ids() == [1, 2] and panel.pair_selected.isEnabled()
    qtbot.mouseClick(panel.pair_selected, Qt.MouseButton.LeftButton)
    ann = window.controller.annotation
    assert len(project.pairs(item_id)) == 2 and (ann.person_a, ann.person_b) == (1, 2)
    assert ann.contact_class == UNSET_CLASS


def test_draw_a_box_then_move_it_and_undo(qtbot, project, tmp_path):  # noqa: F811
    from PySide6.QtCore import QPoint

    window = open_window(qtbot, project, tmp_path / "settings.ini")
    view, item_id = window.image_view, window.item.item.id
    view.fit_image()
    window.actions["draw_box"].trigger()
    assert view.draw_mode
    start, end = view.scene_to_widget(500, 300), view.scene_to_widget(600, 460)
    drag(qtbot, view, start, end)
    assert not view.draw_mode and not window.actions["draw_box"].isChecked()  # one box per trigger
    persons = project.persons(item_id)
    assert len(persons) == 4 and persons[-1].idx == 3 and persons[-1].source == "annotator"
    drawn = view.mapToScene(start), view.mapToScene(end)
    assert np.allclose(persons[-1].box, [drawn[0].x(), drawn[0].y(), drawn[1].x(), drawn[1].y()], atol=0.01)
    assert window.persons_panel.persons.count() == 4
    # click it (selected: handles drawn), then drag its centre square 40 px right
    click_box(qtbot, view, persons[-1].box)
    assert window.session.selected_person == 3
    x0, y0, x1, y1 = persons[-1].box
    centre = view.scene_to_widget((x0 + x1) / 2, (y0 + y1) / 2)
    drag(qtbot, view, centre, QPoint(centre.x() + 40, centre.y()))
    moved = project.persons(item_id)[-1].box
    shift = view.mapToScene(QPoint(centre.x() + 40, centre.y())).x() - view.mapToScene(centre).x()
    assert np.allclose(moved, [x0 + shift, y0, x1 + shift, y1], atol=0.01)
    assert window.actions["undo"].text() == "&Undo move box of #3"
    window.actions["undo"].trigger()
    assert np.allclose(project.persons(item_id)[-1].box, [x0, y0, x1, y1])
    window.actions["undo"].trigger()
    assert len(project.persons(item_id)) == 3 and window.persons_panel.persons.count() == 3


def test_drag_a_keypoint_and_mark_one_not_visible(qtbot, project, tmp_path):  # noqa: F811
    from PySide6.QtCore import QPoint, Qt

    points = with_keypoints(project)
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    view, item_id = window.image_view, window.item.item.id
    joint = 12
    start = view.scene_to_widget(*points[joint][:2])
    assert view.keypoint_at(start) == (0, joint)
    end = QPoint(start.x() + 25, start.y() - 15)
    drag(qtbot, view, start, end)
    target = view.mapToScene(end)
    stored = project.persons(item_id)[0].keypoints
    assert np.allclose(stored[joint], [target.x(), target.y(), 1.0], atol=0.01)
    assert stored[joint + 1] == points[joint + 1]
    assert window.actions["undo"].text() == f"&Undo move keypoint {joint} of #0"
    # a click on another keypoint chooses it; H marks it not visible
    other = view.scene_to_widget(*points[3][:2])
    qtbot.mouseClick(view.viewport(), Qt.MouseButton.LeftButton, pos=other)
    assert window.session.selected_keypoint == (0, 3)
    key(qtbot, window, Qt.Key.Key_H)
    assert project.persons(item_id)[0].keypoints[3][2] == 0.0
    assert view.keypoint_at(other) == (0, 3)  # still drawn (a ring) for A: it can be dragged back
    window.actions["undo"].trigger()
    assert project.persons(item_id)[0].keypoints[3] == points[3]
    window.actions["undo"].trigger()
    assert project.persons(item_id)[0].keypoints[joint] == points[joint]


def test_pair_in_focus_stands_out_is_framed_and_others_hide(qtbot, project, tmp_path):  # noqa: F811
    from PySide6.QtWidgets import QGraphicsItem

    from contactlab.app.drawing import OTHER_PERSON_COLOR, ROLE_COLORS

    window = open_window(qtbot, project, tmp_path / "settings.ini")
    view = window.image_view
    overlays = [overlay for _k, overlay in window.drawing.person_overlays()]
    assert [o.role for o in overlays] == ["A", "B", ""]
    assert overlays[2].dimmed and overlays[2].color == OTHER_PERSON_COLOR
    assert OTHER_PERSON_COLOR not in ROLE_COLORS.values()
    labels = [i for i in view.scene().items() if i.flags() & QGraphicsItem.GraphicsItemFlag.ItemIgnoresTransformations]
    assert labels  # labels and keypoints keep their screen size at any zoom
    ann = window.controller.annotation
    visible = view.mapToScene(view.viewport().rect()).boundingRect()
    for idx in (ann.person_a, ann.person_b):
        x0, y0, x1, y1 = window.item.person(idx).box
        assert visible.contains(x0, y0) and visible.contains(x1, y1)
    window.actions["hide_other_persons"].trigger()
    assert len(view._persons) == 2
    assert window.settings.state("hide_other_persons") == "true"
    window.actions["hide_other_persons"].trigger()
    assert len(view._persons) == 3


def test_a_second_item_job_waits_for_the_first(qtbot, project, tmp_path, monkeypatch):  # noqa: F811
    import threading

    from contactlab.io.relink import RelinkResult
    from contactlab.workbench import jobs

    release, calls = threading.Event(), []

    def slow_relink(*args):
        calls.append(args)
        release.wait(30)
        return RelinkResult([], [])

    monkeypatch.setattr(jobs, "run_relink", slow_relink)
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    window.relink_images(str(tmp_path))
    assert not window.actions["detect_keypoints"].isEnabled()
    window.relink_images(str(tmp_path))  # refused while the first runs
    window.detect_keypoints()
    assert window.statusBar().currentMessage() == "Wait: relink is still running"
    with qtbot.waitSignal(window.job_finished, timeout=30_000):
        release.set()
    assert len(calls) == 1 and window.actions["detect_keypoints"].isEnabled()


def test_every_person_of_the_30_person_photo_is_listed(qtbot, tmp_path, shared_dir):
    from contactlab.app.drawing import ROLE_COLORS
    from contactlab.io.store import Project
    from contactlab.workbench.jobs import run_import

    sample = shared_dir / SAMPLE
    folder = tmp_path / "real"
    Project.create(folder).close()
    run_import(folder, sample / "interaction_contact_signature.json", "flickrci3d", sample / "images", False,
               lambda *_a: None)
    run_import(folder, sample / "keypoints", "openpose", None, False, lambda *_a: None)
    with Project.open(folder) as real:
        window = open_window(qtbot, real, tmp_path / "settings.ini")
        window.open_item(real.item_by_name("girls_250416").id)
        panel = window.persons_panel
        assert panel.persons.count() == 30
        assert window.credit_label.text().startswith("Photo: gina pina, CC BY 2.0, http://www.flickr.com/")
        assert [int(panel.persons.item(r).text().split()[0][1:]) for r in range(30)] == list(range(30))
        window.resize(1280, 720)  # a laptop's screen: the 30 rows do not fit the dock
        qtbot.waitUntil(lambda: panel.persons.verticalScrollBar().maximum() > 0, timeout=5000)  # it scrolls
        colours = {o.color for _k, o in window.drawing.person_overlays() if not o.role}
        assert len(colours) == 1 and not colours & set(ROLE_COLORS.values())
        window.close()
