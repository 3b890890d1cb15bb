"""Live re-fitting without Qt: a worker process steps the fitter; the rules of what lands.

:class:`FitWorker` is a thread that steps a :class:`~contactlab.fit.fitter.Fitter`
(one torch thread); :class:`~contactlab.workbench.fit_process.ProcessFitWorker`
runs one in its own process (``spawn``), so the fit never competes with the
window for the GIL, and is what the app uses. Every request carries a *generation*; a newer request
restarts the running fit (warm-started from its current parameters when it is
the same pair) and any output of an older generation is dropped, so a stale
result never lands. Progress is coalesced in a one-slot mailbox: the reader
always gets the newest step and is never flooded; the worker posts at most
:data:`MAX_RATE_HZ` times a second. The worker calls ``notify()`` (from its
own thread) when something arrived; the owner then calls :meth:`LiveFit.poll`
on its own thread (the window through a queued Qt signal, a test in a loop),
which emits the events there.

:class:`LiveFitting` holds the rules around it: Refit builds the same problem
as ``contactlab fit`` (:func:`~contactlab.fit.jobs.job_problem`), a refit asked
before the model has loaded starts once it has, Live restarts the fit on
every change of the open pair's correspondences, a fit of a pair no longer
open is cancelled, the finished fit is offered to the editor (keep / revert),
each pair keeps its own loss curve, and ``status`` always says what the scene
shows.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections import deque
from typing import Callable

import numpy as np

from contactlab.errors import ContactLabError
from contactlab.workbench.events import Event

MAX_RATE_HZ = 20.0
FIT_IN_PROCESS = True  # LiveFitting's default: the fit in a worker process (False: a thread, as before)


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


class Mailbox:
    """What a fit worker hands its owner: the newest progress (one slot, older ones dropped) and a
    queue of outcomes (``"finished", generation, candidate`` / ``"cancelled", gen`` / ``"failed", gen,
    text``). ``notify()`` wakes the owner when something new is there; any thread may post."""

    def __init__(self, notify: Callable[[], None] | None = None) -> None:
        self.notify = notify or (lambda: None)
        self._mail_lock = threading.Lock()
        self._mailbox: FitProgress | None = None
        self._outbox: deque = deque()

    def take_progress(self) -> FitProgress | None:
        """The newest progress posted since the last call (older ones were dropped)."""
        with self._mail_lock:
            progress, self._mailbox = self._mailbox, None
        return progress

    def take_outcomes(self) -> list[tuple]:
        with self._mail_lock:
            out = list(self._outbox)
            self._outbox.clear()
        return out

    def post_outcome(self, *outcome) -> None:
        """Queue an outcome and wake the owner."""
        with self._mail_lock:
            self._outbox.append(outcome)
        self.notify()

    def post_progress(self, progress: FitProgress) -> None:
        """Replace the waiting progress; wake the owner only if the slot was empty (it reads the newest)."""
        with self._mail_lock:
            was_empty, self._mailbox = self._mailbox is None, progress
        if was_empty:
            self.notify()


class FitWorker(Mailbox):
    """Runs fit requests one after another in a thread; see the module docstring."""

    def __init__(self, model, config=None, max_rate_hz: float = MAX_RATE_HZ,
                 notify: Callable[[], None] | None = None) -> None:
        super().__init__(notify)
        self.model, self.config = model, config
        self.min_interval = 1.0 / max_rate_hz
        self._wake = threading.Condition()
        self._request: FitRequest | None = None
        self._cancelled_generation = -1
        self._stopping = False
        self._region_vertices = None
        self._proxy = None
        self._thread = threading.Thread(target=self.run, name="contactlab-fit", daemon=True)

    def start(self) -> None:
        self._thread.start()

    # -- called from the owner's thread ------------------------------------------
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

    def stop(self, timeout_s: float = 10.0) -> None:
        with self._wake:
            self._stopping = True
            self._wake.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout_s)

    # -- worker thread -----------------------------------------------------------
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
            except Exception as exc:  # reported in the fit panel; the worker keeps serving
                fitter, fitted_pair = None, None
                self.post_outcome("failed", request.generation, str(exc))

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
            running.restart(dataclasses.replace(request.problem, init_params=None))  # warm start from where it is
            return running
        self.prepare()
        return Fitter(self.model, request.problem, self.config, region_vertices=self._region_vertices, proxy=self._proxy)

    def _run_fit(self, fitter, request: FitRequest) -> bool:
        """Step ``fitter`` to the end; True when a newer request interrupted it."""
        last_post = -np.inf
        while True:
            if self._pending():
                return True  # a newer request (or stop) takes over; this one's result is stale
            if self._is_cancelled(request.generation):
                self.post_outcome("cancelled", request.generation)
                return False
            event = fitter.step()
            if event is None:
                break
            now = time.monotonic()
            if now - last_post >= self.min_interval or event.done:
                self.post_progress(FitProgress(request.generation, event.iteration, event.stage, dict(event.losses),
                                       event.vertices, now))
                last_post = now
            if event.done:
                break
        self.post_outcome("finished", request.generation, self._candidate(fitter, request))
        return False

    def prepare(self) -> None:
        """Load what every fit needs (region vertices, proxy mesh) once, before the first request."""
        if self._region_vertices is None:
            from contactlab.annotate.regions import NUM_REGIONS, load_region_scheme
            from contactlab.body.proxy import load_proxy

            scheme = load_region_scheme(self.model.name)
            self._region_vertices = [np.asarray(scheme.region_vertices(r)) for r in range(NUM_REGIONS)]
            self._proxy = load_proxy(self.model)

    def _candidate(self, fitter, request: FitRequest) -> FitCandidate:
        from contactlab.body.posing import posed_vertices
        from contactlab.fit.metrics import interpenetration_summary, penetration_depths

        result = fitter.result()
        vertices = posed_vertices(self.model, result.params).cpu().numpy()
        depths = penetration_depths(vertices, self.model.faces, self._proxy)
        metrics = dict(result.metrics, interpenetration=interpenetration_summary(depths),
                       iterations=result.iterations, reason=result.reason, seconds=result.seconds,
                       final_losses=result.history[-1] if result.history else {})
        return FitCandidate(request.generation, request.pair_key, request.person_ids, result.params, metrics,
                            vertices.astype(np.float32), result.reason, result.iterations,
                            request.correspondences)


class LiveFit:
    """The owner's handle on the worker: numbers requests, drops stale output.

    Events (emitted by :meth:`poll`, on the owner's thread) carry only output of
    the newest generation: ``progress(FitProgress)``, ``finished(FitCandidate)``,
    ``cancelled()``, ``failed(message)``. ``running`` is True from :meth:`start`
    until one of the last three.
    """

    def __init__(self, model, config=None, notify: Callable[[], None] | None = None, process: bool = True) -> None:
        self.generation = 0
        self.running = False
        self.started_at = 0.0
        self.dropped = 0  # stale events seen and dropped (for tests and the benchmark)
        self.progress, self.finished, self.cancelled, self.failed = Event(), Event(), Event(), Event()
        if process:
            from contactlab.workbench.fit_process import ProcessFitWorker

            self.worker = ProcessFitWorker(model.name, config, notify)
        else:
            self.worker = FitWorker(model, config, notify=notify)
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

    def poll(self) -> None:
        """Emit what the worker produced since the last call (on the caller's thread)."""
        self._deliver_progress()
        for kind, generation, *rest in self.worker.take_outcomes():
            if kind == "finished":
                self._deliver_progress()  # the last step is drawn before the result
                if self._current(generation) and self.running:
                    self.running = False
                    self.finished.emit(rest[0])
            elif kind == "failed":
                if self._current(generation):
                    self.running = False
                    self.failed.emit(rest[0])
            else:
                self._current(generation)  # our own cancel already reported it

    def wait(self, until: Callable[[], bool], timeout_s: float = 120.0) -> bool:
        """Poll until ``until()`` is true (headless use: tests, scripts); False on timeout."""
        end = time.monotonic() + timeout_s
        while not until():
            if time.monotonic() > end:
                return False
            time.sleep(0.01)
            self.poll()
        return True

    def _deliver_progress(self) -> None:
        progress = self.worker.take_progress()
        if progress is not None and self._current(progress.generation) and self.running:
            self.progress.emit(progress)


def summary_line(metrics: dict) -> str:
    """One line of a fit's headline metrics for the status line."""
    parts = []
    distances = metrics.get("region_distances_m") or []
    if distances:
        parts.append(f"contact residual {1000 * float(np.mean(distances)):.0f} mm")
    reprojection = metrics.get("reprojection_px") or []
    if reprojection:
        parts.append(f"reprojection {np.nanmean(reprojection):.1f} px")
    inter = metrics.get("interpenetration") or {}
    if inter:
        parts.append(f"{inter.get('inside_vertices', 0)} vertices inside, {1000 * inter.get('deepest_m', 0):.0f} mm deep")
    return ", ".join(parts)


class LiveFitting:
    """Refit, Live, cancel, keep and revert of the session's open pair; see the module docstring.

    Events: ``status(text)``, ``buttons(running, candidate)``, ``losses(pair_id)`` (the pair's
    loss curve changed; :attr:`curves` holds them), ``updated(iteration)`` after each shown step,
    ``live_changed(on)``, ``started(generation)``, ``finished(candidate)``, ``cancelled()``.
    """

    def __init__(self, session, notify: Callable[[], None] | None = None, config=None,
                 process: bool | None = None) -> None:
        self.session = session
        self.notify = notify
        self.config = config
        self.process = FIT_IN_PROCESS if process is None else process  # else a thread of this process
        self.live_fit: LiveFit | None = None
        self.live = False
        self.updates = 0
        self.first_update_latency: float | None = None
        self.curves: dict[int, list[tuple[int, dict]]] = {}  # pair id -> (iteration, losses) of its last fit
        self.text = "no fit running"
        self._waiting_for_model = False
        self._seen: tuple | None = None
        self._running_pair: int | None = None
        self._proxy_faces: np.ndarray | None = None
        self.problem_for: Callable | None = None  # pair id -> FitProblem instead of the pair's own (a video frame)
        self.status, self.buttons, self.losses, self.updated = Event(), Event(), Event(), Event()
        self.live_changed, self.started, self.finished, self.cancelled = Event(), Event(), Event(), Event()
        editor = session.editor
        editor.changed.connect(self._annotation_changed)
        editor.fit_changed.connect(self._fit_changed)
        session.model_loaded.connect(self.model_ready)

    # -- actions -------------------------------------------------------------------
    def model_ready(self, model) -> None:
        self.live_fit = LiveFit(model, self.config, notify=self.notify, process=self.process)
        self.live_fit.progress.connect(self._progress)
        self.live_fit.finished.connect(self._finished)
        self.live_fit.cancelled.connect(self._stopped)
        self.live_fit.failed.connect(self._failed)
        if self.live:
            self.warm()
        if self._waiting_for_model:
            self._waiting_for_model = False
            self.refit()

    def poll(self) -> None:
        if self.live_fit is not None:
            self.live_fit.poll()

    def set_live(self, on: bool) -> None:
        if bool(on) != self.live:
            self.live = bool(on)
            self.live_changed.emit(self.live)
        if self.live:
            self.warm()

    def warm(self) -> None:
        """Have the fit worker ready before the first fit (a worker process loads its model once)."""
        warm = getattr(self.live_fit.worker, "warm", None) if self.live_fit is not None else None
        if warm is not None:
            warm()

    @property
    def running(self) -> bool:
        return self.live_fit is not None and self.live_fit.running

    def refit(self) -> bool:
        """(Re)start the open pair's fit from its current fit (or the keypoints); before the model has
        loaded, start it once it has."""
        s = self.session
        pair_key, ann = s.pair_key, s.editor.annotation
        if pair_key is None or ann is None or s.item is None:
            return False
        if self.live_fit is None:
            self._waiting_for_model = True
            self._show("the body model is loading: the fit starts when it has loaded")
            return False
        try:
            problem = self._problem(pair_key)
        except ContactLabError as exc:
            self._show(f"cannot fit: {exc}")
            return False
        s.editor.drop_candidate()  # a newer fit replaces the proposal
        self.updates, self.first_update_latency = 0, None
        self.curves[pair_key] = []
        self.losses.emit(pair_key)
        self._running_pair = pair_key
        generation = self.live_fit.start(pair_key, (ann.person_a, ann.person_b), problem, ann.correspondences)
        self._show("fitting...")
        self.buttons.emit(True, False)
        self.started.emit(generation)
        return True

    def cancel(self) -> None:
        self._waiting_for_model = False
        if self.live_fit is not None and self.live_fit.running:
            self.live_fit.cancel()

    def keep(self) -> bool:
        if not self.session.editor.keep_fit():
            self._show("nothing to keep (or the correspondences changed since the fit started)")
            return False
        return True

    def revert(self) -> bool:
        return self.session.editor.revert_fit()

    def shutdown(self) -> None:
        if self.live_fit is not None:
            self.live_fit.shutdown()

    # -- reactions -------------------------------------------------------------------
    def _problem(self, pair_key: int):
        from contactlab.fit.jobs import job_problem, pair_job

        if self.problem_for is not None:  # a video's frame (workbench.timeline): that frame's problem
            return self.problem_for(pair_key)
        project = self.session.project
        pair = project.pair(pair_key)
        return job_problem(pair_job(project, project.item(pair.item_id), pair), self.session.model)

    def _annotation_changed(self) -> None:
        s = self.session
        ann = s.editor.annotation
        key = None if ann is None else (s.pair_key, ann.correspondences)
        previous, self._seen = self._seen, key
        if self.running and self._running_pair != s.pair_key:
            self.cancel()  # another pair is open: its fit would never be shown
        if key is None or previous is None or previous[0] != key[0]:
            self._waiting_for_model = False
            self.losses.emit(s.pair_key)  # the plot shows the open pair's curve
            self._show_state()
            return
        if previous != key and self.live:
            self.refit()

    def _progress(self, progress: FitProgress) -> None:
        if self.first_update_latency is None:
            self.first_update_latency = time.monotonic() - self.live_fit.started_at
        self.session.show_vertices(progress.vertices, self._overlay_faces(), frame=self.updates == 0)
        self.curves.setdefault(self._running_pair, []).append((progress.iteration, progress.losses))
        self.losses.emit(self._running_pair)
        self.updates += 1
        self._show(f"fitting: step {progress.iteration} ({progress.stage}), total {progress.losses.get('total', 0):.4g}")
        self.updated.emit(progress.iteration)

    def _overlay_faces(self) -> np.ndarray:
        """The proxy mesh's faces over full-mesh vertices: a 14x cheaper silhouette while a fit runs."""
        if self._proxy_faces is None:
            from contactlab.body.proxy import load_proxy

            proxy = load_proxy(self.session.model)
            self._proxy_faces = np.asarray(proxy.vertex_index)[np.asarray(proxy.faces)]
        return self._proxy_faces

    def _finished(self, candidate: FitCandidate) -> None:
        self.session.editor.offer_fit(candidate)
        self.finished.emit(candidate)

    def _stopped(self) -> None:
        self.session.show_stored()
        self._show("fit cancelled")
        self.buttons.emit(False, self.session.editor.candidate is not None)
        self.cancelled.emit()

    def _failed(self, message: str) -> None:
        self.session.show_stored()
        self._show(f"fit failed: {message}")
        self.buttons.emit(False, False)

    def _fit_changed(self) -> None:
        candidate = self.session.editor.candidate
        if candidate is not None:
            self.session.show_vertices(candidate.vertices)
        else:
            self.session.show_stored()
        self._show_state()

    def _show_state(self) -> None:
        """Say what the scene shows now (a running fit, a proposal, or the stored fit)."""
        s = self.session
        candidate = s.editor.candidate
        if self.running and self._running_pair == s.pair_key:
            self.buttons.emit(True, False)
            return
        if candidate is not None:
            self._show(f"fit done ({candidate.reason}, {candidate.iterations} steps): "
                       f"{summary_line(candidate.metrics)} - Keep or Revert")
        elif s.pair_key is None:
            self._show("no pair open")
        else:
            fit = s.project.current_fit(s.pair_key)
            if fit is None:
                self._show("no fit yet: Refit to fit this pair" if s.project.reference_fit(s.pair_key) is None
                           else "showing the reference bodies (no fit yet)")
            else:
                self._show(f"showing the stored fit {fit.id}{' (kept)' if fit.accepted else ''}")
        self.buttons.emit(False, candidate is not None)

    def _show(self, text: str) -> None:
        self.text = text
        self.status.emit(text)
