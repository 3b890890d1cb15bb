"""``contactlab fit --ray``: fits as Ray tasks on a local two-CPU Ray (real Ray, real fits).

Each test starts its own local Ray (through :func:`contactlab.fit.cluster.fit_on_ray`
or the command line) and checks afterwards that it is shut down and that no
Ray process is left running. The project is four synthetic scenes, one pair
each; the job runners that log, kill and fail live in tests/cluster_tasks.py.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from contactlab.cli.fit import _jobs, store_result  # noqa: E402
from contactlab.fit.cluster import ATTEMPTS, ClusterReport, fit_on_ray, job_name  # noqa: E402
from contactlab.io.store import Project  # noqa: E402

pytestmark = pytest.mark.slow
TESTS = Path(__file__).resolve().parent
CONTACTLAB = Path(sys.executable).with_name("contactlab")


def _ray_processes() -> dict[int, str]:
    """Processes of a local Ray started by contactlab: its head processes name our
    temp folder; its workers and agents are ``ray::...`` children of this process's tree."""
    found = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            cmdline = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if "contactlab-ray-" in cmdline or cmdline.startswith("ray::"):
            found[int(entry)] = cmdline[:120]
    return found


@pytest.fixture(autouse=True)
def no_ray_left():
    before = set(_ray_processes())
    yield
    assert not ray.is_initialized(), "Ray is still initialised after the test"
    deadline = time.monotonic() + 30
    while True:
        left = {pid: cmd for pid, cmd in _ray_processes().items() if pid not in before}
        if not left or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    assert not left, f"Ray processes left running: {left}"


@pytest.fixture(scope="module")
def synth_project(tmp_path_factory, anny) -> Path:
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.synth.project import write_scene
    from contactlab.synth.scene import generate_scene

    folder = tmp_path_factory.mktemp("cluster") / "synth4"
    scheme = load_region_scheme("anny")
    with Project.create(folder) as project:
        for seed, kind in enumerate(("hug", "handshake", "hand_on_shoulder", "holding_hands")):
            write_scene(project, generate_scene(anny, kind, seed, scheme=scheme, render=False))
    return folder


@pytest.fixture
def project_copy(synth_project, tmp_path) -> Path:
    folder = tmp_path / "project"
    shutil.copytree(synth_project, folder)
    return folder


@pytest.fixture
def attempt_log(tmp_path, monkeypatch) -> Path:
    """A log folder for tests/cluster_tasks.py, and tests/ on the workers' path
    (a local Ray's workers inherit the driver's environment)."""
    folder = tmp_path / "log"
    folder.mkdir()
    monkeypatch.setenv("CONTACTLAB_CLUSTER_LOG", str(folder))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in (str(TESTS), os.environ.get("PYTHONPATH")) if p))
    return folder


def _entries(folder: Path) -> list[dict]:
    path = folder / "log.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def _fits_per_pair(folder: Path) -> dict[int, list]:
    with Project.open(folder) as project:
        return {pair.id: project.fits(pair.id, kind="fit") for pair in project.pairs()}


def _run(folder: Path, **options) -> ClusterReport:
    import cluster_tasks

    with Project.open(folder) as project:
        jobs = _jobs(project, None)
        return fit_on_ray(jobs, lambda result: store_result(project, result), num_cpus=2,
                          run_job=cluster_tasks.logged_run, worker_init=cluster_tasks.logged_init, **options)


