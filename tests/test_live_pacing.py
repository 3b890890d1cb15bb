"""The live fit's pacing: the fit process's sender sends every step that is the newest when its turn comes
(none is dropped for coming early), and the scene's markers follow a preview at their own pace.

The sender test drives :func:`~contactlab.workbench.fit_process.forward` with a recording ``send``; the
window test sets markers on the scene view during a preview (the interval made long, so the test does
not depend on the machine's speed) and checks that a step's moved markers wait, new markers do not, and
the newest are placed when the preview ends.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from tests.test_app_window import open_window
from tests.test_live_frames import progress_of

INTERVAL_S = 0.5


def test_a_step_sooner_than_the_interval_waits_for_its_turn_and_is_sent():
    from contactlab.workbench.fit_process import forward
    from contactlab.workbench.live import Mailbox

    sent: list[tuple[float, object]] = []
    wake = threading.Event()
    mailbox = Mailbox(notify=wake.set)

    def send(message: tuple) -> None:
        if message[0] == "outcome":
            raise BrokenPipeError  # ends the sender
        sent.append((time.monotonic(), message[1].iteration))

    sender = threading.Thread(target=forward, args=(mailbox, wake, send, INTERVAL_S), daemon=True)
    sender.start()
    vertices = np.zeros((2, 4, 3), dtype=np.float32)
    mailbox.post_progress(progress_of(1, 1, vertices))
    deadline = time.monotonic() + 10
    while not sent and time.monotonic() < deadline:
        time.sleep(0.005)
    mailbox.post_progress(progress_of(1, 2, vertices))  # at once: sooner than the interval
    while len(sent) < 2 and time.monotonic() < deadline:
        time.sleep(0.005)
    assert [iteration for _t, iteration in sent] == [1, 2]
    assert sent[1][0] - sent[0][0] >= INTERVAL_S - 1e-3
    mailbox.post_progress(progress_of(1, 3, vertices))  # a burst while step 4's turn is awaited: the newest goes
    mailbox.post_progress(progress_of(1, 4, vertices))
    mailbox.post_outcome("cancelled", 1)
    sender.join(10)
    assert not sender.is_alive()
    assert [iteration for _t, iteration in sent] == [1, 2, 4] and mailbox.replaced == 1


@pytest.mark.gui
def test_a_preview_s_markers_move_at_their_pace_and_land_on_the_result(qtbot, scene_project, tmp_path,
                                                                       monkeypatch):
    import contactlab.app.views.scene_view as scene_view

    monkeypatch.setattr(scene_view, "PREVIEW_MARKER_INTERVAL_S", 60.0)
    window = open_window(qtbot, scene_project, tmp_path / "settings.ini")
    view = window.scene_view
    labels, colors, text = ["1", "2"], [(230, 25, 75), (60, 180, 75)], [(255, 255, 255)] * 2
    first, moved, last = (np.full((2, 3), value) for value in (0.1, 0.2, 0.3))
    view.set_preview(window.live._preview_proxy())
    view.set_markers(first, labels, colors, text)
    np.testing.assert_allclose(view.markers._points, first)  # the preview's first markers: at once
    view.set_markers(moved, labels, colors, text)
    np.testing.assert_allclose(view.markers._points, first)  # a step's move waits for its turn
    view.set_markers(moved[:1], ["1"], colors[:1], text[:1])  # other markers (an edit): at once
    np.testing.assert_allclose(view.markers._points, moved[:1])
    view.set_markers(last[:1], ["1"], colors[:1], text[:1])
    view.set_preview(None)  # the fit ended: the newest markers are placed
    np.testing.assert_allclose(view.markers._points, last[:1])
    view.set_markers(first[:1], ["1"], colors[:1], text[:1])  # no preview: markers move at once
    np.testing.assert_allclose(view.markers._points, first[:1])
