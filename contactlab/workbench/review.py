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
the background through a :class:`~contactlab.workbench.jobs.Runner`, once per
fit and kept; a fit kept in the window is measured as soon as it is kept),
which of them is shown, and the decisions, stored with the reviewer's name,
after which the next pair waiting for review opens (the open item's next one
first). Which pairs and items wait is the one rule of
:mod:`contactlab.annotate.review`, which ``contactlab status`` and the
summary export read too.
"""

from __future__ import annotations

import dataclasses
import types

import numpy as np

from contactlab.io.store import Project
from contactlab.workbench.events import Event
from contactlab.workbench.session import shown_fit

DECISION_LABELS = {"accept": "Accept", "send_back": "Send back", "reject": "Reject"}

@dataclasses.dataclass
class FitView:
    """One posed pair to review.

    Attributes:
        label: where it comes from (``fit 12 (accepted)``, ``reference``, ``start from keypoints``).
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


def _keypoints(model, vertices: np.ndarray, problem) -> list[tuple[np.ndarray, np.ndarray]]:
    import torch

    out = []
    with torch.no_grad():
        for p, (target, layout) in enumerate(zip(problem.keypoints, problem.layouts)):
            joints = model.keypoints(torch.as_tensor(vertices[p:p + 1], dtype=model.dtype), layout)
            projected = problem.camera.project(joints)[0].cpu().numpy()
            out.append((projected[:, :2], np.asarray(target)))
    return out


def review_fits(project: Project, model, scheme, proxy, pair_id: int, frame: int | None = None) -> dict[str, FitView]:
    """``{"after": FitView, "before": FitView}`` of ``pair_id`` (empty when the pair cannot be fitted); at a
    video's ``frame``: that frame's fits, keypoints, signature and reference (``Project.current_fit(pair, frame)``)."""
    from contactlab.fit.init import initial_params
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
    views = {}
    if after_fit is not None:
        views["after"] = _view(model, scheme, proxy, job, problem, after_fit, _label(after_fit),
                               None if after_fit.kind == "reference" else reference)
    if own:
        views["before"] = _view(model, scheme, proxy, job, problem, own[-1], _label(own[-1]), reference)
    else:
        start = initial_params(model, list(problem.keypoints), problem.layouts, problem.camera)
        params = {str(pid): start.select(p).to_dict() for p, pid in enumerate(job.person_ids)}
        views["before"] = _view(model, scheme, proxy, job, problem, types.SimpleNamespace(params=params),
                                "start from keypoints", reference)
    return views


REVIEW_CACHE_VERSION = 1


def review_key(project: Project, pair_id: int, model_name: str, frame: int | None = None) -> str:
    """What a pair's review views depend on (its fits, annotation, persons, body model; a video's frame and
    the spans' signatures), hashed."""
    import hashlib
    import json

    pair = project.pair(pair_id)
    fits = [(f.id, f.kind, f.accepted, f.updated) for f in project.fits(pair_id)]
    persons = [(p.idx, p.keypoints, p.box) for p in project.persons(pair.item_id)]
    state = [REVIEW_CACHE_VERSION, str(project.folder), pair_id, model_name, fits, pair.annotation.to_dict(), persons]
    if frame is not None:
        state += [frame, (pair.extra or {}).get("spans")]
    return hashlib.sha1(json.dumps(state, sort_keys=True, default=str).encode()).hexdigest()


def _cache_file(project: Project, key: str):
    from contactlab import paths

    return paths.cache_dir() / "review" / f"{key}.npz"


def save_views(path, views: dict[str, FitView]) -> None:
    """Write review views to ``path`` (npz, atomically)."""
    import json

    from contactlab.atomic import atomic_path
    from contactlab.workbench.editor import json_safe

    arrays, meta = {}, {}
    for which, view in views.items():
        arrays[f"{which}_vertices"], arrays[f"{which}_depths"] = view.vertices, view.depths
        for p, (projected, target) in enumerate(view.keypoints):
            arrays[f"{which}_kp{p}_projected"], arrays[f"{which}_kp{p}_target"] = projected, target
        meta[which] = {"label": view.label, "metrics": json_safe(view.metrics), "persons": len(view.keypoints)}
    arrays["meta"] = np.array(json.dumps(meta))
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as out:
            np.savez(out, **arrays)


