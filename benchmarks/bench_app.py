"""Benchmarks of the annotation window (needs a display: run under xvfb-run).

Prints: launch times with a warm cache (a fresh process, from start to the
event loop running, to the first item shown and pickable, drawn from the
cached neutral mesh, and to its stored fits drawn once the body model has
loaded in the background), pick-to-highlight
latency (a click on a pick view until its recoloured frame is rendered,
targets under 50 ms), reaction times (edit, mirror, swap, undo, redo until
every view is redrawn, target <= 50 ms; contact suggestions; the review table
computed once per fit, <= 300 ms, then kept), and resident memory after
browsing 200 items. ``--quick`` skips the launch runs and the browsing.
``--photo`` times only the real 30-person photo of the FlickrCI3D sample
(``../shared``, imported as a user would: the signature with its images, then
the OpenPose keypoints): item switch (target <= 150 ms), pair switch (<= 100
ms) and a keypoint drag on the image view (>= 30 frames per second).
``--profile`` adds a CPU profile of each reaction (pick, item and pair switch,
class, mirror, swap, undo, redo): where its time goes, Python or VTK's
``Render`` (software GL) or Qt's event loop (painting, composing the windows).

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python benchmarks/bench_app.py [--quick | --photo] [--profile]
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

from measure import rss_mb

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

LAUNCH_SCRIPT = textwrap.dedent("""
    import time
    start = time.perf_counter()
    import sys
    from PySide6.QtCore import QSettings, QTimer
    from PySide6.QtWidgets import QApplication
    from contactlab.app.main_window import MainWindow
    from contactlab.io.store import Project
    app = QApplication([])
    window = MainWindow(Project.open(sys.argv[1]), QSettings(sys.argv[2], QSettings.Format.IniFormat), quiet=True)
    times = {}
    window.item_visible.connect(lambda _i: times.setdefault("visible", time.perf_counter() - start))
    window.item_shown.connect(lambda _i: (times.setdefault("shown", time.perf_counter() - start), app.quit()))
    window.load_failed.connect(lambda m: (print("failed", m, flush=True), app.quit()))
    window.show()
    QTimer.singleShot(0, lambda: times.setdefault("loop", time.perf_counter() - start))  # event loop runs
    app.exec()
    print(times["loop"], times["visible"], times["shown"], flush=True)
    window.close()
