"""Benchmark of live re-fitting in the window (needs a display: run under xvfb-run).

On a copy of the demo project (or one synthetic hug scene when there is no
demo) whose item was first fitted as ``contactlab fit`` fits it (``--cold``:
not), with Live on, a correspondence is made by two real clicks on the pick
views; the fit that the second click starts is followed to its end. Prints:
the scene view's mesh update rate during the fit (updates drawn per second,
rendered frames of the scene view per second, and the fitter's steps per
second, which bound the updates: every update is a real iterate), the time
from the click to the first visible update (the fit's start, the stored fit)
and to the first optimizer step drawn, the CPU time per update of the
window's process and per step of the fit, the longest stall of the event
loop during the fit (a window that freezes shows it here) and the fit's
length. ``--screenshot OUT.png`` saves the window three times during the fit
(OUT.png, OUT-2.png, OUT-3.png: the bodies should move between them);
``--busy`` keeps another core busy with a second process meanwhile;
``--thread`` fits in a thread of the window's process instead of the worker
process (to compare). The event loop waits for events between them (no busy
polling), as the app's does.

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
SHOT_UPDATES = (25, 45, 65)  # --screenshot: the window after this many updates (OUT.png, OUT-2.png, OUT-3.png)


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


def fit_item(project, index: int) -> None:
    """Fit the item as ``contactlab fit`` does (one thread) and store its fits: Live then starts from them."""
    import torch

    from contactlab.body import load_body_model
    from contactlab.cli.fit import store_result
    from contactlab.fit.jobs import image_job, run_job

    torch.set_num_threads(1)
    started = time.perf_counter()
    store_result(project, run_job(image_job(project, project.items()[index]), load_body_model(project.body_model)))
    print(f"stored fit of the item: {time.perf_counter() - started:.1f} s (contactlab fit's job, one thread)")


def fitted_copy(folder: Path, args):
    """The project to fit in; ``--fitted DIR`` keeps its fitted state for the next run."""
    from contactlab.io.store import DB_NAME, Project

    kept = Path(args.fitted) / ("cold" if args.cold else f"item{args.item}") if args.fitted else None
    if kept is not None and (kept / DB_NAME).is_file():
        shutil.copytree(kept, folder)
        return Project.open(folder)
    project = project_copy(folder)
    if not args.cold:
        fit_item(project, args.item)
    if kept is not None:
        project.close()
        shutil.copytree(folder, kept)
        project = Project.open(folder)
    return project


class Probe:
    """Counts scene renders and fit updates and the event loop's longest gap."""

    def __init__(self, window) -> None:
        from PySide6.QtCore import QTimer

        self.window = window
        self.renders: list[float] = []
        self.updates: list[float] = []
        self.iterations: list[int] = []  # the fit's iteration of each update (0: its start)
        self.cpu: list[float] = []  # the window process's CPU time at each update
        self.slow: list[bool] = []  # whether each update was a slow pass (overlay, loss plot, status line too)
        self._slow_at = None
        self.arrivals: list[tuple[float, float]] = []  # (posted by the fit process, taken by the window) of each step
        self.started: list[float] = []  # when the window asked for a fit (its request sent)
        self.ticks: list[float] = []
        view = window.scene_view
        original = view.render

        def counted_render() -> None:
            original()
            self.renders.append(time.perf_counter())

        view.render = counted_render
        window.fitting.updated.connect(self._updated)
        window.live.started.connect(lambda _generation: self.started.append(time.perf_counter()))
        window.fitting.live_fit.progress.connect(
            lambda progress: self.arrivals.append((progress.sent, time.perf_counter())))
        self.repaints: list[float] = []  # the window's repaints (its backing store composed and flushed)
        self._filter = _RepaintCounter(self.repaints)
        window.installEventFilter(self._filter)
        self.timer = QTimer(interval=TICK_MS)
        self.timer.timeout.connect(lambda: self.ticks.append(time.perf_counter()))
        self.timer.start()

    def _updated(self, iteration: int) -> None:
        self.updates.append(time.perf_counter())
        self.iterations.append(iteration)
        self.cpu.append(time.process_time())
        slow_at = self.window.live._slow_at
        self.slow.append(self._slow_at is not None and slow_at != self._slow_at)
        self._slow_at = slow_at


