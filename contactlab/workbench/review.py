"""Review mode without Qt: what it shows of one pair, and the reviewer's decisions.

For the fit *after* (the pair's current fit) and *before* (the previous own
fit, else the fitter's start from the keypoints) :func:`review_fits` gives
the posed vertices, the metrics of ``contactlab evaluate`` (PCC, residual per
correspondence, interpenetration, reprojection), each vertex's penetration
depth into the other body (the heat map) and the projected keypoints next to
their targets (the reprojection errors drawn on the image). At a video's current
frame (``session.frame``) both are that frame's (its current fit by
``Project.current_fit(pair, frame)``, its keypoints and span signature).

:class:`Review` is review mode's state: the open pair's views (computed in
the background through a :class:`~contactlab.workbench.jobs.Runner` from the
measures the store keeps with each fit, :mod:`contactlab.fit.measures`: made
with the fit by ``contactlab fit``, or as soon as a fit is kept in the window;
a fit stored without them is measured when first reviewed, and stored),
which of them is shown, and the decisions, stored with the reviewer's name,
after which the next pair waiting for review opens (the open item's next one
first). Which pairs and items wait is the one rule of
:mod:`contactlab.annotate.review`, which ``contactlab status`` and the
summary export read too.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from contactlab.io.store import Project
from contactlab.workbench.events import Event
from contactlab.workbench.session import shown_fit

DECISION_LABELS = {"accept": "Accept", "send_back": "Send back", "reject": "Reject"}

@dataclasses.dataclass
class FitView:
    """One posed pair to review.

    Attributes:
        label: where it comes from (``fit 12 (kept)``: the annotator kept it, ``reference``, ``start from keypoints``).
        vertices: (2, V, 3) camera frame, persons A then B.
        metrics: as ``contactlab evaluate`` writes them.
        depths: (2, V) metres each vertex lies inside the other body (0 outside).
        keypoints: per person ``(projected (K, 2), target (K, 3))`` in pixels.
    """

    label: str
    vertices: np.ndarray
    metrics: dict
    depths: np.ndarray
    keypoints: list[tuple[np.ndarray, np.ndarray]]


def review_fits(project: Project, model, scheme, proxy, pair_id: int, frame: int | None = None) -> dict[str, FitView]:
    """``{"after": FitView, "before": FitView}`` of ``pair_id`` (empty when the pair cannot be fitted); at a
    video's ``frame``: that frame's fits, keypoints, signature and reference (``Project.current_fit(pair, frame)``).

    Each fit's measures are read from the store (made with the fit, :mod:`contactlab.fit.measures`); those
    missing or of another state (a fit stored before measures were kept, an annotation edited since) are
    computed here and stored (unless the project is read-only), so the next review anywhere reads them."""
    from contactlab.fit.jobs import job_problem, pair_job
    from contactlab.fit.temporal import frame_job
    from contactlab.io.store import fit_frame

    pair = project.pair(pair_id)
    item = project.item(pair.item_id)
    job = pair_job(project, item, pair)
    if frame is not None:
        job = frame_job(project, item, pair, job, frame)
    problem = job_problem(job, model).checked(scheme.num_regions, len(model.faces))
    after_fit = shown_fit(project, pair_id, frame)
    own = [f for f in project.fits(pair_id, "fit")
           if fit_frame(f) == frame and (after_fit is None or f.id != after_fit.id)]
    reference = project.reference_fit(pair_id, frame)
    shown = []  # (which, fit, role, reference, label)
    if after_fit is not None:
        shown.append(("after", after_fit, "fit", None if after_fit.kind == "reference" else reference,
                      _label(after_fit)))
    before = own[-1] if own else after_fit  # no other own fit: the start from the keypoints, kept under the after
    shown.append(("before", before, "fit" if own else "start", reference,
                  _label(own[-1]) if own else "start from keypoints"))
    stored = project.fit_measures([fit.id for _, fit, _, _, _ in shown if fit is not None])
    return {which: _view(project, model, scheme, proxy, job, problem, fit, role, ref, label, stored)
            for which, fit, role, ref, label in shown}


def _view(project: Project, model, scheme, proxy, job, problem, fit, role: str, reference, label: str,
          stored: dict) -> FitView:
    """The view of ``fit`` (role "fit") or of the start before it (role "start"; ``fit`` None: a pair without
    fits, measured but not stored) from its stored measures, else measured now and stored."""
    from contactlab.body.posing import posed_vertices, stored_params
    from contactlab.fit.measures import FitMeasures, measure, measure_start, measure_state

    state = measure_state(model.name, job, None if reference is None else reference.id)
    kept = stored.get((fit.id, role)) if fit is not None else None
    measures = FitMeasures.from_json(kept[1]) if kept is not None and kept[0] == state else None
    if measures is None:
        if role == "start":
            measures, vertices = measure_start(model, scheme, proxy, job, reference, problem)
        else:
            measures, vertices = measure(model, scheme, proxy, job, fit.params, reference, problem)
        kept_form = measures.to_json()
        if fit is not None and not project.read_only:
            project.store_fit_measures(fit.id, role, state, kept_form)
        measures = FitMeasures.from_json(kept_form)  # as a later review reads them
    else:
        params = measures.params if role == "start" else fit.params
        vertices = posed_vertices(model, stored_params(params, job.person_ids, model, source=label))
    return FitView(label, vertices.cpu().numpy(), measures.metrics, measures.depths,
                   [(projected, np.asarray(target)) for projected, target in zip(measures.projected, problem.keypoints)])


def review_key(project: Project, pair_id: int, model_name: str, frame: int | None = None) -> str:
    """What a pair's review views depend on (its fits, annotation, persons, body model; a video's frame and
    the spans' signatures), hashed: the window keeps the views it drew by this key."""
    import hashlib
    import json

    pair = project.pair(pair_id)
    fits = [(f.id, f.kind, f.accepted, f.updated) for f in project.fits(pair_id)]
    persons = [(p.idx, p.keypoints, p.box) for p in project.persons(pair.item_id)]
    state = [project.location, pair_id, model_name, fits, pair.annotation.to_dict(), persons]
    if frame is not None:
        state += [frame, (pair.extra or {}).get("spans")]
    return hashlib.sha1(json.dumps(state, sort_keys=True, default=str).encode()).hexdigest()


