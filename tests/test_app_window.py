"""The annotation window on a real project: picks become stored correspondences,
undo/redo, modes, pair selection, restored state, and no edit lost on a kill.

Clicks go through the pick views' own picking code: a mouse click at the
screen position where a known face of the body is drawn.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from tests.app_fixtures import build_project

pytestmark = pytest.mark.gui

SHOWN_TIMEOUT_MS = 60_000


def visible_chest_face(vertices: np.ndarray, faces: np.ndarray) -> int:
    """A face on the front of the chest, facing the front camera."""
    centers = vertices[faces].mean(axis=1)
    normals = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    chest = (np.abs(centers[:, 0]) < 0.06) & (centers[:, 1] > 0.15) & (centers[:, 1] < 0.35) & (normals[:, 2] > 0)
    candidates = np.flatnonzero(chest)
    return int(candidates[np.argmax(centers[candidates, 2])])


def visible_belly_face(vertices: np.ndarray, faces: np.ndarray) -> int:
    centers = vertices[faces].mean(axis=1)
    normals = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    belly = (np.abs(centers[:, 0] - 0.05) < 0.04) & (centers[:, 1] > -0.05) & (centers[:, 1] < 0.05) & (normals[:, 2] > 0)
    candidates = np.flatnonzero(belly)
    return int(candidates[np.argmax(centers[candidates, 2])])


def clickable(face: int, *views) -> int:
    """``face``, or the nearest face to it whose centre's pixel picks that same face in every view of ``views``.

    A face of the 27k-face body is one or two pixels wide in a pick view: the pixel its centre rounds to
    may show a neighbour, depending on the view's size (the docks' layout)."""
    mesh = views[0]._mesh
    centers = np.asarray(mesh.points)[views[0]._faces].mean(axis=1)
    for candidate in np.argsort(np.linalg.norm(centers - centers[face], axis=1))[:50]:
        candidate = int(candidate)
        if all((hit := view.pick_at(view.widget_position_of_face(candidate))) is not None and hit.face == candidate
               for view in views):
            return candidate
    raise AssertionError(f"no face near {face} can be clicked exactly")


def click_face(qtbot, view, face: int) -> None:
    from PySide6.QtCore import Qt

    with qtbot.waitSignal(view.picked, timeout=3000):
        qtbot.mouseClick(view.plotter, Qt.MouseButton.LeftButton, pos=view.widget_position_of_face(face))


@pytest.fixture
def project(tmp_path, anny):
    project = build_project(tmp_path / "project", anny)
    yield project
    project.close()


def open_window(qtbot, project, settings_path: Path):
    from PySide6.QtCore import QSettings

    from contactlab.app.main_window import MainWindow

    settings = QSettings(str(settings_path), QSettings.Format.IniFormat)
    window = MainWindow(project, settings, quiet=True)
    qtbot.addWidget(window, before_close_func=lambda w: w.close_views())
    window.resize(1400, 900)
    with qtbot.waitSignal(window.item_shown, timeout=SHOWN_TIMEOUT_MS):
        window.show()
    qtbot.waitExposed(window)
    window.set_camera_preset("front")
    return window


@pytest.fixture
def window(qtbot, project, tmp_path):
    return open_window(qtbot, project, tmp_path / "settings.ini")


def test_title_and_first_item(window, project):
    assert window.windowTitle().startswith("ContactLab")
    assert window.controller.pair_key == project.pairs(project.items()[0].id)[0].id


def test_picks_on_both_views_store_a_correspondence(qtbot, window, project, anny):
    window.controller.set_mode("facet")
    neutral = anny.neutral_vertices()
    face_a = clickable(visible_chest_face(neutral, anny.faces), window.pick_a)
    face_b = clickable(visible_belly_face(neutral, anny.faces), window.pick_b)
    click_face(qtbot, window.pick_a, face_a)
    assert project.annotation(window.controller.pair_key).correspondences == ()
    click_face(qtbot, window.pick_b, face_b)
    (corr,) = project.annotation(window.controller.pair_key).correspondences
    assert (corr.face_a, corr.face_b) == (face_a, face_b)
    assert corr.vertex_a in anny.faces[face_a] and corr.vertex_b in anny.faces[face_b]
    assert corr.region_a == window.scheme.face_region[face_a]
    assert corr.region_b == window.scheme.face_region[face_b]
    assert window.corr_panel.table.rowCount() == 1
    assert window.corr_panel.table.item(0, 0).text() == "1"


def test_undo_redo_reach_the_store(qtbot, window, project, anny):
    neutral = anny.neutral_vertices()
    click_face(qtbot, window.pick_a, visible_chest_face(neutral, anny.faces))
    click_face(qtbot, window.pick_b, visible_belly_face(neutral, anny.faces))
    pair = window.controller.pair_key
    assert len(project.annotation(pair).correspondences) == 1
    window.actions["undo"].trigger()
    assert project.annotation(pair).correspondences == ()
    window.actions["redo"].trigger()
    assert len(project.annotation(pair).correspondences) == 1
    window.actions["class_1"].trigger()
    assert project.annotation(pair).contact_class == 1
    window.actions["undo"].trigger()
    assert project.annotation(pair).contact_class == 2


def test_region_mode_stores_regions_only(qtbot, window, project, anny):
    window.actions["region_mode"].trigger()
    assert window.controller.mode == "region"
    neutral = anny.neutral_vertices()
    face_a, face_b = visible_chest_face(neutral, anny.faces), visible_belly_face(neutral, anny.faces)
    click_face(qtbot, window.pick_a, face_a)
    click_face(qtbot, window.pick_b, face_b)
    (corr,) = project.annotation(window.controller.pair_key).correspondences
    assert corr.face_a is None and corr.face_b is None
    assert (corr.region_a, corr.region_b) == (window.scheme.face_region[face_a], window.scheme.face_region[face_b])
    window.actions["facet_mode"].trigger()
    assert window.controller.mode == "facet"


def test_delete_and_swap(qtbot, window, project, anny):
    neutral = anny.neutral_vertices()
    face_a, face_b = visible_chest_face(neutral, anny.faces), visible_belly_face(neutral, anny.faces)
    click_face(qtbot, window.pick_a, face_a)
    click_face(qtbot, window.pick_b, face_b)
    pair = window.controller.pair_key
    window.actions["swap"].trigger()
    swapped = project.annotation(pair)
    assert (swapped.person_a, swapped.person_b) == (1, 0)
    assert swapped.correspondences[0].face_a == face_b
    window.corr_panel.table.selectRow(0)
    assert window.controller.selected == 0
    window.actions["delete"].trigger()
    assert project.annotation(pair).correspondences == ()


def test_clicking_two_boxes_makes_a_pair(qtbot, window, project):
    from PySide6.QtCore import Qt

    item_id = window.item.item.id
    boxes = [p.box for p in window.item.persons]
    window.image_view.fit_image()  # the whole image (the open pair is framed)
    for index in (2, 0):
        x0, y0, x1, y1 = boxes[index]
        pos = window.image_view.scene_to_widget((x0 + x1) / 2, (y0 + y1) / 2)
        qtbot.mouseClick(window.image_view.viewport(), Qt.MouseButton.LeftButton, pos=pos)
    pairs = project.pairs(item_id)
    assert len(pairs) == 2
    ann = project.annotation(window.controller.pair_key)
    assert (ann.person_a, ann.person_b) == (2, 0)


def test_reopening_restores_item_pair_and_mode(qtbot, project, tmp_path):
    settings = tmp_path / "settings.ini"
    first = open_window(qtbot, project, settings)
    second_item = project.items()[1].id
    first.open_item(second_item)
    first.controller.set_mode("region")
    first.set_level("17")
    first.close()
    again = open_window(qtbot, project, settings)
    assert again.item.item.id == second_item
    assert again.controller.mode == "region"
    assert again.level == "17"


KILL_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    from PySide6.QtCore import QSettings, Qt
    from PySide6.QtWidgets import QApplication
    from pytestqt.qtbot import QtBot
    sys.path.insert(0, sys.argv[3])
    from tests.test_app_window import visible_belly_face, visible_chest_face
    from contactlab.app.main_window import MainWindow
    from contactlab.io.store import Project

    app = QApplication([])
    project = Project.open(sys.argv[1])
    window = MainWindow(project, QSettings(sys.argv[2], QSettings.Format.IniFormat), quiet=True)
    shown = []
    window.item_shown.connect(shown.append)
    window.resize(1400, 900)
    window.show()
    while not shown:
        app.processEvents()
    window.set_camera_preset("front")
    app.processEvents()
    from PySide6.QtTest import QTest
    model = window.model
    neutral = model.neutral_vertices()
    for view, face in ((window.pick_a, visible_chest_face(neutral, model.faces)),
                       (window.pick_b, visible_belly_face(neutral, model.faces))):
        QTest.mouseClick(view.plotter, Qt.MouseButton.LeftButton, pos=view.widget_position_of_face(face))
    window.actions["class_0"].trigger()
    print("edited", flush=True)
    app.exec()
""")


