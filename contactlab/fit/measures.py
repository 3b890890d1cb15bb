"""A fit's review measures: computed once, when the fit is made, and kept with the project.

Review mode judges a fit by its metrics (those of ``contactlab evaluate``),
each vertex's penetration depth into the other body (the heat map) and the
projected keypoints (the reprojection errors drawn on the image). Whoever
makes a fit measures it: ``contactlab fit``'s workers and Ray tasks
(:func:`contactlab.fit.jobs.run_job`), the window when a fit is kept. The
store keeps the measures by fit id (``Project.store_fit_measures``), so the
first review anywhere (another machine of a team) reads them instead of
computing them.

A pair's *before* when it has no other own fit is the fitter's start from
the keypoints: it is measured too (role ``"start"``, with its parameters),
kept under the fit it comes before.

Measures are valid for one state of what they depend on (:func:`measure_state`:
the body model, the pair's keypoints, camera and signature, the reference
fit compared against); a stored measure of another state (an annotation
edited since) is computed again and stored over it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import Any

import numpy as np

MEASURES_VERSION = 1
ROLES = ("fit", "start")
DEPTH_DECIMALS = 6  # micrometres
PIXEL_DECIMALS = 3


@dataclasses.dataclass
class FitMeasures:
    """What review mode shows of one fit, besides its posed vertices.

    Attributes:
        metrics: as ``contactlab evaluate`` writes them.
        depths: (2, V) metres each vertex lies inside the other body (0 outside).
        projected: per person the (K, 2) projected keypoints, pixels.
        params: the measured bodies (person id -> BodyParams dict) of a ``"start"``; None for a stored fit.
    """

    metrics: dict
    depths: np.ndarray
    projected: list[np.ndarray]
    params: dict | None = None

    def to_json(self) -> dict:
        """Plain JSON (NaN as None); depths kept sparse (most vertices are outside)."""
        rows = []
        for person in self.depths:
            inside = np.flatnonzero(person > 0)
            rows.append({"index": inside.tolist(), "m": np.round(person[inside], DEPTH_DECIMALS).tolist()})
        out = {"version": MEASURES_VERSION, "metrics": json_safe(self.metrics),
               "depths": {"vertices": int(self.depths.shape[1]), "inside": rows},
               "projected": [np.round(p, PIXEL_DECIMALS).tolist() for p in self.projected]}
        if self.params is not None:
            out["params"] = self.params
        return out

    @classmethod
    def from_json(cls, data: dict) -> "FitMeasures | None":
        """The measures :meth:`to_json` wrote, or None (another version, damaged: measured again)."""
        try:
            if data.get("version") != MEASURES_VERSION:
                return None
            depths = np.zeros((len(data["depths"]["inside"]), int(data["depths"]["vertices"])))
            for person, row in enumerate(data["depths"]["inside"]):
                depths[person, np.asarray(row["index"], dtype=np.int64)] = row["m"]
            projected = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in data["projected"]]
            return cls(dict(data["metrics"]), depths, projected, data.get("params"))
        except (KeyError, TypeError, ValueError, IndexError):
            return None


def json_safe(value: Any) -> Any:
    """``value`` with NaN and infinities as None and numpy values as Python ones (the store refuses NaN)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def measure_state(model_name: str, job, reference_id: int | None) -> str:
    """What a fit's measures depend on besides the fit itself, hashed: the body model, the pair's
    (:class:`~contactlab.fit.jobs.PairJob`) persons, keypoints, camera and signature, and the reference
    fit compared against."""
    state = [MEASURES_VERSION, model_name, list(job.person_ids), job.keypoints, job.layouts, job.camera,
             [list(p) for p in job.region_pairs], [list(p) for p in job.facet_pairs], reference_id]
    return hashlib.sha1(json.dumps(state, sort_keys=True, default=float).encode()).hexdigest()


def projected_keypoints(model, vertices, problem) -> list[np.ndarray]:
    """Per person the (K, 2) keypoints of ``vertices`` (a (2, V, 3) tensor) projected by the problem's camera."""
    import torch

    out = []
    with torch.no_grad():
        for p, layout in enumerate(problem.layouts):
            joints = model.keypoints(torch.as_tensor(vertices[p:p + 1], dtype=model.dtype), layout)
            out.append(problem.camera.project(joints)[0].cpu().numpy()[:, :2])
    return out


def measure(model, scheme, proxy, job, params: dict, reference=None, problem=None) -> tuple[FitMeasures, Any]:
    """(measures, posed (2, V, 3) vertices) of the bodies ``params`` (person id -> BodyParams dict) of ``job``'s
    pair; metrics against ``reference`` (a stored fit) when given."""
    from contactlab.body.posing import posed_vertices, stored_params
    from contactlab.fit.jobs import evaluate_pair, job_problem

    problem = problem or job_problem(job, model).checked(scheme.num_regions, len(model.faces))
    params = {str(person): body for person, body in params.items()}  # run_job's keys are ints, stored ones text
    vertices = posed_vertices(model, stored_params(params, job.person_ids, model, source=job.entry))
    metrics, depths = evaluate_pair(model, scheme, proxy, job, types_fit(params), reference,
                                    vertices=vertices, problem=problem, with_depths=True)
    return FitMeasures(metrics, depths, projected_keypoints(model, vertices, problem)), vertices


def start_params(model, job, problem=None) -> dict:
    """The fitter's start from the keypoints of ``job``'s pair (review's *before* of a first fit), as
    person id -> BodyParams dict."""
    from contactlab.fit.init import initial_params
    from contactlab.fit.jobs import job_problem

    problem = problem or job_problem(job, model)
    start = initial_params(model, list(problem.keypoints), problem.layouts, problem.camera)
    return {str(pid): start.select(p).to_dict() for p, pid in enumerate(job.person_ids)}


def measure_start(model, scheme, proxy, job, reference=None, problem=None) -> tuple[FitMeasures, Any]:
    """:func:`measure` of the fitter's start from the keypoints (its parameters kept in the measures)."""
    params = start_params(model, job, problem)
    measures, vertices = measure(model, scheme, proxy, job, params, reference, problem)
    measures.params = params
    return measures, vertices


def types_fit(params: dict):
    """A stand-in for a stored fit holding only ``params`` (what :func:`~contactlab.fit.jobs.evaluate_pair` reads)."""
    import types

    return types.SimpleNamespace(params=params)
