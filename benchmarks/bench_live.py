"""Benchmark of live re-fitting in the window (needs a display: run under xvfb-run).

On a copy of the demo project (or one synthetic hug scene when there is no
demo), with Live on, a correspondence is made by two real clicks on the pick
views; the fit that the second click starts is followed to its end. Prints:
the scene view's mesh update rate during the fit (updates drawn per second,
rendered frames of the scene view per second, and the fitter's steps per
second, which bound the updates), the time from the click
to the first visible update (the scene view's first rendered frame of the
new fit), the longest stall of the event loop during the fit (a window that
freezes shows it here) and the fit's length. ``--screenshot OUT.png`` saves
the window in the middle of the fit; ``--busy`` keeps another core busy with
a second process meanwhile; ``--thread`` fits in a thread of the window's
process instead of the worker process (to compare).

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python benchmarks/bench_live.py [--busy] [--thread]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

TICK_MS = 5


def project_copy(folder: Path):
    """A project to fit in: a copy of the demo project, else one synthetic scene."""
    from contactlab.cli.app import demo_folder
    from contactlab.io.store import DB_NAME, Project

    demo = demo_folder()
    if (demo / DB_NAME).is_file():
        shutil.copytree(demo, folder)
        return Project.open(folder)
    from contactlab.body import load_body_model
    from contactlab.synth.project import write_scene
    from contactlab.synth.scene import generate_scene

    project = Project.create(folder)
    write_scene(project, generate_scene(load_body_model("anny"), "hug", 0))
    return project


class Probe:
    """Counts scene renders and fit updates and the event loop's longest gap."""

    def __init__(self, window) -> None:
        from PySide6.QtCore import QTimer

        self.window = window
        self.renders: list[float] = []
        self.updates: list[float] = []
        self.ticks: list[float] = []
        view = window.scene_view
        original = view.render

        def counted_render() -> None:
            original()
            self.renders.append(time.perf_counter())

        view.render = counted_render
        window.fitting.updated.connect(lambda _i: self.updates.append(time.perf_counter()))
        self.timer = QTimer(interval=TICK_MS)
        self.timer.timeout.connect(lambda: self.ticks.append(time.perf_counter()))
        self.timer.start()


def click_correspondence(qtbot_like, window) -> float:
    """Two clicks (chest of A, belly of B); returns the time of the second click."""
    from PySide6.QtCore import Qt
    from PySide6.QtTest import QTest

    from tests.test_app_window import visible_belly_face, visible_chest_face

    neutral = window.model.neutral_vertices()
    faces = window.model.faces
    QTest.mouseClick(window.pick_a.plotter, Qt.MouseButton.LeftButton,
                     pos=window.pick_a.widget_position_of_face(visible_chest_face(neutral, faces)))
    qtbot_like.processEvents()
    clicked = time.perf_counter()
    QTest.mouseClick(window.pick_b.plotter, Qt.MouseButton.LeftButton,
                     pos=window.pick_b.widget_position_of_face(visible_belly_face(neutral, faces)))
    return clicked


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--screenshot", metavar="OUT.png", help="save the window in the middle of the fit")
    parser.add_argument("--item", type=int, default=0, help="index of the item to fit (default 0)")
    parser.add_argument("--busy", action="store_true", help="keep another core busy with a second process")
    parser.add_argument("--thread", action="store_true", help="fit in a thread of the window's process (as before)")
    args = parser.parse_args()
    busy = None
    if args.busy:
        import subprocess

        busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        return run(args)
    finally:
        if busy is not None:
            busy.kill()
            busy.wait()


def run(args) -> int:

    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication

    from contactlab.app.main_window import MainWindow

    app = QApplication.instance() or QApplication([])
    with tempfile.TemporaryDirectory() as tmp:
        project = project_copy(Path(tmp) / "project")
        settings = QSettings(str(Path(tmp) / "settings.ini"), QSettings.Format.IniFormat)
        if args.thread:
            import contactlab.workbench.live as live

            live.FIT_IN_PROCESS = False
        window = MainWindow(project, settings, quiet=True)
        shown: list[int] = []
        window.item_shown.connect(shown.append)
        window.resize(1600, 950)
        window.show()
        while not shown:
            app.processEvents()
        window.live.warm()  # what switching Live on does: the fit process loads its body model, once
        ready = getattr(window.fitting.live_fit.worker, "ready", None)
        if ready is not None:
            while not ready.is_set():
                app.processEvents()
        window.open_item(project.items()[args.item].id)
        window.set_camera_preset("front")
        app.processEvents()
        window.actions["live_fit"].trigger()
        probe = Probe(window)
        finished: list = []
        window.fitting.live_fit.finished.connect(finished.append)
        clicked = None
        # The second click adds the correspondence; Live restarts the fit from the stored fit.
        clicked = click_correspondence(app, window)
        start = time.perf_counter()
        saved = False
        while not finished and time.perf_counter() - start < 600:
            app.processEvents()
            if args.screenshot and not saved and len(probe.updates) >= 25:
                window.screenshot().save(args.screenshot, "PNG")
                saved = True
        end = time.perf_counter()
        report(probe, clicked, end, finished)
        window.close()
        project.close()
    return 0


def report(probe: Probe, clicked: float, end: float, finished: list) -> None:
    updates = [t for t in probe.updates if t >= clicked]
    renders = [t for t in probe.renders if t >= clicked]
    if not updates:
        print("no fit update arrived")
        return
    first_render = next((t for t in renders if t >= updates[0]), float("nan"))
    span = updates[-1] - updates[0]
    ticks = [t for t in probe.ticks if updates[0] <= t <= updates[-1]]
    gaps = [b - a for a, b in zip(ticks, ticks[1:])]
    candidate = finished[0] if finished else None
    print(f"fit: {candidate.iterations if candidate else '?'} steps ({candidate.reason if candidate else 'unfinished'}),"
          f" {end - clicked:.1f} s from the click to the result")
    print(f"scene mesh updates during the fit: {len(updates)} in {span:.1f} s = {len(updates) / max(span, 1e-9):.1f} per s")
    if candidate is not None:
        print(f"fitter steps: {candidate.iterations / max(span, 1e-9):.1f} per s (at most one update per step;"
              f" updates are capped at {window_rate_cap():.0f} per s)")
    rendered = [t for t in renders if updates[0] <= t <= updates[-1]]
    print(f"scene view frames rendered: {len(rendered) / max(span, 1e-9):.1f} per s")
    print(f"click to first fit update drawn: {1000 * (updates[0] - clicked):.0f} ms (update slot ran),"
          f" {1000 * (first_render - clicked):.0f} ms (scene frame rendered)")
    print(f"longest event-loop stall between the first and last update: {1000 * max(gaps, default=0):.0f} ms"
          f" (timer every {TICK_MS} ms)")
    import os

    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


def window_rate_cap() -> float:
    from contactlab.workbench.live import MAX_RATE_HZ

    return MAX_RATE_HZ


if __name__ == "__main__":
    raise SystemExit(main())
