"""Fit and evaluate the pairs of a project: the glue between store and fitter.

:func:`image_jobs` copies what the fits of a project need out of the store
into plain, picklable data, one :class:`ImageJob` per image: every person in
one of the image's pairs (with keypoints) gets one body, all the image's
pairs are fitted together (keypoints, camera, correspondences, the pairs'
current fits as warm start, never a reference fit, and the annotator's
hints). :func:`run_job` fits a job in any process and returns plain data
(one fit per pair); ``contactlab.cli.fit.store_result`` writes it.
:func:`pair_job` is the same for one pair (the app's live fit);
:func:`evaluate_pair` computes the metrics of a stored fit, against the
pair's reference fit when there is one.

Hints (``pair.extra["fit_hint"]``, set by ``contactlab fit-hint``):
``{"flip": [person id, ...], "front": person id}``: turn those persons by
180 degrees from the keypoints' guess, and put ``front`` nearer the camera
than the pair's other person.
"""

from __future__ import annotations

import dataclasses
import types
from typing import Any

import numpy as np
import torch

from contactlab.body.params import BodyParams
from contactlab.errors import ContactLabError
from contactlab.fit import metrics
from contactlab.body.posing import posed_vertices, stored_params
from contactlab.fit.camera import Camera, item_camera
from contactlab.fit.problem import FitProblem


@dataclasses.dataclass
class PairJob:
    """Plain, picklable data of one pair to fit."""

    pair_id: int
    entry: str
    person_ids: tuple[int, int]
    keypoints: list[list[list[float]]]
    layouts: list[str]
    camera: dict[str, float]
    region_pairs: list[tuple[int, int]]
    facet_pairs: list[tuple[int, int]]
    init_params: list[dict] | None
    flip_facing: tuple[int, ...] = ()
    depth_order: tuple[tuple[int, int], ...] = ()


HINT_KEY = "fit_hint"


def pair_hint(pair) -> dict:
    """The annotator's hint of a pair: ``{"flip": [person ids], "front": person id or None}``."""
    hint = pair.extra.get(HINT_KEY) if isinstance(pair.extra, dict) else None
    hint = hint if isinstance(hint, dict) else {}
    return {"flip": [int(p) for p in hint.get("flip", [])], "front": hint.get("front")}


def _hint_indices(hint: dict, person_ids: list[int], pair_persons: tuple[int, int]) -> tuple[set[int], list[tuple[int, int]]]:
    """(indices to flip, (front, back) index pairs) of one pair's hint, as indices into ``person_ids``."""
    flips = {person_ids.index(p) for p in hint["flip"] if p in person_ids and p in pair_persons}
    order = []
    front = hint["front"]
    if front in pair_persons:
        back = pair_persons[1] if front == pair_persons[0] else pair_persons[0]
        order.append((person_ids.index(front), person_ids.index(back)))
    return flips, order


def pair_job(project, item, pair) -> PairJob:
    """The job of ``pair``: its persons' keypoints, warm-started from its current fit, if any."""
    ann = pair.annotation
    persons = {p.idx: p for p in project.persons(item.id)}
    entry = f"{item.name}_{pair.ord}"
    keypoints, layouts = [], []
    for pid in (ann.person_a, ann.person_b):
        person = persons.get(pid)
        if person is None or not person.keypoints:
            raise ContactLabError(f"person {pid} has no keypoints", entry=entry, field="keypoints")
        keypoints.append(person.keypoints)
        layouts.append(person.layout or "body25")
    facets = [(c.face_a, c.face_b) for c in ann.correspondences if c.face_a is not None and c.face_b is not None]
    current = project.current_fit(pair.id)
    init = None if current is None else [current.params[str(pid)] for pid in (ann.person_a, ann.person_b)]
    ids = [ann.person_a, ann.person_b]
    flips, order = _hint_indices(pair_hint(pair), ids, (ann.person_a, ann.person_b))
    return PairJob(pair.id, entry, (ann.person_a, ann.person_b), keypoints, layouts,
                   item_camera(item).to_dict(), ann.region_pairs(), facets, init, tuple(sorted(flips)), tuple(order))


