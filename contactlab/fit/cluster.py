"""Fit a project's jobs as Ray tasks, on a running cluster or a local Ray started for the run.

``contactlab fit PROJECT --ray [ADDRESS]`` calls :func:`fit_on_ray`: every
job (made by :mod:`contactlab.fit.jobs`, treated here as opaque picklable
data) becomes a task of one CPU. Results stream back to the driver, which
hands each to ``store`` as it arrives, so the SQLite store is only ever
written by one process. Each worker process runs ``worker_init`` (one torch
thread, body model loaded) once, before its first task: Ray reuses worker
processes, so the model is loaded once per worker, not once per task.

A task whose worker dies, or whose fit raises, is tried once more
(``ATTEMPTS`` in all); a job that fails every attempt is reported by name
and skipped. Ctrl+C stores what has already finished, cancels the rest and
re-raises. Before the jobs, one warm-up task per node loads the body model,
so a node with a cold Anny cache builds it once instead of in every worker
at the same time.

``ray`` is imported only inside these functions: the package works without
it (``pip install contactlab[ray]`` adds it).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
import socket
import sys
import tempfile
import time
from typing import Any, Callable, Iterable, Iterator

ATTEMPTS = 2
"""Tries per job: the first, and one retry after a dead worker or an exception."""

_worker_ready = False  # per worker process: worker_init has run here


@dataclasses.dataclass
class TaskOutcome:
    """What one task sends back: the job's result and where and how it ran."""

    result: Any
    pid: int
    host: str
    initialised: bool  # this task ran worker_init (the first task of its worker process)
    seconds: float  # the job alone, without worker_init
    cpu_seconds: float  # CPU time of the job's process meanwhile (the fit's cost on a core of its own)
    started: float  # wall clock (time.time) when the task began, worker_init included
    finished: float  # wall clock when the job returned


@dataclasses.dataclass
class ClusterReport:
    """How a run went: stored results, jobs that failed every attempt, cancelled jobs."""

    total: int
    stored: int = 0
    failed: dict[str, str] = dataclasses.field(default_factory=dict)  # job name -> last error
    cancelled: int = 0
    outcomes: list[TaskOutcome] = dataclasses.field(default_factory=list)
    nodes: list[dict[str, Any]] = dataclasses.field(default_factory=list)  # the warm-up of each node
    seconds: float = 0.0  # the whole run
    startup_seconds: float = 0.0  # starting or joining Ray, and the warm-up

    @property
    def worker_processes(self) -> int:
        return len({(o.host, o.pid) for o in self.outcomes} | {(n["host"], n["pid"]) for n in self.nodes})

    @property
    def model_loads(self) -> int:
        """Times worker_init (which loads the body model) ran: warm-ups and first tasks."""
        return len(self.nodes) + sum(o.initialised for o in self.outcomes)


def job_name(job: Any) -> str:
    """The name a job is reported by: its ``entry`` (``item_pair``) or ``name``, else its repr."""
    for attribute in ("entry", "name", "item_name"):
        value = getattr(job, attribute, None)
        if value:
            return str(value)
    return repr(job)[:80]


def _ensure_worker_ready(worker_init: Callable[[], None] | None) -> bool:
    global _worker_ready
    if _worker_ready:
        return False
    if worker_init is not None:
        worker_init()
    _worker_ready = True
    return True


def _fit_task(job: Any, run_job: Callable[[Any], Any], worker_init: Callable[[], None] | None) -> TaskOutcome:
    """The body of one Ray task (runs in a worker process)."""
    started = time.time()
    initialised = _ensure_worker_ready(worker_init)
    start, cpu_start = time.perf_counter(), time.process_time()
    result = run_job(job)
    seconds, cpu_seconds = time.perf_counter() - start, time.process_time() - cpu_start
    return TaskOutcome(result, os.getpid(), socket.gethostname(), initialised, seconds, cpu_seconds, started,
                       time.time())


def _warm_up_task(worker_init: Callable[[], None] | None) -> dict[str, Any]:
    start = time.perf_counter()
    _ensure_worker_ready(worker_init)
    return {"host": socket.gethostname(), "pid": os.getpid(), "seconds": time.perf_counter() - start}


def _import_ray(local: bool):
    if local and "ray" not in sys.modules:
        # A Ray started for one run serves this machine only: bind it to loopback, not to the
        # machine's network address (Ray's switch for this is named after Windows and macOS,
        # where it is the default), and send no usage statistics.
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        import ray
    except ImportError:
        from contactlab.errors import ContactLabError

        raise ContactLabError("--ray needs Ray: pip install 'contactlab[ray]'", field="--ray") from None
    return ray


@contextlib.contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None) -> Iterator[Any]:
    """Connect to the cluster at ``address``, or start a local Ray of ``num_cpus`` CPUs
    (default: all cores) in a temporary folder of ours, without dashboard; shut it
    down (and remove the folder) afterwards. Yields the ``ray`` module."""
    ray = _import_ray(local=not address)
    temp_dir = None
    if address:
        # A local Ray's workers inherit the driver's environment; a cluster's do not.
        env = {k: os.environ[k] for k in ("CONTACTLAB_CACHE_DIR",) if k in os.environ}
        try:
            ray.init(address=address, runtime_env={"env_vars": env} if env else None)
        except ConnectionError as exc:
            from contactlab.errors import ContactLabError

            raise ContactLabError(f"cannot reach the Ray cluster at {address}: {exc}", field="--ray") from None
    else:
        temp_dir = tempfile.mkdtemp(prefix="contactlab-ray-")
        ray.init(num_cpus=num_cpus or os.cpu_count() or 1, include_dashboard=False, _temp_dir=temp_dir,
                 configure_logging=False)
    try:
        yield ray
    finally:
        ray.shutdown()
        if temp_dir is not None:
            shutil.rmtree(temp_dir, ignore_errors=True)