def test_killed_worker_is_retried_failed_job_skipped_model_loaded_once_per_worker(project_copy, attempt_log,
                                                                                   monkeypatch):
    with Project.open(project_copy) as project:
        names = [job_name(job) for job in _jobs(project, None)]
    killed, failing = names[0], names[1]
    monkeypatch.setenv("CONTACTLAB_CLUSTER_KILL", killed)
    monkeypatch.setenv("CONTACTLAB_CLUSTER_FAIL", failing)

    report = _run(project_copy)

    log = _entries(attempt_log)
    attempts = [e["job"] for e in log if e["kind"] == "attempt"]
    assert attempts.count(killed) == 2 and (attempt_log / "killed").exists()
    assert attempts.count(failing) == ATTEMPTS
    assert list(report.failed) == [failing] and "planned failure" in report.failed[failing]
    fits = _fits_per_pair(project_copy)
    with Project.open(project_copy) as project:
        pair_of = {job_name(job): job.pair_id for job in _jobs(project, None)}
    assert fits[pair_of[failing]] == []
    assert all(len(fits[pair_of[n]]) == 1 for n in names if n != failing), "each other job lands exactly once"
    assert report.stored == len(names) - 1
    killed_pid = int((attempt_log / "killed").read_text())
    assert killed_pid not in {o.pid for o in report.outcomes}, "the killed job's result came from another worker"

    # The body model is built once per worker process, never per task: Ray reuses workers.
    builds = [e["pid"] for e in log if e["kind"] == "build"]
    assert len(builds) == len(set(builds)), f"a worker built the model twice: {builds}"
    assert set(builds) == {e["pid"] for e in log if e["kind"] == "init"}
    assert all(e["model_cached"] for e in log if e["kind"] == "attempt")
    assert len(attempts) > len(set(builds)), "tasks ran on reused workers"


def test_cancel_keeps_finished_fits_and_cancels_the_rest(project_copy, attempt_log):
    interrupted = []

    def ctrl_c_after_first_result():
        if not interrupted:
            interrupted.append(True)
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt) as caught:
        _run(project_copy, progress=ctrl_c_after_first_result)
    report = caught.value.args[0]
    assert isinstance(report, ClusterReport)
    assert report.stored >= 1 and report.cancelled >= 1
    assert report.stored + report.cancelled + len(report.failed) == report.total == 4
    fits = _fits_per_pair(project_copy)
    assert sum(len(f) for f in fits.values()) == report.stored
    assert all(len(f) <= 1 for f in fits.values())
    done = [e["job"] for e in _entries(attempt_log) if e["kind"] == "done"]
    assert len(done) <= report.stored + 1, "cancelled tasks did not run to the end"


def _params(folder: Path) -> dict[int, dict]:
    return {pair: fits[0].params for pair, fits in _fits_per_pair(folder).items() if len(fits) == 1}


def _assert_same_params(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for pair in a:
        assert a[pair].keys() == b[pair].keys()
        for person in a[pair]:
            for key, value in a[pair][person].items():
                if isinstance(value, (list, float, int)) and not isinstance(value, bool):
                    np.testing.assert_allclose(np.asarray(value, float), np.asarray(b[pair][person][key], float),
                                               atol=1e-5, err_msg=f"pair {pair} person {person} {key}")


def test_same_store_contents_with_workers_1_workers_2_and_ray(synth_project, tmp_path):
    results = {}
    for label, options in (("workers1", ["--workers", "1"]), ("workers2", ["--workers", "2"]),
                           ("ray", ["--ray", "--workers", "2"])):
        folder = tmp_path / label
        shutil.copytree(synth_project, folder)
        with Project.open(folder) as project:
            for pair in [p.id for p in project.pairs()[2:]]:  # two pairs are enough here
                project.delete_pair(pair)
        run = subprocess.run([str(CONTACTLAB), "fit", str(folder), *options], capture_output=True, text=True,
                             timeout=900)
        assert run.returncode == 0, run.stderr[-2000:]
        results[label] = _params(folder)
        assert len(results[label]) == 2, f"{label}: every pair fitted once"
    _assert_same_params(results["workers1"], results["workers2"])
    _assert_same_params(results["workers1"], results["ray"])


def test_package_works_without_ray_and_says_how_to_get_it(project_copy):
    folder = project_copy
    code = (
        "import sys; sys.modules['ray'] = None\n"  # as if ray were not installed
        "import contactlab.fit.cluster\n"
        "from contactlab.cli import main\n"
        f"sys.exit(main(['fit', {str(folder)!r}, '--ray']))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 1, run.stderr[-2000:]
    assert "pip install 'contactlab[ray]'" in run.stderr
    assert _fits_per_pair(folder) and not any(_fits_per_pair(folder).values())