def job_problem(job, model) -> FitProblem:
    """The :class:`FitProblem` of a :class:`PairJob` or :class:`ImageJob`."""
    init = None
    if job.init_params is not None:
        init = BodyParams.cat([BodyParams.from_dict(d, expect=model.spec) for d in job.init_params])
    people = {}
    if isinstance(job, ImageJob):
        people = dict(region_people=job.region_people, facet_people=job.facet_people)
    return FitProblem(keypoints=[np.asarray(k, dtype=np.float64) for k in job.keypoints], camera=Camera.from_dict(job.camera),
                      layout=job.layouts, region_pairs=job.region_pairs, facet_pairs=job.facet_pairs,
                      init_params=init, entry=job.entry, flip_facing=tuple(job.flip_facing),
                      depth_order=tuple(tuple(o) for o in job.depth_order), **people)


@dataclasses.dataclass
class ImageJob:
    """Plain, picklable data of all the pairs of one image, fitted together (one body per person)."""

    item_id: int
    entry: str
    pair_ids: list[int]
    pair_entries: list[str]
    pair_persons: list[tuple[int, int]]  # person ids (in the image) of each pair
    person_ids: list[int]
    keypoints: list[list[list[float]]]
    layouts: list[str]
    camera: dict[str, float]
    region_pairs: list[tuple[int, int]]
    region_people: list[tuple[int, int]]  # indices into person_ids, one row per region pair
    facet_pairs: list[tuple[int, int]]
    facet_people: list[tuple[int, int]]
    init_params: list[dict] | None
    flip_facing: tuple[int, ...] = ()
    depth_order: tuple[tuple[int, int], ...] = ()
    references: dict = dataclasses.field(default_factory=dict)  # pair id -> (fit id, params): measured against


def image_jobs(project, items, skipped: list[str] | None = None) -> list[ImageJob]:
    """One job per image of ``items`` with at least one pair whose persons have keypoints.

    A pair whose person has no keypoints is left out; a message naming the
    pair is appended to ``skipped``.
    """
    jobs = []
    for item in items:
        job = image_job(project, item, skipped)
        if job is not None:
            jobs.append(job)
    return jobs


def image_job(project, item, skipped: list[str] | None = None) -> ImageJob | None:
    persons = {p.idx: p for p in project.persons(item.id)}
    pairs = []
    for pair in project.pairs(item.id):
        ann, entry = pair.annotation, f"{item.name}_{pair.ord}"
        missing = [pid for pid in (ann.person_a, ann.person_b) if persons.get(pid) is None or not persons[pid].keypoints]
        if missing:
            if skipped is not None:
                skipped.append(f"{entry}: skipped, person {missing[0]} has no keypoints")
            continue
        pairs.append((pair, entry))
    if not pairs:
        return None
    ids = sorted({pid for pair, _ in pairs for pid in (pair.annotation.person_a, pair.annotation.person_b)})
    region_pairs, region_people, facet_pairs, facet_people = [], [], [], []
    flips: set[int] = set()
    order: list[tuple[int, int]] = []
    warm: dict[int, dict] = {}
    for pair, _ in pairs:
        ann = pair.annotation
        people = (ids.index(ann.person_a), ids.index(ann.person_b))
        for ra, rb in ann.region_pairs():
            region_pairs.append((ra, rb))
            region_people.append(people)
        for c in ann.correspondences:
            if c.face_a is not None and c.face_b is not None:
                facet_pairs.append((c.face_a, c.face_b))
                facet_people.append(people)
        pair_flips, pair_order = _hint_indices(pair_hint(pair), ids, (ann.person_a, ann.person_b))
        flips |= pair_flips
        order += pair_order
        current = project.current_fit(pair.id)
        for pid in (ann.person_a, ann.person_b):
            if current is not None and str(pid) in current.params:
                warm.setdefault(pid, current.params[str(pid)])
    init = [warm[pid] for pid in ids] if all(pid in warm for pid in ids) else None
    references = {pair.id: (ref.id, ref.params) for pair, _ in pairs
                  for ref in [project.reference_fit(pair.id)] if ref is not None}
    return ImageJob(item.id, item.name, [p.id for p, _ in pairs], [e for _, e in pairs],
                    [(p.annotation.person_a, p.annotation.person_b) for p, _ in pairs], ids,
                    [persons[pid].keypoints for pid in ids], [persons[pid].layout or "body25" for pid in ids],
                    item_camera(item).to_dict(), region_pairs, region_people, facet_pairs, facet_people, init,
                    tuple(sorted(flips)), tuple(order), references)


