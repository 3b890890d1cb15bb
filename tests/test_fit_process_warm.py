"""The fit process starts once the body model has loaded when asked (``warm_on_load``), before any fit;
it serves the fit that follows (no second process) and the next one."""

from __future__ import annotations

import pytest

from fit_scene import short_config

from contactlab.workbench.session import Session


def test_warm_on_load_starts_the_process_before_the_first_fit(scene_project, anny):
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.workbench.live import LiveFitting

    session = Session(scene_project)
    fitting = LiveFitting(session, config=short_config())
    fitting.warm_on_load = True
    session.open_item(scene_project.items()[0].id)
    session.set_model(anny, load_region_scheme("anny"))
    worker = fitting.live_fit.worker
    try:
        pid = worker._process.pid
        assert pid is not None and not fitting.running  # started, idle
        assert worker.ready.wait(120)  # its body model loaded before anyone asked for a fit
        for _ in range(2):
            finished = []
            fitting.finished.connect(finished.append)
            assert fitting.refit() and fitting.live_fit.wait(lambda: bool(finished))
            assert finished[0].iterations == 18 and worker._process.pid == pid  # the same process serves both
            fitting.finished.disconnect(finished.append)
    finally:
        fitting.shutdown()


def test_warm_on_load_is_off_by_default(scene_project, anny):
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.workbench.live import LiveFitting

    session = Session(scene_project)
    fitting = LiveFitting(session, config=short_config())
    session.set_model(anny, load_region_scheme("anny"))
    assert fitting.live_fit.worker._process.pid is None
    fitting.shutdown()

