"""Job runners for tests/test_cluster.py, imported in the Ray workers.

Each runs the real fit (:func:`contactlab.fit.jobs.run_job`) and logs every
attempt to ``$CONTACTLAB_CLUSTER_LOG`` (one JSON line each), so the test can
count what ran where. ``KILL_FIRST`` names a job whose first attempt kills its
own worker process (SIGKILL, as a crashed or pre-empted node would);
``ALWAYS_FAIL`` names a job that raises on every attempt. Importing the
module in a worker wraps the body model's builder, so every real model
build in that process is logged too.
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import contactlab.body as body
from contactlab.fit.cluster import job_name
from contactlab.fit.jobs import run_job, worker_init

KILL_FIRST = os.environ.get("CONTACTLAB_CLUSTER_KILL", "")
ALWAYS_FAIL = os.environ.get("CONTACTLAB_CLUSTER_FAIL", "")


def _log(kind: str, **fields) -> None:
    folder = os.environ.get("CONTACTLAB_CLUSTER_LOG")
    if folder:
        with open(Path(folder) / "log.jsonl", "a") as out:
            out.write(json.dumps({"kind": kind, "pid": os.getpid(), **fields}) + "\n")


def _count_builds() -> None:
    original = body._build
    if getattr(original, "counted", False):
        return

    def build(*args, **kwargs):
        _log("build")
        return original(*args, **kwargs)

    build.counted = True
    body._build = build


_count_builds()


def logged_init() -> None:
    _log("init")
    worker_init()


def logged_run(job):
    name = job_name(job)
    _log("attempt", job=name, model_cached=bool(body._loaded))
    if name == KILL_FIRST:
        marker = Path(os.environ["CONTACTLAB_CLUSTER_LOG"]) / "killed"
        if not marker.exists():
            marker.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
    if name == ALWAYS_FAIL:
        raise RuntimeError(f"planned failure of {name}")
    result = run_job(job)
    _log("done", job=name)
    return result