def load_views(path) -> dict[str, FitView] | None:
    """Review views written by :func:`save_views`, or None (absent or unreadable: computed again)."""
    import json

    try:
        with np.load(path) as data:
            meta = json.loads(str(data["meta"]))
            return {which: FitView(m["label"], data[f"{which}_vertices"], m["metrics"], data[f"{which}_depths"],
                                   [(data[f"{which}_kp{p}_projected"], data[f"{which}_kp{p}_target"])
                                    for p in range(m["persons"])])
                    for which, m in meta.items()}
    except (OSError, KeyError, ValueError):
        return None


REVIEW_CACHE_MAX_BYTES = 200 * 1024 * 1024  # about 700 pair states of 300 KB
REVIEW_CACHE_MAX_AGE_S = 60 * 24 * 3600


def prune_review_cache(folder, max_bytes: int = REVIEW_CACHE_MAX_BYTES, max_age_s: float = REVIEW_CACHE_MAX_AGE_S,
                       now: float | None = None) -> int:
    """Bound the kept review views in ``folder``: files unused for ``max_age_s`` go, then the least recently
    used ones until the rest fit in ``max_bytes`` (a read marks a file used). Returns how many went."""
    import os
    import time
    from pathlib import Path

    now = time.time() if now is None else now
    entries = []
    for path in Path(folder).glob("*.npz"):
        try:
            info = path.stat()
        except OSError:  # removed meanwhile (another window)
            continue
        entries.append((info.st_mtime, info.st_size, path))
    entries.sort(key=lambda entry: entry[0], reverse=True)  # newest first
    removed, total = 0, 0
    for used, size, path in entries:
        total += size
        if total > max_bytes or now - used > max_age_s:
            try:
                os.remove(path)
                removed += 1
            except OSError:
                pass
            total -= size
    return removed


def kept_review_fits(project: Project, model, scheme, proxy, pair_id: int, key: str | None = None,
                     frame: int | None = None) -> dict[str, FitView]:
    """:func:`review_fits`, computed once per state of the pair (its fits, annotation, persons) and kept
    on disk (``<cache>/review/``), so a fit is measured once however often it is reviewed. The folder is
    bounded (:func:`prune_review_cache`, after each write): least recently used views go first."""
    import os

    path = _cache_file(project, key or review_key(project, pair_id, model.name, frame))
    views = load_views(path) if path.is_file() else None
    if views is None:
        views = review_fits(project, model, scheme, proxy, pair_id, frame)
        save_views(path, views)
        prune_review_cache(path.parent)
    else:
        try:
            os.utime(path)  # used now: kept longest
        except OSError:
            pass
    return views


def _label(fit) -> str:
    if fit.kind == "reference":
        return f"reference bodies (fit {fit.id})"
    return f"fit {fit.id}{' (accepted)' if fit.accepted else ''}"


def _view(model, scheme, proxy, job, problem, fit, label: str, reference) -> FitView:
    from contactlab.body.posing import posed_vertices, stored_params
    from contactlab.fit.jobs import evaluate_pair
    from contactlab.fit.metrics import penetration_depths

    vertices = posed_vertices(model, stored_params(fit.params, job.person_ids, model, source=label)).cpu().numpy()
    metrics = evaluate_pair(model, scheme, proxy, job, fit, reference)
    return FitView(label, vertices, metrics, penetration_depths(vertices, model.faces, proxy),
                   _keypoints(model, vertices, problem))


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
        self._cache: dict = {}  # review_key -> views (also kept on disk: kept_review_fits)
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

            return kept_review_fits(project, model, scheme, load_proxy(model), pair_key, key, frame)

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

            return kept_review_fits(project, model, scheme, load_proxy(model), pair_id, key)

        self.runner.run(compute, lambda views: self._cache.setdefault(key, views), lambda _message: None)

    def _fit_changed(self) -> None:
        """A fit was kept (or one undone, reverted): measure the open pair's views now, in the background,
        so that review mode shows them at once (once per state of the pair: kept in memory and on disk)."""
        s = self.session
        if self.active or not self.measure_kept or s.editor.candidate is not None or s.pair_key is None \
                or s.model is None or not s.project.fits(s.pair_key):
            return  # (review mode measures what it shows itself)
        self._measure(s.pair_key)

    def next_item(self) -> None:
        self.next_pair()

    def _changed(self) -> None:
        s = self.session
        ann = s.editor.annotation
        key = (s.pair_key, s.frame, None if ann is None else (ann.person_a, ann.person_b))  # frame: a video's
        if self.active and key != self._key and not s.playing:
            self._key = key
            self.refresh()
