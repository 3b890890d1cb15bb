"""The window's timeline on a synthetic video item (issue 16): a span annotated with real key events
matches the ground-truth span to the frame; click to scrub; the image, the scene and the pick views
follow the current frame; playback."""

from __future__ import annotations

import numpy as np
import pytest

from contactlab.cli import main
from contactlab.io.store import Project
from tests.test_app_window import open_window

pytestmark = pytest.mark.gui
FRAMES = 12


@pytest.fixture(scope="module")
def video_project_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("video") / "proj"
    assert main(["synth", str(folder), "--video", "--frames", str(FRAMES), "--scenes", "1",
                 "--kinds", "handshake"]) == 0
    return folder


@pytest.fixture
def video_window(qtbot, video_project_dir, tmp_path):
    import shutil

    folder = tmp_path / "proj"
    shutil.copytree(video_project_dir, folder)
    project = Project.open(folder)
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    window.activateWindow()
    window.scene_view.setFocus()
    yield window
    project.close()


def press(qtbot, window, key, modifier=None, times: int = 1):
    from PySide6.QtCore import Qt

    for _ in range(times):
        qtbot.keyClick(window.focusWidget() or window, key, modifier or Qt.KeyboardModifier.NoModifier)


def stored_spans(window):
    from contactlab.video.spans import pair_spans

    return [(s.start, s.end) for s in pair_spans(window.project.pair(window.controller.pair_key))]


def test_span_set_by_keys_matches_the_ground_truth_span(qtbot, video_window):
    from PySide6.QtCore import Qt

    window, timeline = video_window, video_window.bench.timeline
    truth = tuple(window.item.item.extra["synthetic"]["span"])
    assert window.timeline_view.isVisible() and timeline.count == FRAMES
    assert stored_spans(window) == [truth]  # synth's own span: removed, then annotated again
    press(qtbot, window, Qt.Key.Key_Right, times=truth[0])
    assert timeline.frame == truth[0]
    press(qtbot, window, Qt.Key.Key_Delete, Qt.KeyboardModifier.AltModifier)
    assert stored_spans(window) == []
    press(qtbot, window, Qt.Key.Key_I)  # contact starts here
    press(qtbot, window, Qt.Key.Key_Right, times=truth[1] - truth[0])
    press(qtbot, window, Qt.Key.Key_O)  # ... and ends here
    assert stored_spans(window) == [truth]
    assert window.timeline_view.spans == [(truth[0], truth[1], [])]
    press(qtbot, window, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier)
    assert stored_spans(window) == [] and window.timeline_view.spans == []
    press(qtbot, window, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier | Qt.KeyboardModifier.ShiftModifier)
    assert stored_spans(window) == [truth]


