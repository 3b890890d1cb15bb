"""A running fit's steps are drawn as frames: a window that falls behind draws the latest step, once.

Without Qt: the mailbox keeps the newest progress and wakes its owner once;
with ``defer_frames`` the live fitting asks for one frame for a burst of steps,
skips the ones replaced before the frame and draws the newest, and the slow
pass (the image overlay, the loss plot, the status line) comes with a frame
at most every ``SLOW_PASS_INTERVAL_S``, not with the first one. In the window
a burst of steps becomes one frame showing the last of them.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from fit_scene import short_config

from tests.test_app_window import open_window

CAMERA_TO_VIEW = np.array([1.0, -1.0, -1.0])


def progress_of(generation: int, iteration: int, vertices: np.ndarray):
    from contactlab.workbench.live import FitProgress

    return FitProgress(generation, iteration, "test", {"total": 1.0 / iteration}, vertices, time.monotonic())


def test_the_mailbox_keeps_the_newest_progress_and_wakes_once():
    from contactlab.workbench.live import Mailbox

    woken = []
    mailbox = Mailbox(lambda: woken.append(1))
    vertices = np.zeros((2, 3, 3), dtype=np.float32)
    for iteration in (1, 2, 3):
        mailbox.post_progress(progress_of(1, iteration, vertices))
    assert len(woken) == 1 and mailbox.take_progress().iteration == 3
    assert mailbox.take_progress() is None


@pytest.fixture
def fitting(scene_project, anny):
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.workbench.live import LiveFitting
    from contactlab.workbench.session import Session

    session = Session(scene_project)
    session.set_model(anny, load_region_scheme("anny"))
    fitting = LiveFitting(session, config=short_config(), process=False)
    fitting.model_ready(anny)
    session.open_item(scene_project.items()[0].id)
    yield fitting
    fitting.shutdown()


def steps_around_the_stored_bodies(session, count: int) -> list[np.ndarray]:
    stored = np.stack(session.pair_vertices())
    return [stored + np.array([0.01 * k, 0.0, 0.0], dtype=np.float32) for k in range(1, count + 1)]


def test_steps_arriving_before_a_frame_are_skipped_and_the_latest_is_drawn(fitting):
    session = fitting.session
    fitting.defer_frames = True
    wanted, drawn, overlays = [], [], []
    fitting.frame_wanted.connect(lambda: wanted.append(1))
    fitting.updated.connect(drawn.append)
    session.bodies_changed.connect(lambda _frame: overlays.append(session.overlay_due))
    assert fitting.refit()  # nothing the worker posts is emitted: this test never polls
    generation = fitting.live_fit.generation
    steps = steps_around_the_stored_bodies(session, 3)
    for iteration, vertices in enumerate(steps, 1):
        fitting.live_fit.progress.emit(progress_of(generation, iteration, vertices))
    assert len(wanted) == 1 and drawn == [] and fitting.skipped == 2  # one frame asked for; nothing drawn yet
    fitting.draw_frame()
    assert drawn == [3] and fitting.updates == 1
    np.testing.assert_allclose(session.pair_vertices()[0], steps[2][0])
    assert overlays == [False]  # the first frame: the scene only
    assert [i for i, _ in fitting.curves[session.pair_key]] == [1, 2, 3]  # every step's losses are kept
    fitting.draw_frame()  # nothing waits: nothing drawn again
    assert drawn == [3]
    fitting.live_fit.progress.emit(progress_of(generation, 4, steps[0]))
    assert len(wanted) == 2
    fitting._slow_at -= 1.0  # the slow pass is due
    fitting.draw_frame()
    assert drawn == [3, 4] and overlays == [False, True] and "step 4" in fitting.text


def test_without_deferred_frames_every_step_is_drawn_at_once(fitting):
    session = fitting.session
    drawn = []
    fitting.updated.connect(drawn.append)
    assert fitting.refit()
    generation = fitting.live_fit.generation
    for iteration, vertices in enumerate(steps_around_the_stored_bodies(session, 2), 1):
        fitting.live_fit.progress.emit(progress_of(generation, iteration, vertices))
    assert drawn == [1, 2] and fitting.skipped == 0


@pytest.mark.gui
def test_the_window_draws_a_burst_of_steps_as_one_frame_of_the_last(qtbot, scene_project, tmp_path):
    window = open_window(qtbot, scene_project, tmp_path / "settings.ini")
    window.fitting.live_fit.worker.config = short_config()
    live = window.live
    assert live.defer_frames  # the window draws frames
    worker = live.live_fit.worker
    notify, worker.notify = worker.notify, lambda: None  # the fit's own steps wait: only ours are drawn
    assert live.refit()
    generation = live.live_fit.generation
    qtbot.wait(100)  # whatever the refit asked to redraw is drawn
    renders = []
    render = window.scene_view.render
    window.scene_view.render = lambda: (renders.append(1), render())
    steps = steps_around_the_stored_bodies(window.session, 3)
    for iteration, vertices in enumerate(steps, 1):  # as poll emits them when the window was busy meanwhile
        live.live_fit.progress.emit(progress_of(generation, iteration, vertices))
    with qtbot.waitSignal(window.fitting.updated, timeout=10_000) as frame:
        pass
    assert frame.args == [3] and live.updates == 1 and live.skipped >= 2
    assert window.scene_view.previewing
    np.testing.assert_allclose(window.scene_view.body_vertices(0), steps[2][0] * CAMERA_TO_VIEW, atol=1e-5)
    assert len(renders) == 1  # the frame rendered the scene once
    worker.notify = notify
    live.poll()  # the fit's own steps go on
    with qtbot.waitSignal(window.fitting.finished, timeout=120_000):
        pass
    assert window.fit_panel.plot.points == len(live.curves[window.session.pair_key])  # the whole curve at the end


def test_a_group_s_interleaved_starts_show_one_start_the_lowest():
    """Starts stepping together send interleaved events; the live fit shows the leading start only."""
    import numpy as np

    from contactlab.fit.fitter import ProgressEvent
    from contactlab.workbench.live import LeadingStart

    def event(start, criterion, persons=(0, 1)):
        return ProgressEvent(iteration=1, stage="s", losses={"criterion": criterion}, vertices=np.zeros((2, 1, 3)),
                             params=None, persons=persons, start=start)

    leading = LeadingStart()
    assert leading.shows(event(0, 2.0))
    assert not leading.shows(event(1, 3.0))
    assert leading.shows(event(0, 2.5))
    assert not leading.shows(event(1, 2.1))  # lower, but not by enough to switch (no flicking)
    assert leading.shows(event(0, 2.4))
    assert leading.shows(event(1, 1.0))  # start 1 is well ahead: followed from now on
    assert not leading.shows(event(0, 1.1))
    assert leading.shows(event(0, 9.0, persons=(2, 3)))  # another group is followed on its own
    assert leading.shows(event(None, 5.0))  # a lone fit: every event