def test_killed_app_loses_no_edit(project, tmp_path):
    folder = project.folder
    pair = project.pairs(project.items()[0].id)[0].id
    repo = Path(__file__).resolve().parents[1]
    proc = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, str(folder), str(tmp_path / "s.ini"), str(repo)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy())
    try:
        line = proc.stdout.readline()
        assert line.strip() == "edited", proc.stderr.read() if proc.poll() is not None else line
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    from contactlab.io.store import Project

    with Project.open(folder) as reopened:
        ann = reopened.annotation(pair)
    assert len(ann.correspondences) == 1
    assert ann.contact_class == 0


def test_hover_shows_the_region_name(qtbot, window, anny):
    face = visible_chest_face(anny.neutral_vertices(), anny.faces)
    view = window.pick_a
    with qtbot.waitSignal(view.hovered, timeout=3000) as blocker:
        qtbot.mouseMove(view.plotter, view.widget_position_of_face(face))
    region = blocker.args[0]
    assert region == window.scheme.face_region[face]
    assert window.hover_label.text() == f"A: {window.scheme.names[region]}"
    window.set_level("9")
    level = window.scheme.levels["9"]
    window._hovered("A", region)
    assert window.hover_label.text() == f"A: {level.names[int(level.fine_to_coarse[region])]}"