def warm_up_nodes(ray, worker_init: Callable[[], None] | None) -> list[dict[str, Any]]:
    """Run ``worker_init`` once on every alive node (one task pinned to each), and wait."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    task = ray.remote(_warm_up_task)
    refs = [task.options(num_cpus=1, scheduling_strategy=NodeAffinitySchedulingStrategy(node["NodeID"], soft=False))
            .remote(worker_init)
            for node in ray.nodes() if node.get("Alive") and node.get("Resources", {}).get("CPU", 0) >= 1]
    return ray.get(refs)


def fit_on_ray(jobs: Iterable[Any], store: Callable[[Any], None], *, address: str | None = None,
               num_cpus: int | None = None, run_job: Callable[[Any], Any] | None = None,
               worker_init: Callable[[], None] | None = None, progress: Callable[[], None] | None = None,
               warm_up: bool = True) -> ClusterReport:
    """Run ``run_job(job)`` for every job as a Ray task and ``store(result)`` each
    result in the driver as it arrives; ``progress()`` after each job that is done
    (stored or failed). Defaults: :func:`contactlab.fit.jobs.run_job` and
    :func:`~contactlab.fit.jobs.worker_init`. On KeyboardInterrupt the finished
    results are stored, the remaining tasks cancelled, and the interrupt re-raised
    with the report as its argument."""
    if run_job is None or worker_init is None:
        from contactlab.fit import jobs as fit_jobs

        run_job = run_job or fit_jobs.run_job
        worker_init = worker_init or fit_jobs.worker_init
    jobs = list(jobs)
    report = ClusterReport(total=len(jobs))
    if not jobs:
        return report
    start = time.perf_counter()
    with ray_session(address, num_cpus) as ray:
        if warm_up:
            report.nodes = warm_up_nodes(ray, worker_init)
        report.startup_seconds = time.perf_counter() - start
        _run_tasks(ray, jobs, store, run_job, worker_init, progress or (lambda: None), report)
    report.seconds = time.perf_counter() - start
    return report


def _run_tasks(ray, jobs, store, run_job, worker_init, progress, report: ClusterReport) -> None:
    task = ray.remote(_fit_task).options(num_cpus=1, max_retries=ATTEMPTS - 1, retry_exceptions=True)
    run_ref, init_ref = ray.put(run_job), ray.put(worker_init)
    # A bounded number of tasks in flight keeps each ray.wait short on a 14k-job
    # project and leaves little to cancel; twice the CPUs keeps every CPU busy.
    in_flight = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
    waiting = list(reversed(jobs))
    pending: dict[Any, Any] = {}

    def submit() -> None:
        while waiting and len(pending) < in_flight:
            job = waiting.pop()
            pending[task.remote(job, run_ref, init_ref)] = job

    def collect(ref, interrupted: bool = False) -> None:
        job = pending.pop(ref)
        try:
            outcome = ray.get(ref)
        except ray.exceptions.RayError as exc:
            if interrupted:  # Ctrl+C reached the workers too: the job was cancelled, not failed
                pending[ref] = job
                return
            report.failed[job_name(job)] = _reason(exc)
        else:
            store(outcome.result)
            report.stored += 1
            outcome.result = None  # stored: a 14k-job run need not keep every fit in memory
            report.outcomes.append(outcome)
        progress()

    try:
        submit()
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            collect(ready[0])
            submit()
    except KeyboardInterrupt as interrupt:
        with contextlib.suppress(KeyboardInterrupt):
            if pending:
                ready, _ = ray.wait(list(pending), num_returns=len(pending), timeout=0)
                for ref in ready:
                    collect(ref, interrupted=True)
        for ref in pending:
            ray.cancel(ref, force=True)
        report.cancelled = len(pending) + len(waiting)
        raise KeyboardInterrupt(report) from interrupt


def _reason(exc: Exception) -> str:
    cause = getattr(exc, "cause", None)
    text = str(cause) if cause is not None else str(exc)
    lines = [line for line in text.strip().splitlines() if line.strip()]
    return (lines[-1] if lines else type(exc).__name__)[:200]


def fit_command(jobs: list[Any], store: Callable[[Any], None], address: str | None, workers: int | None) -> int:
    """``contactlab fit PROJECT --ray [ADDRESS]``: :func:`fit_on_ray` with a progress bar
    over all jobs and a summary. Exit status: 0 when every job was stored, 1 when some
    job failed every attempt (each is named on stderr; the others are stored), 130 on
    Ctrl+C (the finished fits are kept)."""
    from tqdm import tqdm

    bar = tqdm(total=len(jobs), unit="job", desc="fitting", file=sys.stderr)
    try:
        report = fit_on_ray(jobs, store, address=address, num_cpus=workers, progress=lambda: bar.update(1))
    except KeyboardInterrupt as interrupt:
        bar.close()
        report = interrupt.args[0] if interrupt.args else None
        if not isinstance(report, ClusterReport):
            raise
        print(f"contactlab: interrupted: kept {report.stored} fits, cancelled {report.cancelled} jobs",
              file=sys.stderr)
        return 130
    bar.close()
    for name, reason in report.failed.items():
        print(f"contactlab: error: {name} failed {ATTEMPTS} times, skipped: {reason}", file=sys.stderr)
    print(f"stored {report.stored} of {report.total} fits in {report.seconds:.1f} s "
          f"({report.worker_processes} worker processes, body model loaded {report.model_loads} times)")
    return 1 if report.failed else 0
