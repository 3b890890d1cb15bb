"""Item > Import... runs `contactlab import` in a thread: new items appear in the list,
and the summary counts them and names the images that were not found."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.test_app_window import open_window, project  # noqa: F401  (fixture)

pytestmark = pytest.mark.gui


def write_openpose(folder, names: list[str]) -> None:
    """One OpenPose file per name, with two people standing side by side."""
    folder.mkdir()
    for name in names:
        people = []
        for x in (200.0, 400.0):
            points = np.column_stack([x + np.linspace(-30, 30, 25), np.linspace(100, 400, 25), np.full(25, 0.9)])
            people.append({"pose_keypoints_2d": points.ravel().tolist()})
        (folder / f"{name}_keypoints.json").write_text(json.dumps({"version": 1.3, "people": people}))


def test_import_openpose_from_the_window(qtbot, project, tmp_path):  # noqa: F811
    from PIL import Image

    write_openpose(tmp_path / "openpose", ["new_a", "new_b"])
    (tmp_path / "images").mkdir()
    Image.new("RGB", (640, 480), (90, 90, 90)).save(tmp_path / "images" / "new_a.png")
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    before = len(window.items_panel.shown_items)
    window.actions["import"].trigger()
    dialog = window.import_dialog
    dialog.format.setCurrentText("openpose")
    dialog.source.setText(str(tmp_path / "openpose"))
    dialog.images.setText(str(tmp_path / "images"))
    with qtbot.waitSignal(dialog.finished_import, timeout=60_000) as done:
        assert dialog.start()
    stats, missing = done.args
    assert stats["items"] == 2 and stats["persons"] == 4 and missing == ["new_b"]
    names = [i.name for i in window.items_panel.shown_items]
    assert len(names) == before + 2 and {"new_a", "new_b"} <= set(names)
    summary = dialog.summary.toPlainText()
    assert "2 new items, 4 persons" in summary and "1 image(s) missing: new_b" in summary
    assert {p.idx for p in project.persons(next(i.id for i in project.items() if i.name == "new_a"))} == {0, 1}
    dialog.close()


def test_import_errors_are_reported(qtbot, project, tmp_path):  # noqa: F811
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    dialog = window.open_import_dialog()
    assert not dialog.start()
    assert "source" in dialog.summary.toPlainText()
    bad = tmp_path / "bad_keypoints.json"
    bad.write_text(json.dumps({"no_people": []}))
    dialog.format.setCurrentText("openpose")
    dialog.source.setText(str(bad))
    count = len(project.items())
    assert dialog.start()
    qtbot.waitUntil(lambda: dialog.stage.text() == "failed", timeout=60_000)
    assert "import failed" in dialog.summary.toPlainText() and "people" in dialog.summary.toPlainText()
    assert len(project.items()) == count and dialog.import_button.isEnabled()
    dialog.close()