def test_shortcuts_come_from_settings_and_show_in_tooltips(qtbot, project, tmp_path):
    from PySide6.QtCore import QSettings

    settings_path = tmp_path / "settings.ini"
    settings = QSettings(str(settings_path), QSettings.Format.IniFormat)
    settings.setValue("shortcuts/next_item", "Ctrl+J")
    settings.sync()
    window = open_window(qtbot, project, settings_path)
    assert window.actions["next_item"].shortcut().toString() == "Ctrl+J"
    assert "Ctrl+J" in window.actions["next_item"].toolTip()
    assert window.actions["undo"].shortcut().toString() == "Ctrl+Z"


def test_ctrl_click_selects_a_correspondence_and_a_pick_edits_it(qtbot, window, project, anny):
    from PySide6.QtCore import Qt

    neutral = anny.neutral_vertices()
    face_a = clickable(visible_chest_face(neutral, anny.faces), window.pick_a)
    face_b = clickable(visible_belly_face(neutral, anny.faces), window.pick_a, window.pick_b)
    click_face(qtbot, window.pick_a, face_a)
    click_face(qtbot, window.pick_b, face_b)
    view = window.pick_a
    with qtbot.waitSignal(view.ctrl_clicked, timeout=3000):
        qtbot.mouseClick(view.plotter, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.ControlModifier,
                         view.widget_position_of_face(face_a))
    assert window.controller.selected == 0
    assert window.corr_panel.selected_row == 0
    click_face(qtbot, window.pick_a, face_b)  # the belly face of A now
    (corr,) = project.annotation(window.controller.pair_key).correspondences
    assert (corr.face_a, corr.face_b) == (face_b, face_b)
    window.actions["undo"].trigger()
    (corr,) = project.annotation(window.controller.pair_key).correspondences
    assert corr.face_a == face_a


def test_mirror_and_description_are_stored(qtbot, window, project, anny):
    neutral = anny.neutral_vertices()
    face_a = clickable(visible_chest_face(neutral, anny.faces), window.pick_a)
    face_b = clickable(visible_belly_face(neutral, anny.faces), window.pick_b)
    click_face(qtbot, window.pick_a, face_a)
    click_face(qtbot, window.pick_b, face_b)
    pair = window.controller.pair_key
    window.actions["mirror"].trigger()
    (corr,) = project.annotation(pair).correspondences
    scheme = window.scheme
    assert corr.face_a == scheme.face_mirror[face_a] and corr.face_b == scheme.face_mirror[face_b]
    assert corr.region_b == scheme.mirror[scheme.face_region[face_b]]
    window.description_panel.description.setPlainText("Person A touches person B")
    qtbot.waitUntil(lambda: project.annotation(pair).description == "Person A touches person B", timeout=3000)
    window.actions["undo"].trigger()
    assert project.annotation(pair).description == ""


def test_submit_and_next_and_status_filter(window, project):
    first, second = [i.id for i in project.items()]
    window.actions["submit_next"].trigger()
    assert project.item(first).status == "annotated"
    assert window.item.item.id == second
    window.items_panel.filter.setCurrentText("annotated")
    assert [i.id for i in window.items_panel.shown_items] == [first]
    window.items_panel.filter.setCurrentText("todo")
    assert [i.id for i in window.items_panel.shown_items] == [second]
