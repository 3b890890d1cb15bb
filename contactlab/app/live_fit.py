"""Live re-fitting: the fitter runs in a worker thread while the window stays responsive.

:class:`FitWorker` is a QThread that steps a :class:`~contactlab.fit.fitter.Fitter`
(one torch thread). Every request carries a *generation*; a newer request
restarts the running fit (warm-started from its current parameters when it is
the same pair) and the window drops any event of an older generation, so a
stale result never lands. Progress is coalesced in a one-slot mailbox: the
window always draws the newest step and is never flooded; the worker posts at
most :data:`MAX_RATE_HZ` times a second. :class:`LiveFit` is the window's
side: it numbers the requests and turns the worker's output into signals.
"""

from __future__ import annotations

import dataclasses
import threading
import time

import numpy as np
from PySide6.QtCore import QObject, QThread, Signal

MAX_RATE_HZ = 20.0


@dataclasses.dataclass(frozen=True)
class FitRequest:
    """One fit to run: the problem snapshot and what it belongs to."""

    generation: int
    pair_key: int
    person_ids: tuple[int, int]
    problem: object  # contactlab.fit.problem.FitProblem
    correspondences: tuple = ()


@dataclasses.dataclass(frozen=True)
class FitProgress:
    """One step worth drawing: its losses and copied vertices (2, V, 3), camera frame."""

    generation: int
    iteration: int
    stage: str
    losses: dict
    vertices: np.ndarray
    sent: float  # time.monotonic() when posted


@dataclasses.dataclass(frozen=True)
class FitCandidate:
    """A finished fit waiting to be kept or reverted."""

    generation: int
    pair_key: int
    person_ids: tuple[int, int]
    params: object  # BodyParams of the two persons (batch 2)
    metrics: dict
    vertices: np.ndarray
    reason: str
    iterations: int
    correspondences: tuple

    def params_by_person(self) -> dict[int, dict]:
        return {pid: self.params.select(p).to_dict() for p, pid in enumerate(self.person_ids)}


