"""Benchmarks of the annotation window (needs a display: run under xvfb-run).

Prints: launch times with a warm cache (a fresh process, from start to the
event loop running, to the first item shown and pickable, drawn from the
cached neutral mesh, and to its stored fits drawn once the body model has
loaded in the background), pick-to-highlight
latency (a click on a pick view until its recoloured frame is rendered,
targets under 50 ms), and resident memory after browsing 200 items.

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python benchmarks/bench_app.py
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


def rss_mb() -> float:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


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


def bench_pick(window, app, clicks: int = 30) -> list[float]:
    """Click alternately on A and B; time each click until its highlight is rendered."""
    from PySide6.QtCore import Qt
    from PySide6.QtTest import QTest

    times = []
    faces = visible_faces(window, clicks)
    for k, face in enumerate(faces):
        view = window.pick_a if k % 2 == 0 else window.pick_b
        pos = view.widget_position_of_face(face)
        start = time.perf_counter()
        QTest.mouseClick(view.plotter, Qt.MouseButton.LeftButton, pos=pos)
        times.append((time.perf_counter() - start) * 1000)
        app.processEvents()
    return times


def main() -> int:
    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication

    from contactlab.app.main_window import MainWindow
    from contactlab.body import load_body_model
    from tests.app_fixtures import build_project

    app = QApplication.instance() or QApplication([])
    with tempfile.TemporaryDirectory() as tmp:
        folder, settings = Path(tmp) / "project", Path(tmp) / "settings.ini"
        model = load_body_model("anny")
        project = build_project(folder, model, num_items=200, persons_per_item=2)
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
        print(f"pick to highlight: median {statistics.median(picks):.1f} ms, max {max(picks):.1f} ms "
              f"over {len(picks)} clicks (target < 50 ms)")
        before = rss_mb()
        start = time.perf_counter()
        for _ in range(199):
            window.step_item(1)
            app.processEvents()
        browse = time.perf_counter() - start
        print(f"browsing 200 items: {browse / 199 * 1000:.0f} ms per item; resident memory "
              f"{before:.0f} MB before, {rss_mb():.0f} MB after")
        window.close()
        project.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