def _label(fit) -> str:
    if fit.kind == "reference":
        return f"reference bodies (fit {fit.id})"
    return f"fit {fit.id}{' (kept)' if fit.accepted else ''}"


def unmeasured_pairs(project: Project, item_id: int, first: int | None = None) -> list[int]:
    """The pairs of ``item_id`` whose current fit has no stored measures (``first`` first, when it is one)."""
    current = {pair.id: project.current_fit(pair.id) for pair in project.pairs(item_id)}
    current = {pair_id: fit for pair_id, fit in current.items() if fit is not None}
    stored = project.fit_measures([fit.id for fit in current.values()])
    missing = [pair_id for pair_id, fit in current.items() if (fit.id, "fit") not in stored]
    return sorted(missing, key=lambda pair_id: pair_id != first)


def metric_rows(metrics: dict) -> list[tuple[str, str]]:
    """(name, formatted value) rows of the metrics a reviewer judges a fit by."""
    rows = []
    pcc = metrics.get("pcc") or {}
    for threshold in ("0.05", "0.1", "0.2"):
        value = pcc.get(threshold, pcc.get(float(threshold)))
        if value is not None:
            rows.append((f"PCC@{threshold} m", f"{value:.0f} %"))
    for k, d in enumerate(metrics.get("region_distances_m") or []):
        rows.append((f"residual corr. {k + 1}", f"{1000 * d:.0f} mm"))
    inter = metrics.get("interpenetration") or {}
    if inter:
        rows.append(("inside vertices", str(inter.get("inside_vertices", 0))))
        rows.append(("deepest penetration", f"{1000 * inter.get('deepest_m', 0.0):.0f} mm"))
    for p, error in zip("AB", metrics.get("reprojection_px") or []):
        rows.append((f"reprojection {p}", f"{error:.1f} px"))
    contact = metrics.get("contact") or {}
    if "f1" in contact:
        rows.append(("contact F1", f"{contact['f1']:.2f}"))
    if "pair_pa_mpjpe_mm" in metrics:
        rows.append(("PA-MPJPE vs reference", f"{metrics['pair_pa_mpjpe_mm']:.0f} mm"))
    return rows


def project_review(project: Project):
    """The review rule (:mod:`contactlab.annotate.review`) over the whole project, read in one snapshot."""
    from contactlab.annotate.review import review_state

    return review_state(project.snapshot())


def items_to_review(project: Project, state=None) -> list:
    """The items with a pair waiting for review (skipped items aside), in order."""
    state = state or project_review(project)
    return [item for item in project.items() if state.items.get(item.id) == "waiting" and item.status != "skipped"]


