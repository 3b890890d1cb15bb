"""Launch: the first item is shown from the cached neutral mesh before the body model
has loaded, and a slow (cold-cache) model build shows its progress lines in the
status bar while the window keeps responding.

The loader is the real one (BodyLoader -> load_body_model -> the model's build
with a progress callback); only the build itself is replaced by a slow one that
reports progress like Anny's cache build and then returns the loaded model.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from tests.test_app_window import SHOWN_TIMEOUT_MS, project  # noqa: F401  (fixture)

pytestmark = pytest.mark.gui

BUILD_LINES = ["[  0.5 s] building the vertex data", "[  1.0 s] building the skinning data"]


@pytest.fixture
def slow_build(monkeypatch, anny):
    """Make the next load of the body model a 1.5 s build that reports two progress lines."""
    import contactlab.body as body

    def build(name, model_path, device, progress):
        for line in BUILD_LINES:
            time.sleep(0.5)
            progress(line)
        time.sleep(0.5)
        return anny

    monkeypatch.setattr(body, "_loaded", {})
    monkeypatch.setattr(body, "_build", build)
    anny.neutral_vertices()  # the neutral-mesh cache exists (written on first use)


def add_correspondence(project, anny, face: int = 5000) -> None:
    """One facet correspondence on the first item's pair (the same facet on both bodies)."""
    import dataclasses

    from contactlab.annotate.regions import load_region_scheme
    from contactlab.annotate.signature import Correspondence

    region = int(load_region_scheme("anny").face_region[face])
    vertex = int(anny.faces[face][0])
    pair = project.pairs(project.items()[0].id)[0]
    corr = Correspondence(region, region, face, face, vertex, vertex)
    project.update_annotation(pair.id, lambda a: dataclasses.replace(a, correspondences=(corr,)))


def test_first_item_before_the_model_and_build_progress(qtbot, project, tmp_path, slow_build, anny):  # noqa: F811
    from PySide6.QtCore import QSettings, QTimer

    from contactlab.app.main_window import NEUTRAL_OFFSET, MainWindow

    add_correspondence(project, anny)
    window = MainWindow(project, QSettings(str(tmp_path / "s.ini"), QSettings.Format.IniFormat), quiet=True)
    qtbot.addWidget(window, before_close_func=lambda w: w.close_views())
    messages, ticks = [], []
    window.statusBar().messageChanged.connect(messages.append)
    timer = QTimer(interval=50)
    timer.timeout.connect(lambda: ticks.append(time.monotonic()))
    window.item_visible.connect(lambda _i: timer.start())  # ticks while the model builds
    with qtbot.waitSignal(window.item_visible, timeout=SHOWN_TIMEOUT_MS):
        window.show()
    assert window.model is None  # shown from the cache, the model still building
    assert len(window.pick_a.face_colors) == len(window.faces) > 0
    assert window.item is not None and window.controller.annotation is not None
    np.testing.assert_allclose(window.scene_view.body_vertices(0), window.neutral - NEUTRAL_OFFSET, atol=1e-6)
    with qtbot.waitSignal(window.item_shown, timeout=SHOWN_TIMEOUT_MS):
        pass
    timer.stop()
    assert window.model is not None
    assert all(line in messages for line in BUILD_LINES)
    # The event loop kept running during the 1.5 s build: a build on the GUI thread
    # would leave one gap of 1.5 s; 1 s of slack absorbs the window's own renders
    # on a loaded machine.
    assert len(ticks) >= 15 and np.max(np.diff(ticks)) < 1.0
    fitted = window.scene_view.body_vertices(0)
    assert not np.allclose(fitted, window.neutral - NEUTRAL_OFFSET, atol=1e-3)  # the stored fit, posed
    bodies = np.concatenate([window.scene_view.body_vertices(0), window.scene_view.body_vertices(1)])
    ends = np.asarray(window.scene_view._lines.points)
    assert window.scene_view.num_links == 1  # the line joins the posed bodies, not the neutral ones
    assert np.all(ends >= bodies.min(axis=0) - 0.01) and np.all(ends <= bodies.max(axis=0) + 0.01)
