"""Fit and evaluate the pairs of a project: the glue between store and fitter.

:func:`pair_job` copies what one fit needs out of the store into plain data
(keypoints, camera, correspondences, the pair's latest own fit as warm
start, never a reference fit); :func:`run_job` fits it in any process;
:func:`evaluate_pair` computes the metrics of a stored fit, against the
pair's reference fit when there is one.
"""

from __future__ import annotations

import dataclasses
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
    return PairJob(pair.id, entry, (ann.person_a, ann.person_b), keypoints, layouts,
                   item_camera(item).to_dict(), ann.region_pairs(), facets, init)


def job_problem(job: PairJob, model) -> FitProblem:
    init = None
    if job.init_params is not None:
        init = BodyParams.cat([BodyParams.from_dict(d, expect=model.spec) for d in job.init_params])
    return FitProblem(keypoints=[np.asarray(k, dtype=np.float64) for k in job.keypoints], camera=Camera.from_dict(job.camera),
                      layout=job.layouts, region_pairs=job.region_pairs, facet_pairs=job.facet_pairs,
                      init_params=init, entry=job.entry)


def run_job(job: PairJob, model=None) -> dict[str, Any]:
    """Fit one job; returns ``{"pair_id", "params": {person id: dict}, "metrics"}`` (plain data)."""
    from contactlab.body import load_body_model
    from contactlab.fit.fitter import Fitter

    model = model or load_body_model("anny")
    result = Fitter(model, job_problem(job, model)).run()
    params = {pid: result.params.select(p).to_dict() for p, pid in enumerate(job.person_ids)}
    summary = dict(result.metrics, iterations=result.iterations, reason=result.reason, seconds=result.seconds)
    return {"pair_id": job.pair_id, "params": params, "metrics": summary}


def worker_init() -> None:
    """Process-pool initializer: one torch thread per worker, model loaded once."""
    torch.set_num_threads(1)
    from contactlab.body import load_body_model

    load_body_model("anny")


def evaluate_pair(model, scheme, proxy, job: PairJob, fit, reference=None) -> dict[str, Any]:
    """Metrics of one stored fit (and against ``reference`` when given)."""
    vertices = posed_vertices(model, stored_params(fit.params, job.person_ids, model, source=job.entry))
    problem = job_problem(job, model).checked(75, len(model.faces))
    region_vertices = [scheme.region_vertices(r) for r in range(75)]
    out = metrics.fit_summary(model, vertices, problem, region_vertices if len(problem.region_pairs) else None)
    truth = metrics.contact_matrix(problem.region_pairs)
    predicted = metrics.predicted_contact(vertices[0], vertices[1], scheme.vertex_region, scheme.vertex_region)
    out["contact"] = metrics.contact_scores(predicted, truth)
    out["interpenetration"] = metrics.interpenetration(vertices, model.faces, proxy)
    if reference is not None:
        out.update(_against_reference(model, vertices, stored_params(reference.params, job.person_ids, model)))
    return out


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