def counts_line(state) -> str:
    """``3 pairs wait, 1 sent back, 2 accepted, 0 rejected`` for the review panel."""
    c = state.pair_counts()
    return (f"{c['waiting']} pair(s) wait, {c['sent_back']} sent back, {c['accepted']} accepted, "
            f"{c['rejected']} rejected")


def error_segments(keypoints: list[tuple[np.ndarray, np.ndarray]], min_confidence: float = 0.1) -> np.ndarray:
    """(N, 4) target x, y then model x, y of every confident keypoint of both persons."""
    rows = [np.concatenate([target[:, :2], projected], axis=1)[target[:, 2] > min_confidence]
            for projected, target in keypoints]
    return np.concatenate(rows) if rows else np.zeros((0, 4))


class Review:
    """Review mode over a :class:`~contactlab.workbench.session.Session`; see the module docstring.

    Events: ``ready()`` (the open pair's views arrived), ``shown(which)`` (after each redraw),
    ``metrics(before, after)`` (the table's content; None, None while computing),
    ``source(text)``, ``reviews(list)``, ``active_changed(on)``, ``counts(text)`` (pairs per review state).
    """

    def __init__(self, session, runner, reviewer: str = "unknown") -> None:
        self.session, self.runner, self.reviewer = session, runner, reviewer
        self.active = False
        self.views: dict = {}
        self.which = "after"
        self.heat = self.errors = True
        self.prefetch = True  # measure the next waiting pair while this one is judged
        self.generation = 0
        self._key = None
        self._cache: dict = {}  # review_key -> views drawn in this window (their measures: in the store)
        self.ready, self.shown, self.metrics, self.source = Event(), Event(), Event(), Event()
        self.reviews, self.active_changed, self.counts = Event(), Event(), Event()
        self.measure_kept = True  # a fit kept in the window is measured then, not when review mode opens
        session.editor.changed.connect(self._changed)
        session.editor.fit_changed.connect(self._fit_changed)
        session.model_loaded.connect(lambda _model: self.refresh() if self.active else None)

    def set_active(self, on: bool) -> None:
        self.active = bool(on)
        self.session.queue = (lambda: items_to_review(self.session.project)) if self.active else None
        self._key = None
        self.active_changed.emit(self.active)
        if self.active:
            self.refresh()
        else:
            self.views = {}
            self.session.show_stored()

    def _cache_key(self, pair_key: int) -> str:
        return review_key(self.session.project, pair_key, self.session.model.name, self.session.frame)

    def refresh(self) -> None:
        """Compute the open pair's before/after views (in the background, unless kept), then draw them."""
        s, pair_key = self.session, self.session.pair_key
        self.generation += 1
        self.views = {}
        self.metrics.emit(None, None)
        if not self.active or pair_key is None or s.model is None:
            return
        self.reviews.emit(s.project.reviews(pair_key))
        self.counts.emit(counts_line(project_review(s.project)))
        key = self._cache_key(pair_key)
        if key in self._cache:
            self._computed(self.generation, key, self._cache[key])
            return
        self.source.emit("computing the metrics...")
        generation, model, scheme, project, frame = self.generation, s.model, s.scheme, s.project, s.frame

        def compute():
            from contactlab.body.proxy import load_proxy

            return review_fits(project, model, scheme, load_proxy(model), pair_key, frame)

        self.runner.run(compute, lambda views: self._computed(generation, key, views),
                        lambda message: self._failed(generation, message))

    def _computed(self, generation: int, key, views: dict) -> None:
        self._cache[key] = views
        if generation != self.generation or not self.active:
            return
        self.views = views
        before, after = views.get("before"), views.get("after")
        self.metrics.emit(before.metrics if before else None, after.metrics if after else None)
        self.draw()
        self.ready.emit()
        if self.prefetch:
            self._prefetch()

    def _failed(self, generation: int, message: str) -> None:
        if generation == self.generation:
            self.source.emit(f"cannot review this pair: {message}")

    def set_view(self, which: str | None = None, heat: bool | None = None, errors: bool | None = None) -> None:
        """Show the fit ``which`` ("after" / "before"), with or without heat map and reprojection errors."""
        self.which = self.which if which is None else which
        self.heat = self.heat if heat is None else bool(heat)
        self.errors = self.errors if errors is None else bool(errors)
        self.draw()

    @property
    def shown_view(self) -> FitView | None:
        return self.views.get(self.which) if self.active else None

    def draw(self) -> None:
        view = self.shown_view
        if view is None:
            return
        self.source.emit(f"{self.which}: {view.label} | reviewer: {self.reviewer}")
        self.session.show_vertices(view.vertices)
        self.shown.emit(self.which)

    def shown_depths(self) -> np.ndarray | None:
        """(2, V) penetration depths of the shown fit when the heat map is on."""
        view = self.shown_view
        return view.depths if view is not None and self.heat else None

    def shown_errors(self) -> np.ndarray:
        view = self.shown_view
        return error_segments(view.keypoints) if view is not None and self.errors else np.zeros((0, 4))

    def decide(self, decision: str, comment: str = "") -> bool:
        """Store the decision on the open pair (and its item's status), then open the next item to review."""
        s = self.session
        pair_key = s.pair_key
        if not self.active or pair_key is None or s.item is None:
            return False
        if decision == "send_back" and not comment.strip():
            s.message.emit("Write a comment to send the item back", 5000)
            return False
        from contactlab.annotate.review import DECISION_STATUS, item_status_after

        review_status, item = DECISION_STATUS[decision], s.item.item
        s.project.review(pair_key, review_status, comment.strip(), reviewer=self.reviewer)
        state = project_review(s.project)
        status = item_status_after([state.pairs[p] for p in state.item_pairs[item.id]], s.project.item(item.id).status)
        if status != s.project.item(item.id).status:
            s.project.set_item_status(item.id, status)
        s.message.emit(f"{DECISION_LABELS[decision]}: stored as {review_status} by {self.reviewer}"
                       f" ({counts_line(state)})", 5000)
        self.next_pair(state)
        return True

    def _next_target(self, state) -> tuple[int, int] | None:
        """(item id, pair id) of the next pair waiting for review after the open one, or None."""
        s = self.session
        here_item = s.item.item.id if s.item is not None else -1
        waiting_here = [p for p in state.waiting_pairs(here_item) if p != s.pair_key]
        if waiting_here:
            later = [p for p in waiting_here if p > (s.pair_key or -1)]
            return here_item, (later or waiting_here)[0]
        todo = [i.id for i in items_to_review(s.project, state) if i.id != here_item]
        if not todo:
            return None
        target = ([i for i in todo if i > here_item] or todo)[0]
        return target, state.waiting_pairs(target)[0]

    def next_pair(self, state=None) -> None:
        """Open the next pair waiting for review: the open item's next one, else the first of the next
        item with one (wrapping); "Nothing left to review" only when no pair waits anywhere."""
        s = self.session
        state = state or project_review(s.project)
        target = self._next_target(state)
        if target is None and s.pair_key is not None and state.pairs.get(s.pair_key) == "waiting":
            target = (s.item.item.id, s.pair_key)  # the open pair is the only one left
        self._key = None  # redraw even when the same pair opens again
        s.items_changed.emit()
        if target is None:
            self.refresh()
            s.message.emit("Nothing left to review", 5000)
        elif target[0] == s.item.item.id:
            s.refresh_pairs()
            s.open_pair(target[1])
        else:
            s.open_item(*target)

    def _prefetch(self) -> None:
        """Measure the next waiting pair in the background, so that opening it shows its table at once."""
        s = self.session
        target = self._next_target(project_review(s.project))
        if target is None or s.model is None:
            return
        self._measure(target[1])

    def _measure(self, pair_id: int) -> None:
        """Compute ``pair_id``'s views in the background into the cache (nothing when they are there)."""
        s = self.session
        project, model, scheme = s.project, s.model, s.scheme
        key = review_key(project, pair_id, model.name)
        if key in self._cache:
            return

        def compute():
            from contactlab.body.proxy import load_proxy

            return review_fits(project, model, scheme, load_proxy(model), pair_id)

        self.runner.run(compute, lambda views: self._cache.setdefault(key, views), lambda _message: None)

    def _fit_changed(self) -> None:
        """A fit was kept (or one undone, reverted): measure the open item's pairs whose current fit has no
        stored measures yet (the open pair first), in the background, and store them with the project, so
        that review mode, here or anywhere, reads them at once."""
        s = self.session
        if self.active or not self.measure_kept or s.editor.candidate is not None or s.pair_key is None \
                or s.model is None or s.item is None:
            return  # (review mode measures what it shows itself)
        for pair_id in unmeasured_pairs(s.project, s.item.item.id, first=s.pair_key):
            self._measure(pair_id)

    def next_item(self) -> None:
        self.next_pair()

    def _changed(self) -> None:
        s = self.session
        ann = s.editor.annotation
        key = (s.pair_key, s.frame, None if ann is None else (ann.person_a, ann.person_b))  # frame: a video's
        if self.active and key != self._key and not s.playing:
            self._key = key
            self.refresh()
