"""Live re-fitting without Qt: a worker process runs the fit; the rules of what lands.

:class:`FitWorker` is a thread that fits requests one after another (one
torch thread); :class:`~contactlab.workbench.fit_process.ProcessFitWorker`
runs one in its own process (``spawn``), so the fit never competes with the
window for the GIL, and is what the app uses. A request is fitted exactly as
``contactlab fit`` fits it: the open pair's whole image
(:func:`~contactlab.fit.jobs.image_job`, every pair of the image together,
one body per person) through :func:`~contactlab.fit.jobs.run_job`, started
from the pairs' current fits, so a kept live fit is the fit the command line
would have stored. The worker posts the fit's start at once (a warm start:
the stored fit) and then its steps, each a real iterate of the fit's
optimizer. Every request carries a *generation*; a newer request stops the
running fit at its next step and starts over, and any output of an older
generation is dropped, so a stale result never lands. Progress is coalesced
in a one-slot mailbox: the reader always gets the newest step and is never
flooded; the worker posts at most :data:`MAX_RATE_HZ` times a second. The
worker calls ``notify()`` (from its own thread) when something arrived; the
owner then calls :meth:`LiveFit.poll` on its own thread (the window through a
queued Qt signal, a test in a loop), which emits the events there.

:class:`LiveFitting` holds the rules around it: Refit fits the open pair's
image as ``contactlab fit`` does, a refit asked before the model has loaded
starts once it has, Live restarts the fit on every change of the open pair's
correspondences, a fit of a pair no longer open is cancelled, the finished
fit is offered to the editor (keep stores the fit of every pair of the
image / revert), each pair keeps its own loss curve, and ``status`` always
says what the scene shows.

A running fit's steps are drawn as *frames*: with :attr:`LiveFitting.defer_frames`
(the window) a step only becomes the newest one waiting and ``frame_wanted``
asks for one :meth:`LiveFitting.draw_frame` once the owner's event loop is
free; a step replaced before it was drawn is skipped (``skipped``), so a
window that falls behind draws the latest step, once. A frame moves the scene
(``updated`` at its end: the scene renders then); every
:data:`SLOW_PASS_INTERVAL_S` the same frame also redraws the image overlay,
the loss plot and the status line, so the window repaints once per frame.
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
SLOW_PASS_INTERVAL_S = 0.25  # a running fit's image overlay, loss plot and status line: redrawn together this often
FIT_IN_PROCESS = True  # LiveFitting's default: the fit in a worker process (False: a thread, as before)


@dataclasses.dataclass(frozen=True)
class FitRequest:
    """One fit to run: the problem snapshot and what it belongs to."""

    generation: int
    pair_key: int
    person_ids: tuple[int, int]
    problem: object  # contactlab.fit.problem.FitProblem
    correspondences: tuple = ()
    job: object = None  # contactlab.fit.jobs.ImageJob: the whole image, fitted as `contactlab fit` fits it
    shown: tuple[int, int] = (0, 1)  # indices of the open pair's persons among the fit's persons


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
    other_fits: tuple = ()  # the image's other pairs fitted with it: ({"pair_id", "params", "metrics"}, ...)

    def params_by_person(self) -> dict[int, dict]:
        return {pid: self.params.select(p).to_dict() for p, pid in enumerate(self.person_ids)}


class LeadingStart:
    """Which of a group's starts a live fit shows: the starts of a group step together (interleaved
    events, :func:`contactlab.fit.fitter.advance_together`), and drawing each would flick the bodies
    and the loss curve between starts. The first start is followed until another one's latest criterion
    is below ``SWITCH_BELOW`` times the followed one's (a lone fit's events are always shown)."""

    SWITCH_BELOW = 0.8

    def __init__(self) -> None:
        self._criteria: dict[tuple, float] = {}
        self._followed: dict[tuple | None, int] = {}

    def shows(self, event) -> bool:
        if event.start is None:
            return True
        group = event.persons
        self._criteria[(group, event.start)] = criterion = event.losses.get("criterion", np.inf)
        followed = self._followed.setdefault(group, event.start)
        if event.start != followed and criterion < self.SWITCH_BELOW * self._criteria[(group, followed)]:
            self._followed[group] = followed = event.start
        return event.start == followed


class _Interrupted(Exception):
    """Raised from a fit's step callback: a newer request, a cancel or stop takes over."""


