"""Throughput of ``contactlab fit`` with --workers 1, --workers 2 and --ray on a local
two-CPU Ray; Ray's overhead per pair; a projection of a FlickrCI3D-sized project.

    python benchmarks/bench_cluster.py [--pairs 6] [--project PATH] [--cores 1,2,8,32,128]

Builds a project of ``--pairs`` synthetic scenes (one pair each; or copies
``--project``), fits a fresh copy of it three ways and prints, per way, the
wall time of the whole command (model loads and Ray start included), pairs
per second, and the fitter's own mean seconds per pair. ``--workers 1`` and
``--workers 2`` run the command line (``contactlab.cli.main``) in this
process; the Ray run calls :func:`contactlab.fit.cluster.fit_on_ray` as the
command line does, to see its tasks. Ray's overhead per pair is the idle time
a worker spends between the end of one task and the start of its next while
tasks are waiting (result return, scheduling, argument transfer), as a
percentage of the mean fit. The projection: 14,081 pairs x (mean CPU seconds
of a fit + Ray's overhead) / N cores + the measured start-up (Ray start and
model load); CPU seconds, because on a shared machine a fit's wall time
counts the other processes' turns on the core too.
The store contents of the three ways are compared at the end.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

FLICKRCI3D_PAIRS = 14_081


def _load() -> str:
    return "load average " + " ".join(f"{v:.2f}" for v in os.getloadavg())


def _make_project(folder: Path, pairs: int, source: str | None) -> None:
    if source:
        shutil.copytree(source, folder)
        return
    from contactlab.cli import main

    assert main(["synth", str(folder), "--scenes", str(pairs)]) == 0


def _fits(folder: Path) -> dict[int, dict]:
    from contactlab.io.store import Project

    with Project.open(folder) as project:
        return {f.pair_id: f for f in project.all_fits("fit")}


def _run_cli(folder: Path, workers: int) -> float:
    from contactlab.cli import main

    start = time.perf_counter()
    assert main(["fit", str(folder), "--workers", str(workers)]) == 0
    return time.perf_counter() - start


def _run_ray(folder: Path, cpus: int):
    from contactlab.cli.fit import _jobs, store_result
    from contactlab.fit.cluster import fit_on_ray
    from contactlab.io.store import Project

    start = time.perf_counter()
    with Project.open(folder) as project:
        report = fit_on_ray(_jobs(project, None), lambda result: store_result(project, result), num_cpus=cpus)
    return time.perf_counter() - start, report


def _gaps(report) -> list[float]:
    """Idle seconds of each worker between consecutive tasks (tasks were always waiting:
    the driver keeps twice the CPUs in flight)."""
    gaps = []
    by_worker: dict[tuple, list] = {}
    for outcome in report.outcomes:
        by_worker.setdefault((outcome.host, outcome.pid), []).append(outcome)
    for outcomes in by_worker.values():
        outcomes.sort(key=lambda o: o.started)
        gaps += [b.started - a.finished for a, b in zip(outcomes, outcomes[1:])]
    return gaps


def _max_difference(a: dict, b: dict) -> float:
    worst = 0.0
    for pair, fit in a.items():
        for person, params in fit.params.items():
            for key, value in params.items():
                if isinstance(value, (list, float, int)) and not isinstance(value, bool):
                    other = np.asarray(b[pair].params[person][key], float)
                    worst = max(worst, float(np.max(np.abs(np.asarray(value, float) - other))))
    return worst


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=6, help="synthetic scenes (one pair each)")
    parser.add_argument("--project", help="copy this project instead of making a synthetic one")
    parser.add_argument("--cores", default="1,2,8,32,128", help="core counts of the projection")
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cores, {_load()}")
    root = Path(tempfile.mkdtemp(prefix="bench-cluster-"))
    try:
        base = root / "base"
        _make_project(base, args.pairs, args.project)
        runs, rows = {}, []
        for label, workers in (("--workers 1", 1), ("--workers 2", 2), ("--ray (2 CPUs)", None)):
            folder = root / label.split()[0].strip("-") / str(workers)
            shutil.copytree(base, folder)
            if workers is None:
                wall, report = _run_ray(folder, 2)
            else:
                wall = _run_cli(folder, workers)
            runs[label] = _fits(folder)
            fit_seconds = [f.metrics["seconds"] for f in runs[label].values()]
            rows.append((label, len(fit_seconds), wall, len(fit_seconds) / wall, float(np.mean(fit_seconds))))
            print(f"  {label:15s} {len(fit_seconds)} pairs in {wall:6.1f} s: {rows[-1][3]:.3f} pairs/s, "
                  f"fit {rows[-1][4]:.2f} s per pair ({_load()})", flush=True)

        gaps = _gaps(report)
        fit = float(np.mean([o.seconds for o in report.outcomes]))
        cpu = float(np.mean([o.cpu_seconds for o in report.outcomes]))
        gap = float(np.mean(gaps)) if gaps else float("nan")
        warm = max(node["seconds"] for node in report.nodes)
        print(f"Ray: start-up {report.startup_seconds:.1f} s (local Ray start {report.startup_seconds - warm:.1f} s, "
              f"warm-up model load {warm:.1f} s), "
              f"{report.worker_processes} worker processes, body model loaded {report.model_loads} times "
              f"for {len(report.outcomes)} tasks")
        print(f"Ray overhead per pair: {gap * 1000:.1f} ms between tasks on a worker "
              f"(median {np.median(gaps) * 1000:.1f} ms, max {max(gaps) * 1000:.1f} ms over {len(gaps)} gaps) "
              f"= {gap / fit * 100:.2f} % of a {fit:.2f} s fit here, {gap / cpu * 100:.2f} % of its {cpu:.2f} CPU-s "
              f"(target <= 5 %)")
        ref = runs["--workers 1"]
        for label in ("--workers 2", "--ray (2 CPUs)"):
            print(f"store contents {label} vs --workers 1: {len(runs[label])} vs {len(ref)} fits, "
                  f"largest parameter difference {_max_difference(ref, runs[label]):.2e}")

        per_pair = cpu + gap
        print(f"projection for a FlickrCI3D-sized project ({FLICKRCI3D_PAIRS:,} pairs): {cpu:.2f} CPU-s per fit "
              f"(the fit's cost on a core of its own; {fit:.2f} s wall per fit on this shared machine) + "
              f"{gap * 1000:.0f} ms Ray overhead per pair, / N cores, + {report.startup_seconds:.0f} s start-up:")
        for cores in (int(c) for c in args.cores.split(",")):
            hours = (FLICKRCI3D_PAIRS * per_pair / cores + report.startup_seconds) / 3600
            print(f"  {cores:4d} cores: {hours:7.2f} h")
        print(f"machine at the end: {_load()}")
    finally:
        shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
