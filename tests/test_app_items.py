"""The Item menu's background jobs: Relink images... and Detect keypoints change the store and the
window reads the item again; a missing image is said in the image view and the status bar."""

from __future__ import annotations

import shutil

import pytest

from tests.test_app_window import open_window, project  # noqa: F401  (fixture)

pytestmark = pytest.mark.gui
SAMPLE = "fixtures/flickrci3d-signatures-sample"


def test_missing_image_is_said_then_relinked(qtbot, project, tmp_path, monkeypatch):  # noqa: F811
    from PySide6.QtWidgets import QFileDialog

    moved = tmp_path / "moved"
    moved.mkdir()
    items = project.items()
    for item in items:
        shutil.move(str(project.image_path(item)), moved / f"{item.name}")
    missing_path = project.image_path(items[0])
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    window.open_item(items[0].id)
    assert window.image_view.message is not None and window.image_view._image_item is None
    assert window.image_view.message.toPlainText() == f"image not found: {missing_path}"
    assert window.image_label.text() == f"image not found: {missing_path}"

    monkeypatch.setattr(QFileDialog, "getExistingDirectory", lambda *args, **kwargs: str(moved))
    with qtbot.waitSignal(window.job_finished, timeout=30_000) as done:
        window.actions["relink_images"].trigger()
    assert done.args == [f"{len(items)} image(s) relinked, 0 still missing"]
    assert all(project.image_path(project.item(i.id)).resolve().parent == moved.resolve() for i in items)
    assert window.statusBar().currentMessage() == done.args[0]
    assert window.image_view.message is None and window.image_view._image_item is not None
    assert window.image_label.text() == ""


def test_relink_to_a_folder_without_the_images_says_so(qtbot, project, tmp_path, monkeypatch):  # noqa: F811
    from PySide6.QtWidgets import QFileDialog

    item = project.items()[0]
    project.image_path(item).unlink()
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    (tmp_path / "empty").mkdir()
    monkeypatch.setattr(QFileDialog, "getExistingDirectory", lambda *args, **kwargs: str(tmp_path / "empty"))
    with qtbot.waitSignal(window.job_finished, timeout=30_000) as done:
        window.actions["relink_images"].trigger()
    assert done.args == [f"0 image(s) relinked, 1 still missing: {item.name}"]
    assert project.item(item.id).image == item.image


def test_detect_keypoints_of_the_open_item(qtbot, project, tmp_path, shared_dir):  # noqa: F811
    """Two persons cut from a real photo: found, stored with detected keypoints, their pair made."""
    pytest.importorskip("mediapipe")
    from PIL import Image

    photo = Image.open(shared_dir / SAMPLE / "images" / "girls_280199.png").convert("RGB")
    canvas = Image.new("RGB", (360, 300), (128, 128, 128))
    canvas.paste(photo.crop((105, 60, 180, 320)), (40, 20))
    canvas.paste(photo.crop((345, 55, 405, 335)), (220, 10))
    canvas.save(project.folder / "images" / "two.png")
    item_id = project.add_item("two", "images/two.png", 360, 300)
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    window.open_item(item_id)
    with qtbot.waitSignal(window.job_finished, timeout=180_000) as done:
        window.actions["detect_keypoints"].trigger()
    persons = project.persons(item_id)
    assert len(persons) == 2 and all(p.keypoints is not None and len(p.keypoints) == 25 for p in persons), done.args
    [pair] = project.pairs(item_id)
    assert done.args[0].startswith("two: 0 detected, 2 added, 0 kept, 0 missed, pair #")
    assert window.item.item.id == item_id and [p.idx for p in window.item.persons] == [p.idx for p in persons]
    assert window.controller.pair_key == pair.id


def test_fit_hint_buttons_store_the_hint_undoably(qtbot, project, tmp_path):  # noqa: F811
    """Flip A's facing / B in front: stored as `contactlab fit-hint` stores them, undone with Undo,
    shown on the checkable buttons, and read by the next fit's job (fit.jobs.pair_hint)."""
    from contactlab.fit.jobs import HINT_KEY, pair_hint

    window = open_window(qtbot, project, tmp_path / "settings.ini")
    pair_id, ann = window.controller.pair_key, window.controller.annotation
    assert window.fit_panel.hints.menu().actions() == [window.actions[n] for n in ("flip_a", "flip_b", "front_a",
                                                                                   "front_b")]
    window.actions["flip_a"].trigger()
    window.actions["front_b"].trigger()
    assert window.fit_panel.hints.text() == "Hints (2)"
    pair = project.pair(pair_id)
    assert pair.extra[HINT_KEY] == {"flip": [ann.person_a], "front": ann.person_b}
    assert pair_hint(pair) == {"flip": [ann.person_a], "front": ann.person_b}  # what the fit's job reads
    assert window.actions["flip_a"].isChecked() and window.actions["front_b"].isChecked()
    assert not window.actions["flip_b"].isChecked() and not window.actions["front_a"].isChecked()
    assert window.actions["undo"].text() == "&Undo fit hint: B in front"
    window.actions["undo"].trigger()
    assert project.pair(pair_id).extra[HINT_KEY] == {"flip": [ann.person_a], "front": None}
    assert not window.actions["front_b"].isChecked() and window.actions["flip_a"].isChecked()
    window.actions["flip_a"].trigger()  # off again: the hint is gone, as `contactlab fit-hint --clear` leaves it
    assert HINT_KEY not in project.pair(pair_id).extra and not window.actions["flip_a"].isChecked()
