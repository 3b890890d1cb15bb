"""What review mode shows of one pair, computed without Qt.

For the fit *after* (the pair's current fit) and *before* (the previous own
fit, else the fitter's start from the keypoints) :func:`review_fits` gives
the posed vertices, the metrics of ``contactlab evaluate`` (PCC, residual per
correspondence, interpenetration, reprojection), each vertex's penetration
depth into the other body (the heat map) and the projected keypoints next to
their targets (the reprojection errors drawn on the image).
"""

from __future__ import annotations

import dataclasses
import types

import numpy as np

from contactlab.app.workspace import shown_fit
from contactlab.io.store import Project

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


def review_fits(project: Project, model, scheme, proxy, pair_id: int) -> dict[str, FitView]:
    """``{"after": FitView, "before": FitView}`` of ``pair_id`` (empty when the pair cannot be fitted)."""
    from contactlab.fit.init import initial_params
    from contactlab.fit.jobs import job_problem, pair_job

    pair = project.pair(pair_id)
    job = pair_job(project, project.item(pair.item_id), pair)
    problem = job_problem(job, model).checked(scheme.num_regions, len(model.faces))
    after_fit = shown_fit(project, pair_id)
    own = [f for f in project.fits(pair_id, "fit") if after_fit is None or f.id != after_fit.id]
    reference = project.reference_fit(pair_id)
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


DONE_ITEM_STATUSES = ("reviewed", "rejected", "skipped")
DECIDED_REVIEWS = ("accepted", "rejected")
# Review decision -> (pair review status, item status).
DECISIONS = {"accept": ("accepted", "reviewed"), "send_back": ("needs_changes", "in_progress"),
             "reject": ("rejected", "rejected")}


def needs_review(project: Project, item) -> bool:
    """An item waits for review when it is not done and one of its pairs has a fit and no final decision."""
    if item.status in DONE_ITEM_STATUSES:
        return False
    return any(p.review_status not in DECIDED_REVIEWS and project.fits(p.id) for p in project.pairs(item.id))


def items_to_review(project: Project) -> list:
    return [item for item in project.items() if needs_review(project, item)]


def error_segments(keypoints: list[tuple[np.ndarray, np.ndarray]], min_confidence: float = 0.1) -> np.ndarray:
    """(N, 4) target x, y then model x, y of every confident keypoint of both persons."""
    rows = [np.concatenate([target[:, :2], projected], axis=1)[target[:, 2] > min_confidence]
            for projected, target in keypoints]
    return np.concatenate(rows) if rows else np.zeros((0, 4))