def _RepaintCounter(times: list[float]):
    """An event filter appending the time of each repaint (UpdateRequest) of the window it watches."""
    from PySide6.QtCore import QEvent, QObject

    class Counter(QObject):
        def eventFilter(self, _watched, event) -> bool:  # noqa: N802
            if event.type() == QEvent.Type.UpdateRequest:
                times.append(time.perf_counter())
            return False

    return Counter()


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
    parser.add_argument("--screenshot", metavar="OUT.png",
                        help="save the window 3 times during the fit (OUT.png, OUT-2.png, OUT-3.png)")
    parser.add_argument("--item", type=int, default=0, help="index of the item to fit (default 0)")
    parser.add_argument("--busy", action="store_true", help="keep another core busy with a second process")
    parser.add_argument("--thread", action="store_true", help="fit in a thread of the window's process (as before)")
    parser.add_argument("--cold", action="store_true", help="no stored fit first: Live starts from the keypoints")
    parser.add_argument("--fitted", metavar="DIR", help="keep the fitted project in DIR and start from it next time"
                        " (the stored fit takes minutes)")
    parser.add_argument("--profile", metavar="OUT.prof", help="cProfile the window's process during the fit")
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

    from PySide6.QtCore import QEventLoop, QSettings
    from PySide6.QtWidgets import QApplication

    from contactlab.app.main_window import MainWindow

    app = QApplication.instance() or QApplication([])
    with tempfile.TemporaryDirectory() as tmp:
        project = fitted_copy(Path(tmp) / "project", args)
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
            time.sleep(0.005)
        window.live.warm()  # what switching Live on does: the fit process loads its body model, once
        ready = getattr(window.fitting.live_fit.worker, "ready", None)
        if ready is not None:
            while not ready.is_set():
                app.processEvents()
                time.sleep(0.005)
        window.open_item(project.items()[args.item].id)
        window.set_camera_preset("front")
        app.processEvents()
        window.actions["live_fit"].trigger()
        probe = Probe(window)
        finished: list = []
        window.fitting.live_fit.finished.connect(finished.append)
        profiler = None
        if args.profile:
            import cProfile

            profiler = cProfile.Profile(time.process_time)  # CPU time: the load does not inflate it
            profiler.enable()
        # The second click adds the correspondence; Live restarts the fit from the stored fit.
        clicked = click_correspondence(app, window)
        start = time.perf_counter()
        shots = [(at, screenshot_name(args.screenshot, k)) for k, at in enumerate(SHOT_UPDATES)] if args.screenshot \
            else []
        while not finished and time.perf_counter() - start < 600:
            app.processEvents(QEventLoop.ProcessEventsFlag.WaitForMoreEvents)  # the probe's timer wakes it
            if shots and len(probe.updates) >= shots[0][0]:
                window.screenshot().save(shots.pop(0)[1], "PNG")
        end = time.perf_counter()
        if profiler is not None:
            profiler.disable()
            profiler.dump_stats(args.profile)
        report(probe, clicked, end, finished)
        window.close()
        project.close()
    return 0


def screenshot_name(path: str, index: int) -> str:
    """OUT.png for the first screenshot, OUT-2.png, OUT-3.png for the next ones."""
    out = Path(path)
    return str(out if index == 0 else out.with_name(f"{out.stem}-{index + 1}{out.suffix}"))


def report(probe: Probe, clicked: float, end: float, finished: list) -> None:
    updates = [t for t in probe.updates if t >= clicked]
    renders = [t for t in probe.renders if t >= clicked]
    if not updates:
        print("no fit update arrived")
        return
    arrived = next((a for a in probe.arrivals if a[1] >= clicked), (float("nan"),) * 2)
    first_render = next((t for t in renders if t >= arrived[1]), float("nan"))  # the first frame renders in its slot
    steps = [t for t, i in zip(probe.updates, probe.iterations) if t >= clicked and i > 0]
    first_step_render = next((t for t in renders if steps and t >= steps[0]), float("nan"))
    cpu = [c for t, c in zip(probe.updates, probe.cpu) if t >= clicked]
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
    repaints = [t for t in probe.repaints if updates[0] <= t <= updates[-1]]
    print(f"scene view frames rendered: {len(rendered) / max(span, 1e-9):.1f} per s; window repaints:"
          f" {len(repaints) / max(len(updates) - 1, 1):.2f} per update")
    skipped = getattr(probe.window.live, "skipped", None)
    if skipped is not None:
        print(f"steps replaced by a newer one before their frame (skipped): {skipped}; before the window's event"
              f" loop took them: {probe.window.live.live_fit.worker.replaced}")
    start = "its start (the stored fit)" if probe.iterations[len(probe.updates) - len(updates)] == 0 else "a step"
    print(f"click to first fit update drawn, {start}: {1000 * (updates[0] - clicked):.0f} ms (update slot ran),"
          f" {1000 * (first_render - clicked):.0f} ms (scene frame rendered)")
    if steps:
        print(f"click to the first optimizer step drawn: {1000 * (first_step_render - clicked):.0f} ms")
    asked = next((t for t in probe.started if t >= clicked), float("nan"))
    print(f"  first update: click to the fit asked {1000 * (asked - clicked):.0f} ms, to posted by the fit process"
          f" {1000 * (arrived[0] - clicked):.0f} ms, taken by the window {1000 * (arrived[1] - clicked):.0f} ms")
    window_cpu = (cpu[-1] - cpu[0]) / max(len(cpu) - 1, 1)
    fit_cpu = candidate.metrics.get("cpu_seconds") if candidate is not None else None
    print(f"CPU: window process {1000 * window_cpu:.0f} ms per update"
          + (f", fit {1000 * fit_cpu / max(candidate.iterations, 1):.0f} ms per step" if fit_cpu else ""))
    slow = [s for t, s in zip(probe.updates, probe.slow) if t >= clicked]
    spent = {kind: [b - a for a, b, s in zip(cpu, cpu[1:], slow[1:]) if s == kind] for kind in (False, True)}
    print("  window CPU per update, up to it since the previous one: "
          + ", ".join(f"{len(spent[kind])} {name} {1000 * sum(spent[kind]) / max(len(spent[kind]), 1):.0f} ms"
                      for kind, name in ((False, "frames of the scene only"), (True, "slow passes (overlay,"
                                                                               " loss plot, status too)"))))
    print(f"longest event-loop stall between the first and last update: {1000 * max(gaps, default=0):.0f} ms"
          f" (timer every {TICK_MS} ms)")
    import os

    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


def window_rate_cap() -> float:
    from contactlab.workbench.live import MAX_RATE_HZ

    return MAX_RATE_HZ


if __name__ == "__main__":
    raise SystemExit(main())