class Mailbox:
    """What a fit worker hands its owner: the newest progress (one slot, older ones dropped) and a
    queue of outcomes (``"finished", generation, candidate`` / ``"cancelled", gen`` / ``"failed", gen,
    text``). ``notify()`` wakes the owner when something new is there; any thread may post."""

    def __init__(self, notify: Callable[[], None] | None = None) -> None:
        self.notify = notify or (lambda: None)
        self._mail_lock = threading.Lock()
        self._mailbox: FitProgress | None = None
        self._outbox: deque = deque()
        self.replaced = 0  # progress replaced by a newer one before it was taken (bench_live)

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
            self.replaced += not was_empty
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
        while True:
            request = self._next_request()
            if request is None:
                return
            try:
                self._run_fit(request)
            except Exception as exc:  # reported in the fit panel; the worker keeps serving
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

    def _run_fit(self, request: FitRequest) -> None:
        """Fit ``request`` as ``contactlab fit`` does (:func:`~contactlab.fit.jobs.run_job` for an image,
        the same best-start fit for a bare problem), posting its start and then its steps; a newer
        request or a cancel stops it at its next step."""
        from contactlab.fit.fitter import fit_from_best_start
        from contactlab.fit.jobs import run_job

        self.prepare()
        cpu_start, last_post = time.thread_time(), [-np.inf]
        leading = LeadingStart()

        def on_step(event) -> None:
            if self._pending() or self._is_cancelled(request.generation):
                raise _Interrupted
            persons = list(event.persons) if event.persons is not None else list(range(len(event.vertices)))
            if not set(request.shown) <= set(persons):
                return  # another group of the image's persons: the open pair is fitted before or after it
            if not leading.shows(event):
                return
            now = time.monotonic()
            if now - last_post[0] >= self.min_interval or event.done:
                shown = [persons.index(p) for p in request.shown]
                self.post_progress(FitProgress(request.generation, event.iteration, event.stage, dict(event.losses),
                                               event.vertices[shown], now))
                last_post[0] = now

        self._post_start(request)
        try:
            if request.job is not None:
                candidate = self._job_candidate(request, run_job(request.job, self.model, self.config, on_step,
                                                                       measure=False))  # measured when kept
            else:
                result = fit_from_best_start(self.model, request.problem, self.config,
                                             region_vertices=self._region_vertices, callback=on_step)
                candidate = self._candidate(request, result.params, dict(result.metrics, seconds=result.seconds,
                                            final_losses=result.history[-1] if result.history else {}),
                                            result.reason, result.iterations)
        except _Interrupted:
            if self._is_cancelled(request.generation) and not self._pending():
                self.post_outcome("cancelled", request.generation)
            return  # else a newer request (or stop) takes over; this one's result is stale
        candidate.metrics["cpu_seconds"] = time.thread_time() - cpu_start  # the fit's own CPU time (bench_live)
        self.post_outcome("finished", request.generation, candidate)

    def _post_start(self, request: FitRequest) -> None:
        """A warm-started fit's first iterate (its start: the stored fit), drawn at once."""
        init = getattr(request.problem, "init_params", None)
        if init is None:
            return  # a cold start has no start to draw: its steps come with each start it tries
        from contactlab.body.posing import posed_vertices

        vertices = posed_vertices(self.model, init).cpu().numpy()[list(request.shown)]
        self.post_progress(FitProgress(request.generation, 0, "start", {}, vertices.astype(np.float32),
                                       time.monotonic()))

    def prepare(self) -> None:
        """Load what every fit needs (its modules, region vertices, proxy mesh) once, before the first request
        (a worker process: when it is warmed)."""
        if self._region_vertices is None:
            import scipy.spatial  # noqa: F401  the contact terms import it at the first step: 0.7 s CPU

            import contactlab.fit.fitter  # noqa: F401
            import contactlab.fit.jobs  # noqa: F401
            from contactlab.annotate.regions import NUM_REGIONS, load_region_scheme
            from contactlab.body.proxy import load_proxy

            scheme = load_region_scheme(self.model.name)
            self._region_vertices = [np.asarray(scheme.region_vertices(r)) for r in range(NUM_REGIONS)]
            self._proxy = load_proxy(self.model)

    def _job_candidate(self, request: FitRequest, result: dict) -> FitCandidate:
        """The open pair's fit of an image job's result (``run_job``'s plain data), the others alongside."""
        from contactlab.body.params import BodyParams

        fits = {fit["pair_id"]: fit for fit in result["fits"]}
        own = fits.pop(request.pair_key)
        params = BodyParams.cat([BodyParams.from_dict(own["params"][pid], expect=self.model.spec)
                                 for pid in request.person_ids])
        metrics = own["metrics"]
        return self._candidate(request, params, metrics, metrics["reason"], metrics["iterations"],
                               tuple(fits.values()))

    def _candidate(self, request: FitRequest, params, metrics: dict, reason: str, iterations: int,
                   other_fits: tuple = ()) -> FitCandidate:
        from contactlab.body.posing import posed_vertices
        from contactlab.fit.metrics import interpenetration_summary, penetration_depths

        vertices = posed_vertices(self.model, params).cpu().numpy()
        depths = penetration_depths(vertices, self.model.faces, self._proxy)
        metrics = dict(metrics, interpenetration=interpenetration_summary(depths), iterations=iterations,
                       reason=reason)
        return FitCandidate(request.generation, request.pair_key, request.person_ids, params, metrics,
                            vertices.astype(np.float32), reason, iterations, request.correspondences, other_fits)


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

    def start(self, pair_key: int, person_ids: tuple[int, int], problem, correspondences: tuple = (), job=None,
              shown: tuple[int, int] = (0, 1)) -> int:
        """(Re)start the fit (of ``job``, an image job, when given; else of ``problem``); returns its
        generation. Anything older is dropped from now on."""
        self.generation += 1
        self.running = True
        self.started_at = time.monotonic()
        self.worker.submit(FitRequest(self.generation, pair_key, tuple(person_ids), problem, tuple(correspondences),
                                      job, tuple(shown)))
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
    ``frame_wanted()`` (with ``defer_frames``: call :meth:`draw_frame` when the event loop is free),
    ``live_changed(on)``, ``started(generation)``, ``finished(candidate)``, ``cancelled()``,
    ``preview(proxy)``: the scene may draw the steps that follow on the bodies' proxy
    (``(vertex_index, faces, parent_faces)``, before the first step is shown), or ``preview(None)``
    (before the result, the stored fit after a cancel or a failure is shown): the full bodies again;
    ``preview_ready(proxy)`` when the worker is warmed: the scene may make that proxy's bodies now.
    """

    def __init__(self, session, notify: Callable[[], None] | None = None, config=None,
                 process: bool | None = None) -> None:
        self.session = session
        self.notify = notify
        self.config = config
        self.process = FIT_IN_PROCESS if process is None else process  # else a thread of this process
        self.live_fit: LiveFit | None = None
        self.live = False
        self.warm_on_load = False  # start the fit worker (process) once the model has loaded, not at the first fit
        self.defer_frames = False  # True: a step waits for draw_frame (the window's frame), else drawn at once
        self.updates = 0
        self.skipped = 0  # steps of the running fit replaced by a newer one before they were drawn
        self.first_update_latency: float | None = None
        self._latest: FitProgress | None = None  # the newest step not drawn yet
        self.curves: dict[int, list[tuple[int, dict]]] = {}  # pair id -> (iteration, losses) of its last fit
        self.text = "no fit running"
        self._waiting_for_model = False
        self._seen: tuple | None = None
        self._running_pair: int | None = None
        self._proxy_faces: np.ndarray | None = None
        self._scene_proxy: tuple | None = None
        self._slow_at = -np.inf  # when a running fit's frame last redrew the overlay, the plot and the status
        self.problem_for: Callable | None = None  # pair id -> FitProblem instead of the pair's own (a video frame)
        self.status, self.buttons, self.losses, self.updated = Event(), Event(), Event(), Event()
        self.frame_wanted = Event()
        self.live_changed, self.started, self.finished, self.cancelled = Event(), Event(), Event(), Event()
        self.preview, self.preview_ready = Event(), Event()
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
        if self.live or self.warm_on_load:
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
        """Have the fit worker ready before the first fit (a worker process loads its model once), and
        the scene its preview bodies (``preview_ready``)."""
        warm = getattr(self.live_fit.worker, "warm", None) if self.live_fit is not None else None
        if warm is not None:
            warm()
        if self.live_fit is not None:
            self.preview_ready.emit(self._preview_proxy())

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
            problem, job, shown = self._problem(pair_key)
        except ContactLabError as exc:
            self._show(f"cannot fit: {exc}")
            return False
        s.editor.drop_candidate()  # a newer fit replaces the proposal
        self.updates, self.skipped, self.first_update_latency, self._latest = 0, 0, None, None
        self.curves[pair_key] = []
        self.losses.emit(pair_key)
        self._running_pair = pair_key
        generation = self.live_fit.start(pair_key, (ann.person_a, ann.person_b), problem, s.editor.correspondences, job,
                                         shown)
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
        """(problem, image job, the open pair's persons' indices in it): the pair's whole image, as
        ``contactlab fit`` fits it."""
        from contactlab.fit.jobs import image_job, job_problem

        if self.problem_for is not None:  # a video's frame (workbench.timeline): that frame's problem, one pair
            return self.problem_for(pair_key), None, (0, 1)
        project = self.session.project
        pair = project.pair(pair_key)
        skipped: list[str] = []
        job = image_job(project, project.item(pair.item_id), skipped)
        if job is None or pair_key not in job.pair_ids:
            raise ContactLabError(skipped[0] if skipped else "the pair has nothing to fit")
        shown = tuple(job.person_ids.index(p) for p in (pair.annotation.person_a, pair.annotation.person_b))
        return job_problem(job, self.session.model), job, shown

    def _annotation_changed(self) -> None:
        s = self.session
        ann = s.editor.annotation
        key = None if ann is None else (s.pair_key, s.frame, s.editor.correspondences)  # frame: a video's
        previous, self._seen = self._seen, key
        if self.running and self._running_pair != s.pair_key:
            self.cancel()  # another pair is open: its fit would never be shown
        if key is None or previous is None or previous[:2] != key[:2]:
            self._waiting_for_model = False
            self.losses.emit(s.pair_key)  # the plot shows the open pair's curve
            self._show_state()
            return
        if previous != key and self.live:
            self.refit()

    def _progress(self, progress: FitProgress) -> None:
        """A step arrived: its losses join the curve; it is drawn now, or (``defer_frames``) by the next
        frame, unless a newer step replaces it first."""
        self.curves.setdefault(self._running_pair, []).append((progress.iteration, progress.losses))
        if not self.defer_frames:
            self._draw(progress)
            return
        waiting, self._latest = self._latest, progress
        if waiting is None:
            self.frame_wanted.emit()
        else:
            self.skipped += 1

    def draw_frame(self) -> None:
        """Draw the newest step waiting (nothing when none is: it was drawn, or the fit ended)."""
        progress, self._latest = self._latest, None
        if progress is not None and self.running:
            self._draw(progress)

    def _draw(self, progress: FitProgress) -> None:
        """One frame of the running fit: the scene moves; on a slow pass (not the first frame: the scene
        comes first) the overlay, the loss plot and the status line follow in the same repaint."""
        now = time.monotonic()
        first = self.updates == 0
        if first:
            self.first_update_latency = now - self.live_fit.started_at
            self.preview.emit(self._preview_proxy())
            self._slow_at = now
        slow = now - self._slow_at >= SLOW_PASS_INTERVAL_S
        if slow:
            self._slow_at = now
        self.session.show_vertices(progress.vertices, self._overlay_faces(), frame=first, overlay=slow)
        self.updates += 1
        text = f"fitting: step {progress.iteration} ({progress.stage}), total {progress.losses.get('total', 0):.4g}"
        if slow:
            self.losses.emit(self._running_pair)
            self._show(text)
        else:
            self.text = text  # said with the next slow pass (or the result)
        self.updated.emit(progress.iteration)

    def _preview_proxy(self) -> tuple:
        """The proxy the scene draws a running fit's steps on: (vertex_index, faces, parent_faces)."""
        if self._scene_proxy is None:
            from contactlab.body.proxy import load_proxy

            model = self.session.model
            proxy = load_proxy(model)
            self._scene_proxy = (proxy.vertex_index, proxy.faces, proxy.parent_faces(model.faces))
        return self._scene_proxy

    def _overlay_faces(self) -> np.ndarray:
        """The proxy mesh's faces over full-mesh vertices: a 14x cheaper silhouette while a fit runs."""
        if self._proxy_faces is None:
            vertex_index, faces, _parents = self._preview_proxy()
            self._proxy_faces = np.asarray(vertex_index)[np.asarray(faces)]
        return self._proxy_faces

    def _finished(self, candidate: FitCandidate) -> None:
        last, self._latest = self._latest, None
        if last is not None:
            self._draw(last)  # the last step, waiting for its frame, before the result replaces it
        self.losses.emit(self._running_pair)  # the whole curve
        self.preview.emit(None)
        self.session.editor.offer_fit(candidate)
        self.finished.emit(candidate)

    def _stopped(self) -> None:
        self._latest = None
        self.losses.emit(self._running_pair)
        self.preview.emit(None)
        self.session.show_stored()
        self._show("fit cancelled")
        self.buttons.emit(False, self.session.editor.candidate is not None)
        self.cancelled.emit()

    def _failed(self, message: str) -> None:
        self._latest = None
        self.preview.emit(None)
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
            fit = s.project.current_fit(s.pair_key, s.frame)  # s.frame: a video's current frame
            at = "" if s.frame is None else f" of frame {s.frame}"
            if fit is None:
                self._show(f"no fit{at} yet: Refit to fit {'it' if at else 'this pair'}"
                           if s.project.reference_fit(s.pair_key, s.frame) is None
                           else f"showing the reference bodies{at} (no fit yet)")
            else:
                self._show(f"showing the stored fit {fit.id}{at}{' (kept)' if fit.accepted else ''}")
        self.buttons.emit(False, candidate is not None)

    def _show(self, text: str) -> None:
        self.text = text
        self.status.emit(text)