def run_job(job, model=None, config=None, callback=None, measure: bool = True) -> dict[str, Any]:
    """Fit one job (an :class:`ImageJob`, or a :class:`PairJob`) in any process.

    Returns plain data: ``{"entry", "seconds", "fits": [{"pair_id", "params":
    {person id: dict}, "metrics", "measures"}, ...]}``, one fit per pair; a person in two
    pairs of the image has the same body in both. ``config`` and ``callback``
    go to the fit (the app's live fit draws each step and stops by raising
    from ``callback``). With ``measure``, each fit's review measures are made here, once
    (:func:`measure_fits`; the store keeps them with the fit).
    """
    from contactlab.body import load_body_model
    from contactlab.fit.fitter import fit_from_best_start

    model = model or load_body_model("anny")
    if isinstance(job, PairJob):
        job = _as_image_job(job)
    result = fit_from_best_start(model, job_problem(job, model), config, callback=callback)
    with torch.no_grad():
        vertices = model.forward(result.params).vertices
    fits = []
    run = dict(iterations=result.iterations, reason=result.reason, seconds=result.seconds,
               seconds_per_pair=result.seconds / len(job.pair_ids), image_pairs=len(job.pair_ids))
    for pair_id, entry, persons in zip(job.pair_ids, job.pair_entries, job.pair_persons):
        index = [job.person_ids.index(pid) for pid in persons]
        params = {pid: result.params.select(i).to_dict() for i, pid in zip(index, persons)}
        summary = metrics.fit_summary(model, vertices[index], _pair_problem(job, index), _regions_if(job, index, model))
        fits.append({"pair_id": pair_id, "entry": entry, "params": params, "metrics": dict(summary, **run)})
    if measure:
        measure_fits(job, fits, model)
    return {"entry": job.entry, "seconds": result.seconds, "fits": fits}


def measure_fits(job: ImageJob, fits: list[dict], model) -> None:
    """Add each fit's review measures (:mod:`contactlab.fit.measures`) to ``run_job``'s plain data:
    ``fit["measures"]`` = ``{role: (state, measures JSON)}``, the start from the keypoints too when the
    job started from them (the pair's first fit)."""
    from contactlab.fit.measures import measure, measure_start, measure_state

    scheme, proxy = _measuring(model)
    for fit in fits:
        pair = pair_of(job, fit["pair_id"])
        reference_id, reference_params = job.references.get(fit["pair_id"], (None, None))
        reference = None if reference_id is None else types.SimpleNamespace(params=reference_params)
        problem = job_problem(pair, model).checked(scheme.num_regions, len(model.faces))
        state = measure_state(model.name, pair, reference_id)
        made = {"fit": measure(model, scheme, proxy, pair, fit["params"], reference, problem)[0]}
        if job.init_params is None:
            made["start"] = measure_start(model, scheme, proxy, pair, reference, problem)[0]
        fit["measures"] = {role: (state, m.to_json()) for role, m in made.items()}


def pair_of(job: ImageJob, pair_id: int) -> PairJob:
    """The :class:`PairJob` of one pair of an image job (what :func:`pair_job` reads from the store)."""
    k = job.pair_ids.index(pair_id)
    persons = tuple(job.pair_persons[k])
    index = [job.person_ids.index(pid) for pid in persons]
    return PairJob(pair_id, job.pair_entries[k], persons, [job.keypoints[i] for i in index],
                   [job.layouts[i] for i in index], job.camera,
                   _pair_rows(job, index, job.region_pairs, job.region_people),
                   _pair_rows(job, index, job.facet_pairs, job.facet_people), None)


_MEASURING: dict[str, tuple] = {}


def _measuring(model) -> tuple:
    """(region scheme, proxy) of ``model``, loaded once per process."""
    if model.name not in _MEASURING:
        from contactlab.annotate.regions import load_region_scheme
        from contactlab.body.proxy import load_proxy

        _MEASURING[model.name] = (load_region_scheme(model.name), load_proxy(model))
    return _MEASURING[model.name]


def _as_image_job(job: PairJob) -> ImageJob:
    return ImageJob(-1, job.entry, [job.pair_id], [job.entry], [tuple(job.person_ids)], list(job.person_ids),
                    job.keypoints, job.layouts, job.camera, job.region_pairs, [(0, 1)] * len(job.region_pairs),
                    job.facet_pairs, [(0, 1)] * len(job.facet_pairs), job.init_params, job.flip_facing, job.depth_order)