def test_click_scrubs_and_the_views_follow_the_frame(qtbot, video_window):
    from PySide6.QtCore import QPoint, Qt

    window, timeline, view = video_window, video_window.bench.timeline, video_window.timeline_view
    start, end = window.item.item.extra["synthetic"]["span"]
    apart = window.scene_view.body_vertices(1).copy()  # frame 0: B is 40 cm away
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=QPoint(int(view.x_of(start + 1)), view.height() // 2))
    qtbot.waitUntil(lambda: timeline.frame == start + 1, timeout=3000)
    shown = window.image_view._image_item.pixmap().toImage()
    frame = timeline.frames.frame(start + 1)
    assert (shown.width(), shown.height()) == (frame.shape[1], frame.shape[0])
    pixels = np.array([[shown.pixelColor(x, y).getRgb()[:3] for x in range(0, frame.shape[1], 16)]
                       for y in range(0, frame.shape[0], 16)])
    def differs(k: int) -> float:  # mean grey levels apart (the test display may hold 16-bit colour)
        return float(np.abs(pixels.astype(int) - timeline.frames.frame(k)[::16, ::16].astype(int)).mean())

    assert differs(start + 1) < 4 < 8 < differs(0)
    touching = window.scene_view.body_vertices(1)
    assert np.linalg.norm(touching.mean(axis=0) - apart.mean(axis=0)) > 0.2  # the frame's reference bodies
    # the pick views show that frame's signature: its regions in the correspondence colours
    from contactlab.app.drawing import PALETTE

    region_a = timeline.signature_here()[0][0]
    faces = np.flatnonzero(window.scheme.face_region == region_a)
    assert (window.pick_a.face_colors[faces] == PALETTE[0]).all()


def test_space_plays_and_pauses(qtbot, video_window):
    from PySide6.QtCore import Qt

    window, timeline = video_window, video_window.bench.timeline
    timeline.fps = 5.0  # slow enough that it is still playing when the test presses Space again
    press(qtbot, window, Qt.Key.Key_Space)
    assert timeline.playing
    qtbot.waitUntil(lambda: timeline.frame >= 2, timeout=5000)
    press(qtbot, window, Qt.Key.Key_Space)
    assert not timeline.playing
    paused = timeline.frame
    qtbot.wait(200)
    assert timeline.frame == paused


def test_picks_at_a_frame_edit_that_frames_signature(qtbot, video_window, anny):
    """Clicks on the pick views at a frame inside a span add and delete region pairs of THAT frame's
    signature (as ``contactlab span set``), shown in the table, undoable; copied forward and edited there;
    outside every span they edit the pair's own correspondences and the status bar says so."""
    from PySide6.QtCore import Qt

    from contactlab.video.spans import pair_spans, signature_at
    from tests.test_app_window import click_face, clickable, visible_belly_face, visible_chest_face

    window, timeline, project = video_window, video_window.bench.timeline, video_window.project
    pair, table = window.controller.pair_key, window.corr_panel.table
    own = project.annotation(pair).correspondences
    start, end = window.item.item.extra["synthetic"]["span"]
    frame = start + 1
    original = {k: signature_at(pair_spans(project.pair(pair)), k) for k in range(FRAMES)}
    press(qtbot, window, Qt.Key.Key_Right, times=frame)
    assert timeline.frame == frame and table.rowCount() == len(original[frame])
    neutral = anny.neutral_vertices()
    face_a = clickable(visible_chest_face(neutral, anny.faces), window.pick_a)
    face_b = clickable(visible_belly_face(neutral, anny.faces), window.pick_b)
    new = (int(window.scheme.face_region[face_a]), int(window.scheme.face_region[face_b]))
    assert new not in original[frame]
    click_face(qtbot, window.pick_a, face_a)
    click_face(qtbot, window.pick_b, face_b)

    def signatures():
        spans = pair_spans(project.pair(pair))
        return {k: signature_at(spans, k) for k in range(FRAMES)}

    edited = original[frame] + (new,)
    assert signatures() == original | {frame: edited}  # that frame only
    click_face(qtbot, window.pick_a, face_a)
    click_face(qtbot, window.pick_b, face_b)  # the same region pair again: said, nothing stored
    assert signatures() == original | {frame: edited} and "already" in window.statusBar().currentMessage()
    assert project.annotation(pair).correspondences == own  # the pair's own correspondences stay
    assert table.rowCount() == len(edited)
    assert "at frame" in window.actions["undo"].text()
    press(qtbot, window, Qt.Key.Key_Right, Qt.KeyboardModifier.ControlModifier)  # copy forward, go there
    assert timeline.frame == frame + 1 and signatures()[frame + 1] == edited
    window.controller.delete_correspondence(0)  # edited there: that frame only
    assert signatures() == original | {frame: edited, frame + 1: edited[1:]}
    assert table.rowCount() == len(edited) - 1
    window.actions["undo"].trigger()
    assert signatures()[frame + 1] == edited and table.rowCount() == len(edited)
    window.actions["undo"].trigger()  # the copy
    window.actions["undo"].trigger()  # the pick
    assert signatures() == original
    # outside every span: the pair's own correspondences, and the status bar says so
    timeline.seek(0)
    assert timeline.span_here() is None and table.rowCount() == len(own)
    click_face(qtbot, window.pick_a, face_a)
    assert "outside every contact span" in window.statusBar().currentMessage()
    click_face(qtbot, window.pick_b, face_b)
    assert len(project.annotation(pair).correspondences) == len(own) + 1
    assert signatures() == original