""")


def bench_launch(folder: Path, settings: Path, runs: int = 5) -> list[tuple[float, float, float]]:
    """Seconds from process start to (the event loop running, the first item shown, its fits drawn)."""
    runs_out = []
    for _ in range(runs):
        out = subprocess.run([sys.executable, "-c", LAUNCH_SCRIPT, str(folder), str(settings)],
                             capture_output=True, text=True, env=os.environ.copy(), check=True)
        loop, visible, shown = (float(v) for v in out.stdout.strip().splitlines()[-1].split())
        runs_out.append((loop, visible, shown))
    return runs_out


def visible_faces(window, count: int) -> list[int]:
    """Faces on the front of the body (towards the front camera), spread over the torso."""
    import numpy as np

    vertices, faces = window.neutral, window.faces
    centers = vertices[faces].mean(axis=1)
    normals = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    front = np.flatnonzero((normals[:, 2] > 0) & (np.abs(centers[:, 0]) < 0.12) & (np.abs(centers[:, 1] - 0.1) < 0.3))
    return [int(f) for f in front[np.linspace(0, len(front) - 1, count).astype(int)]]


def bench_pick(window, app, clicks: int = 30) -> list[tuple[float, float]]:
    """Click alternately on A and B; time each click (wall, CPU ms) until its highlight is rendered."""
    from PySide6.QtCore import Qt
    from PySide6.QtTest import QTest

    times = []
    faces = visible_faces(window, clicks)
    for k, face in enumerate(faces):
        view = window.pick_a if k % 2 == 0 else window.pick_b
        pos = view.widget_position_of_face(face)
        start, cpu = time.perf_counter(), time.process_time()
        PROFILES.run("pick", lambda: QTest.mouseClick(view.plotter, Qt.MouseButton.LeftButton, pos=pos))
        times.append(((time.perf_counter() - start) * 1000, (time.process_time() - cpu) * 1000))
        app.processEvents()
    return times


def timed_cpu(app, action) -> tuple[float, float]:
    """(wall, CPU) milliseconds of ``action`` and the events it caused (CPU: less sensitive to the load): two
    passes of the event loop, the second painting the frames the first rendered (else they count in the next
    action's time)."""
    wall, cpu = time.perf_counter(), time.process_time()
    action()
    app.processEvents()
    app.processEvents()
    return (time.perf_counter() - wall) * 1000, (time.process_time() - cpu) * 1000


class Profiles:
    """With ``--profile``: a CPU-time profile of each named reaction, printed as its costliest functions
    (Python, VTK's ``Render`` and Qt's event loop) after the figures; without it, no cost."""

    def __init__(self, on: bool) -> None:
        import cProfile

        self.on, self._make, self.profiles = on, (lambda: cProfile.Profile(time.process_time)), {}

    def run(self, name: str, action):
        if not self.on:
            return action()
        profile = self.profiles.setdefault(name, self._make())
        profile.enable()
        try:
            return action()
        finally:
            profile.disable()

    def print(self, top: int = 14) -> None:
        import io
        import pstats

        for name, profile in self.profiles.items():
            out = io.StringIO()
            pstats.Stats(profile, stream=out).sort_stats("tottime").print_stats(top)
            body = out.getvalue()
            print(f"--- profile of {name} (CPU seconds, all runs) ---\n" + body[body.find("ncalls"):].rstrip())


PROFILES = Profiles("--profile" in sys.argv)


def timed(app, action, repeat: int = 1) -> float:
    """Milliseconds from triggering ``action`` until the events it caused (redraws included) are processed."""
    start = time.perf_counter()
    for _ in range(repeat):
        action()
        app.processEvents()
    return (time.perf_counter() - start) * 1000 / repeat


def bench_reactions(window, app, rounds: int = 10) -> tuple[dict[str, list[tuple[float, float]]], dict[str, int]]:
    """Reaction times (wall, CPU ms) of the edits the annotator makes most, each until the views are redrawn, and how many
    3D views each redraws (the software-GL renders: the part of a reaction that does not depend on load)."""
    a = window.actions
    out: dict[str, list[tuple[float, float]]] = {name: [] for name in ("class", "mirror", "swap", "undo", "redo")}
    renders: dict[str, list[int]] = {name: [] for name in out}
    drawn = []
    for view in window.drawing.views:  # count each view's frames
        view.render = lambda v=view, render=view.render: (drawn.append(v), render())[1]
    steps = (("class", lambda k: a[f"class_{k % 2}"]), ("mirror", lambda k: a["mirror"]), ("swap", lambda k: a["swap"]),
             ("undo", lambda k: a["undo"]), ("redo", lambda k: a["redo"]))
    for k in range(rounds):
        for name, action in steps:
            drawn.clear()
            out[name].append(PROFILES.run(name, lambda: timed_cpu(app, action(k).trigger)))
            renders[name].append(len(drawn))
    for view in window.drawing.views:
        del view.render
    return out, {name: max(counts) for name, counts in renders.items()}


def wait_for(app, done, timeout_s: float = 300.0) -> None:
    end = time.perf_counter() + timeout_s
    while not done():
        if time.perf_counter() > end:
            raise TimeoutError("the window did not answer in time")
        app.processEvents()
        time.sleep(0.001)


def bench_review(folder: Path, settings: Path, model, app) -> tuple[float, float, float, float]:
    """On a synthetic scene with keypoints, fitted by `contactlab fit` (which measures each fit and stores the
    measures with it): contact suggestions (G), then review mode's table: ms the first time the fit is
    reviewed (a new window, nothing in memory), after leaving and re-entering review mode (kept in memory),
    and in another new window; then, as a project fitted before measures were stored, the first review
    that measures the fit (and stores the measures)."""
    from PySide6.QtCore import QSettings

    from contactlab.app.main_window import MainWindow
    from contactlab.io.store import Project
    from contactlab.synth.project import write_scene
    from contactlab.synth.scene import generate_scene

    with Project.create(folder) as project:
        write_scene(project, generate_scene(model, "handshake", 1))
    start = time.perf_counter()
    subprocess.run([str(Path(sys.executable).with_name("contactlab")), "fit", str(folder), "--workers", "1"],
                   check=True, capture_output=True)
    fitted_s = time.perf_counter() - start
    project = Project.open(folder)
    times = []
    for round_ in range(3):
        if round_ == 2:
            with project._tx(write=True) as cur:  # a project fitted before measures were kept with each fit
                cur.execute("DELETE FROM fit_measures")
        window = MainWindow(project, QSettings(str(settings), QSettings.Format.IniFormat), quiet=True)
        shown, ready = [], []
        window.item_shown.connect(shown.append)
        window.review.ready.connect(lambda: ready.append((time.perf_counter(), time.process_time())))
        window.resize(1600, 950)
        window.show()
        wait_for(app, lambda: shown)
        if round_ == 0:
            times.append(timed(app, window.actions["suggest_contacts"].trigger))
        start = time.perf_counter(), time.process_time()
        window.actions["review_mode"].trigger()
        wait_for(app, lambda: ready)
        times.append(tuple((end - begun) * 1000 for end, begun in zip(ready[-1], start)))
        if round_ == 0:
            window.actions["review_mode"].trigger()  # off, then on again: kept in memory
            app.processEvents()
            start = time.perf_counter(), time.process_time()
            window.actions["review_mode"].trigger()
            wait_for(app, lambda: len(ready) > 1)
            times.append(tuple((end - begun) * 1000 for end, begun in zip(ready[-1], start)))
        window.close()
    project.close()
    suggest, first, again, other, unmeasured = times
    print(f"review table of a fit stored without measures: {unmeasured[0]:.0f} ms ({unmeasured[1]:.0f} CPU) the first "
          f"time (measured then, and stored); `contactlab fit` of the scene took {fitted_s:.1f} s; load average "
          f"{os.getloadavg()[0]:.1f}")
    return first, again, other, suggest


SAMPLE = REPO.parent / "shared" / "fixtures" / "flickrci3d-signatures-sample"
CROWDED = "girls_250416"  # the 30-person photo


def import_sample(folder: Path) -> None:
    """The real sample as a user imports it: the signature with its images, then the OpenPose keypoints."""
    from contactlab.io.store import Project
    from contactlab.workbench.jobs import run_import

    Project.create(folder).close()
    quiet = lambda *_args: None  # noqa: E731
    run_import(folder, SAMPLE / "interaction_contact_signature.json", "flickrci3d", SAMPLE / "images", False, quiet)
    run_import(folder, SAMPLE / "keypoints", "openpose", None, False, quiet)


def drag_keypoint(window, app, steps: int = 60) -> float | None:
    """Frames per second of a keypoint dragged on the image view (mouse events, each frame painted)."""
    from PySide6.QtCore import QEvent, QPointF, Qt
    from PySide6.QtGui import QMouseEvent

    view = window.image_view
    person = window.item.person(window.controller.annotation.person_a)
    if person is None or person.keypoints is None or not hasattr(view, "keypoint_at"):
        return None
    import numpy as np

    keypoints = np.asarray(person.keypoints, dtype=float)
    joint = int(np.argmax(keypoints[:, 2]))
    start = view.scene_to_widget(*keypoints[joint, :2])
    viewport = view.viewport()

    def send(kind, pos, buttons):
        event = QMouseEvent(kind, QPointF(pos), QPointF(viewport.mapToGlobal(pos)), Qt.MouseButton.LeftButton,
                            buttons, Qt.KeyboardModifier.NoModifier)
        app.sendEvent(viewport, event)

    send(QEvent.Type.MouseButtonPress, start, Qt.MouseButton.LeftButton)
    app.processEvents()
    began, cpu = time.perf_counter(), time.process_time()
    for k in range(1, steps + 1):
        pos = start + type(start)(k % 20, k % 15)
        send(QEvent.Type.MouseMove, pos, Qt.MouseButton.LeftButton)
        app.processEvents()  # Qt paints the changed part of the view: the frame the annotator sees
    seconds, cpu = time.perf_counter() - began, time.process_time() - cpu
    send(QEvent.Type.MouseButtonRelease, pos, Qt.MouseButton.NoButton)
    app.processEvents()
    return steps / seconds, steps / cpu


def bench_photo(folder: Path, settings: Path, app) -> None:
    """Item switch, pair switch and keypoint drag on the 30-person photo of the real sample."""
    from PySide6.QtCore import QSettings

    from contactlab.app.main_window import MainWindow
    from contactlab.io.store import Project

    if not SAMPLE.is_dir():
        print(f"photo: skipped ({SAMPLE} is absent)")
        return
    import_sample(folder)
    project = Project.open(folder)
    window = MainWindow(project, QSettings(str(settings), QSettings.Format.IniFormat), quiet=True)
    shown = []
    window.item_shown.connect(shown.append)
    window.resize(1600, 950)
    window.show()
    wait_for(app, lambda: shown)
    crowded = project.item_by_name(CROWDED).id
    other = next(i.id for i in project.items() if i.id != crowded)
    items, pairs = [], []
    for _ in range(8):
        window.open_item(other)
        app.processEvents()
        items.append(PROFILES.run("item switch", lambda: timed_cpu(app, lambda: window.open_item(crowded))))
    for _ in range(12):
        pairs.append(PROFILES.run("pair switch", lambda: timed_cpu(app, window.actions["next_pair"].trigger)))
    fps = drag_keypoint(window, app)
    persons = len(window.item.persons)

    def median(rows, k):
        return statistics.median(row[k] for row in rows)

    print(f"30-person photo ({persons} persons, {len(window.item.pairs)} pairs), wall (CPU) medians: item switch "
          f"{median(items, 0):.0f} ms ({median(items, 1):.0f} CPU; target <= 150), pair switch "
          f"{median(pairs, 0):.0f} ms ({median(pairs, 1):.0f} CPU; target <= 100), keypoint drag "
          + ("n/a" if fps is None else f"{fps[0]:.0f} frames/s ({fps[1]:.0f} per CPU second; target >= 30)")
          + f"; load average {os.getloadavg()[0]:.1f}")
    window.close()
    project.close()


def main() -> int:
    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication

    from contactlab.app.main_window import MainWindow
    from contactlab.body import load_body_model
    from tests.app_fixtures import build_project

    quick = "--quick" in sys.argv
    app = QApplication.instance() or QApplication([])
    with tempfile.TemporaryDirectory() as tmp:
        bench_photo(Path(tmp) / "photo", Path(tmp) / "photo.ini", app)
        if "--photo" in sys.argv:
            PROFILES.print()
            return 0
        folder, settings = Path(tmp) / "project", Path(tmp) / "settings.ini"
        model = load_body_model("anny")
        project = build_project(folder, model, num_items=20 if quick else 200, persons_per_item=2)
        if not quick:
            loops, visible, shown = zip(*bench_launch(folder, settings))
            print(f"launch (warm cache): event loop after median {statistics.median(loops):.2f} s, first item shown "
              f"and pickable after median {statistics.median(visible):.2f} s "
              f"(runs: {', '.join(f'{t:.2f}' for t in visible)}; target < 5 s), its fits drawn after median "
              f"{statistics.median(shown):.2f} s (runs: {', '.join(f'{t:.2f}' for t in shown)}); "
              f"load average {os.getloadavg()[0]:.1f}")
        window = MainWindow(project, QSettings(str(settings), QSettings.Format.IniFormat), quiet=True)
        shown = []
        window.item_shown.connect(shown.append)
        window.resize(1600, 950)
        window.show()
        while not shown:
            app.processEvents()
        window.set_camera_preset("front")
        picks = bench_pick(window, app)
        walls = [wall for wall, _cpu in picks]
        print(f"pick to highlight: median {statistics.median(walls):.1f} ms ({statistics.median(c for _w, c in picks):.1f}"
              f" CPU), max {max(walls):.1f} ms over {len(picks)} clicks (target < 50 ms)")
        reactions, renders = bench_reactions(window, app)
        print("reaction until every view is redrawn (target <= 50 ms): " + ", ".join(
            f"{name} median {statistics.median(w for w, _c in t):.0f} ms ({statistics.median(c for _w, c in t):.0f} "
            f"CPU, max {max(w for w, _c in t):.0f}, {renders[name]} 3D views redrawn)" for name, t in reactions.items())
            + f"; {len(window.controller.annotation.correspondences)} correspondences, load average "
              f"{os.getloadavg()[0]:.1f}")
        PROFILES.print()
        if not quick:
            browse(window, app)
        window.close()
        project.close()
        first, again, disk, suggest = bench_review(Path(tmp) / "scene", settings, model, app)
        print(f"review table, wall (CPU) ms: {first[0]:.0f} ({first[1]:.0f}) the first time for a fit of `contactlab "
              f"fit` (measures stored with the fit), then {again[0]:.0f} ({again[1]:.0f}) kept in memory and "
              f"{disk[0]:.0f} ({disk[1]:.0f}) in another new window (target <= 300 ms); contact suggestions "
              f"{suggest:.0f} ms; load average {os.getloadavg()[0]:.1f}")
    return 0


def browse(window, app) -> None:
    """Resident memory and time per item over 200 items."""
    if True:
        before = rss_mb()
        start = time.perf_counter()
        for _ in range(199):
            window.step_item(1)
            app.processEvents()
        browse = time.perf_counter() - start
        print(f"browsing 200 items: {browse / 199 * 1000:.0f} ms per item; resident memory "
              f"{before:.0f} MB before, {rss_mb():.0f} MB after")


if __name__ == "__main__":
    sys.exit(main())