def _pair_rows(job: ImageJob, index: list[int], pairs, people) -> list:
    return [tuple(pair) for pair, who in zip(pairs, people) if tuple(who) == tuple(index)]


def _pair_problem(job: ImageJob, index: list[int]) -> FitProblem:
    """The two-person problem of one pair of an image job (for its metrics)."""
    return FitProblem(keypoints=[np.asarray(job.keypoints[i], dtype=np.float64) for i in index],
                      camera=Camera.from_dict(job.camera), layout=[job.layouts[i] for i in index],
                      region_pairs=_pair_rows(job, index, job.region_pairs, job.region_people),
                      facet_pairs=_pair_rows(job, index, job.facet_pairs, job.facet_people), entry=job.entry)


_REGIONS: dict[str, list] = {}


def _regions_if(job: ImageJob, index: list[int], model):
    if not _pair_rows(job, index, job.region_pairs, job.region_people):
        return None
    if model.name not in _REGIONS:
        from contactlab.annotate.regions import NUM_REGIONS, load_region_scheme

        scheme = load_region_scheme(model.name)
        _REGIONS[model.name] = [np.asarray(scheme.region_vertices(r)) for r in range(NUM_REGIONS)]
    return _REGIONS[model.name]


def worker_init() -> None:
    """Process-pool initializer: one torch thread per worker, model loaded once."""
    torch.set_num_threads(1)
    from contactlab.body import load_body_model

    load_body_model("anny")


def evaluate_pair(model, scheme, proxy, job: PairJob, fit, reference=None, *, vertices=None, problem=None,
                  with_depths: bool = False):
    """Metrics of one stored fit (and against ``reference`` when given); with ``with_depths``, (metrics, (2, V)
    penetration depths). ``vertices`` and ``problem``: the fit's posed vertices and the job's checked problem,
    when the caller has them."""
    if vertices is None:
        vertices = posed_vertices(model, stored_params(fit.params, job.person_ids, model, source=job.entry))
    problem = problem or job_problem(job, model).checked(75, len(model.faces))
    region_vertices = [scheme.region_vertices(r) for r in range(75)]
    out = metrics.fit_summary(model, vertices, problem, region_vertices if len(problem.region_pairs) else None)
    truth = metrics.contact_matrix(problem.region_pairs)
    predicted = metrics.predicted_contact(vertices[0], vertices[1], scheme.vertex_region, scheme.vertex_region)
    out["contact"] = metrics.contact_scores(predicted, truth)
    depths = metrics.penetration_depths(vertices, model.faces)
    out["interpenetration"] = metrics.interpenetration(vertices, model.faces, proxy, depths=depths)
    outside = metrics.outside_contact(depths, problem.region_pairs, scheme.vertex_region)
    out["interpenetration_outside_contact"] = metrics.interpenetration_summary(outside)
    if reference is not None:
        out.update(_against_reference(model, vertices, stored_params(reference.params, job.person_ids, model)))
    return (out, depths) if with_depths else out


def _against_reference(model, vertices: torch.Tensor, reference: BodyParams) -> dict[str, Any]:
    truth_vertices = posed_vertices(model, reference)
    with torch.no_grad():
        joints = model.keypoints(vertices, "coco17")
        truth = model.keypoints(truth_vertices, "coco17")
    return {
        "mpjpe_mm": [metrics.mpjpe(joints[p], truth[p]) for p in range(2)],
        "pa_mpjpe_mm": [metrics.pa_mpjpe(joints[p], truth[p]) for p in range(2)],
        "pair_pa_mpjpe_mm": metrics.pair_pa_mpjpe(joints, truth),
    }


def averaged(per_pair: list[dict[str, Any]]) -> dict[str, float]:
    """Mean over pairs of the scalar metrics (lists are averaged first)."""
    flat: dict[str, list[float]] = {}
    for result in per_pair:
        for key, value in _scalars(result):
            flat.setdefault(key, []).append(value)
    return {key: float(np.nanmean(values)) for key, values in flat.items()}


def _scalars(result: dict[str, Any], prefix: str = ""):
    for key, value in result.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            yield from _scalars(value, name + ".")
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            yield name, float(value)
        elif isinstance(value, list) and value and all(isinstance(v, (int, float)) for v in value):
            yield name, float(np.nanmean(value))