class FitWorker(QThread):
    """Runs fit requests one after another; see the module docstring."""

    progress_ready = Signal()  # the mailbox holds a new FitProgress
    finished_fit = Signal(int, object)  # generation, FitCandidate
    cancelled = Signal(int)
    failed = Signal(int, str)

    def __init__(self, model, config=None, max_rate_hz: float = MAX_RATE_HZ, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.model, self.config = model, config
        self.min_interval = 1.0 / max_rate_hz
        self._wake = threading.Condition()
        self._request: FitRequest | None = None
        self._cancelled_generation = -1
        self._stopping = False
        self._mail_lock = threading.Lock()
        self._mailbox: FitProgress | None = None
        self._region_vertices = None
        self._proxy = None

    # -- called from the GUI thread --------------------------------------------
    def submit(self, request: FitRequest) -> None:
        """Run ``request`` next; a running fit of an older generation gives way at its next step."""
        with self._wake:
            self._request = request
            self._wake.notify_all()

    def cancel(self, generation: int) -> None:
        """Stop the fit of ``generation`` (and any older one) before its next step."""
        with self._wake:
            self._cancelled_generation = max(self._cancelled_generation, generation)
            self._wake.notify_all()

    def stop(self, timeout_ms: int = 10_000) -> None:
        with self._wake:
            self._stopping = True
            self._wake.notify_all()
        self.wait(timeout_ms)

    def take_progress(self) -> FitProgress | None:
        """The newest progress posted since the last call (older ones were dropped)."""
        with self._mail_lock:
            progress, self._mailbox = self._mailbox, None
        return progress

    # -- worker thread ---------------------------------------------------------
    def run(self) -> None:  # noqa: D102
        import torch

        torch.set_num_threads(1)  # two threads are slower on a shared 2-core machine
        fitter, fitted_pair = None, None
        while True:
            request = self._next_request()
            if request is None:
                return
            try:
                fitter = self._fitter_for(request, fitter if fitted_pair == request.pair_key else None)
                interrupted = self._run_fit(fitter, request)
                fitted_pair = request.pair_key if interrupted else None  # only an interrupted fit goes on warm
            except Exception as exc:  # shown in the status bar; the worker keeps serving
                fitter, fitted_pair = None, None
                self.failed.emit(request.generation, str(exc))

    def _next_request(self) -> FitRequest | None:
        with self._wake:
            while self._request is None and not self._stopping:
                self._wake.wait()
            if self._stopping:
                return None
            request, self._request = self._request, None
            return request

    def _pending(self) -> bool:
        with self._wake:
            return self._stopping or self._request is not None

    def _is_cancelled(self, generation: int) -> bool:
        with self._wake:
            return self._cancelled_generation >= generation

    def _fitter_for(self, request: FitRequest, running):
        """A fitter on ``request``: the running one restarted (warm) for the same pair, else a new one."""
        from contactlab.fit.fitter import Fitter

        if running is not None:
            import dataclasses as dc

            running.restart(dc.replace(request.problem, init_params=None))  # warm start from where it is
            return running
        if self._region_vertices is None:
            from contactlab.annotate.regions import NUM_REGIONS, load_region_scheme
            from contactlab.body.proxy import load_proxy

            scheme = load_region_scheme(self.model.name)
            self._region_vertices = [np.asarray(scheme.region_vertices(r)) for r in range(NUM_REGIONS)]
            self._proxy = load_proxy(self.model)
        return Fitter(self.model, request.problem, self.config, region_vertices=self._region_vertices, proxy=self._proxy)

    def _run_fit(self, fitter, request: FitRequest) -> bool:
        """Step ``fitter`` to the end; True when a newer request interrupted it."""
        last_post = -np.inf
        while True:
            if self._pending():
                return True  # a newer request (or stop) takes over; this one's result is stale
            if self._is_cancelled(request.generation):
                self.cancelled.emit(request.generation)
                return False
            event = fitter.step()
            if event is None:
                break
            now = time.monotonic()
            if now - last_post >= self.min_interval or event.done:
                self._post(FitProgress(request.generation, event.iteration, event.stage, dict(event.losses),
                                       event.vertices, now))
                last_post = now
            if event.done:
                break
        self.finished_fit.emit(request.generation, self._candidate(fitter, request))
        return False

    def _post(self, progress: FitProgress) -> None:
        with self._mail_lock:
            was_empty = self._mailbox is None
            self._mailbox = progress
        if was_empty:
            self.progress_ready.emit()

    def _candidate(self, fitter, request: FitRequest) -> FitCandidate:
        from contactlab.fit.metrics import interpenetration_summary, penetration_depths
        from contactlab.body.posing import posed_vertices

        result = fitter.result()
        vertices = posed_vertices(self.model, result.params).cpu().numpy()
        depths = penetration_depths(vertices, self.model.faces, self._proxy)
        metrics = dict(result.metrics, interpenetration=interpenetration_summary(depths),
                       iterations=result.iterations, reason=result.reason, seconds=result.seconds,
                       final_losses=result.history[-1] if result.history else {})
        return FitCandidate(request.generation, request.pair_key, request.person_ids, result.params, metrics,
                            vertices.astype(np.float32), result.reason, result.iterations,
                            request.correspondences)


class LiveFit(QObject):
    """The window's handle on the worker: numbers requests, drops stale output.

    Signals carry only output of the newest generation: ``progress(FitProgress)``,
    ``finished(FitCandidate)``, ``cancelled()``, ``failed(message)``.
    ``running`` is True from :meth:`start` until one of the last three.
    """

    progress = Signal(object)
    finished = Signal(object)
    cancelled = Signal()
    failed = Signal(str)

    def __init__(self, model, config=None, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.generation = 0
        self.running = False
        self.started_at = 0.0
        self.dropped = 0  # stale events seen and dropped (for tests and the benchmark)
        self.worker = FitWorker(model, config, parent=self)
        self.worker.progress_ready.connect(self._progress_ready)
        self.worker.finished_fit.connect(self._finished)
        self.worker.cancelled.connect(self._cancelled)
        self.worker.failed.connect(self._failed)
        self.worker.start()

    def start(self, pair_key: int, person_ids: tuple[int, int], problem, correspondences: tuple = ()) -> int:
        """(Re)start the fit; returns its generation. Anything older is dropped from now on."""
        self.generation += 1
        self.running = True
        self.started_at = time.monotonic()
        self.worker.submit(FitRequest(self.generation, pair_key, tuple(person_ids), problem, tuple(correspondences)))
        return self.generation

    def cancel(self) -> None:
        """Stop the running fit; nothing it computed lands."""
        if self.running:
            self.worker.cancel(self.generation)
            self.generation += 1  # whatever is in flight is stale now
            self.running = False
            self.cancelled.emit()

    def shutdown(self) -> None:
        self.cancel()
        self.worker.stop()

    def _current(self, generation: int) -> bool:
        if generation != self.generation:
            self.dropped += 1
            return False
        return True

    def _progress_ready(self) -> None:
        progress = self.worker.take_progress()
        if progress is not None and self._current(progress.generation) and self.running:
            self.progress.emit(progress)

    def _finished(self, generation: int, candidate: FitCandidate) -> None:
        self._progress_ready()  # the last step is drawn before the result
        if self._current(generation) and self.running:
            self.running = False
            self.finished.emit(candidate)

    def _cancelled(self, generation: int) -> None:
        self._current(generation)  # our own cancel already reported it

    def _failed(self, generation: int, message: str) -> None:
        if self._current(generation):
            self.running = False
            self.failed.emit(message)
