"""Which of a group's finished starts the fit keeps (``fit.fitter.fit_from_best_start``).

Every plausible start (depth order, facing) of a group runs to its end; the
weighted loss at each start's best iterate (the criterion) is close between
starts that reached different minima, and on the real sample the lowest one
was often not the start with the best fit (docs/fitting.md, fifth pass).
:func:`start_quality` measures what the fit is for, from what the fitter
knows (the keypoints, the annotated correspondences, the bodies):

- every annotated region pair's distance on the full regions (the loss uses
  40-vertex subsets), and the clicked facet pairs' distances;
- vertices inside the other body outside the annotated contact regions and
  the deepest (the project's inside test, ``fit.metrics.penetration_depths``;
  the loss uses a cheaper tangent-plane depth);
- the keypoint reprojection per person as a fraction of its keypoint box;
- each person's head turn against its pelvis (:func:`head_turns`), weighed
  only with ``StartSelection.head_turn_veto`` (off: it changed no kept start,
  docs/fitting.md, eighth pass (starts)).

:func:`choose_start` keeps, among the starts whose criterion is within
``margin`` of the lowest, one without overlap outside contact deeper than
``deep_veto`` (a gross overlap), then the one that meets the most annotated
contacts (within ``contact_tol``), then one without overlap outside contact
deeper than ``deep_tol``, then the lowest criterion. Every start is a local
minimum of the same loss; the criterion decides only between starts that
are alike on these.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np
import torch

from contactlab.fit import metrics


@dataclasses.dataclass(frozen=True)
class StartQuality:
    """The convergence quantities of one finished start (see module docstring)."""

    contact_m: list[float]
    facet_m: list[float]
    inside_outside: int
    deepest_outside_m: float
    reprojection: list[float]  # per person: mean px over its keypoints / its keypoint box size
    head_turn: list[float] = dataclasses.field(default_factory=list)  # per person, rad (:func:`head_turns`)


@dataclasses.dataclass(frozen=True)
class StartSelection:
    """How :func:`choose_start` compares finished starts."""

    margin: float = 1.0  # starts with criterion <= (1 + margin) x the lowest are compared
    contact_tol: float = 0.05  # m: an annotated contact within this counts as met
    deep_tol: float = 0.01  # m: overlap outside the annotated regions deeper than this counts against a start
    deep_veto: float = 0.025  # m: ... deeper than this loses against any start without, whatever its contacts
    # rad: a person's head turned further than this against its pelvis (:func:`head_turns`) loses against
    # any start without, before the deep veto; None: not weighed
    head_turn_veto: float | None = None


SELECTION = StartSelection()


def start_quality(model, problem, vertices: torch.Tensor, region_vertices: Sequence[np.ndarray] | None) -> StartQuality:
    """:class:`StartQuality` of ``vertices`` (P, V, 3), the bodies of ``problem``'s persons."""
    faces = np.asarray(model.faces)
    v = vertices.detach()
    contact: list[float] = []
    pairs = np.asarray(problem.region_pairs, dtype=np.int64).reshape(-1, 2)
    people = _people(problem.region_people, len(pairs))
    owner = _vertex_region(model.num_vertices, region_vertices) if region_vertices is not None else None
    inside, deepest = 0, 0.0
    for a, b in problem.person_pairs():
        mask = (people[:, 0] == a) & (people[:, 1] == b)
        flipped = (people[:, 0] == b) & (people[:, 1] == a)
        here = np.concatenate([pairs[mask], pairs[flipped][:, ::-1]])
        if len(here) and region_vertices is not None:
            contact += metrics.region_distances(v[a], v[b], here, region_vertices).tolist()
        depths = metrics.penetration_depths(v[[a, b]], faces)
        if owner is not None and len(here):
            depths = metrics.outside_contact(depths, here, owner)
        inside += int((depths > 0).sum())
        deepest = max(deepest, float(depths.max()))
    facets: list[float] = []
    facet_pairs = np.asarray(problem.facet_pairs, dtype=np.int64).reshape(-1, 2)
    facet_people = _people(problem.facet_people, len(facet_pairs))
    for (fa, fb), (a, b) in zip(facet_pairs, facet_people):
        facets += metrics.facet_distances(v[a], v[b], faces, np.asarray([[fa, fb]])).tolist()
    reprojection = []
    with torch.no_grad():
        turns = head_turns(model.keypoints(v, "coco17"))
        for p, (target, layout) in enumerate(zip(problem.keypoints, problem.layouts)):
            projected = problem.camera.project(model.keypoints(v[p:p + 1], layout))[0]
            errors = metrics.reprojection_errors(projected, target)
            reprojection.append(float(np.nanmean(errors)) / _box_size(np.asarray(target)))
    return StartQuality(contact, facets, inside, deepest, reprojection, turns)


def choose_start(criteria: Sequence[float], qualities: Sequence[StartQuality],
                 selection: StartSelection = SELECTION) -> int:
    """The index of the start to keep (see module docstring); the lowest criterion when nothing else differs."""
    criteria = np.asarray([c if np.isfinite(c) else np.inf for c in criteria], dtype=np.float64)
    lowest = float(criteria.min())
    if not np.isfinite(lowest):
        return 0
    close = [n for n in range(len(criteria)) if criteria[n] <= lowest * (1.0 + selection.margin)]

    def rank(n: int) -> tuple:
        q = qualities[n]
        met = int(np.sum(np.asarray(q.contact_m + q.facet_m) < selection.contact_tol))
        turned = selection.head_turn_veto is not None and max(q.head_turn, default=0.0) > selection.head_turn_veto
        return (turned, q.deepest_outside_m > selection.deep_veto, -met, q.deepest_outside_m > selection.deep_tol, criteria[n])

    return min(close, key=rank)


_COCO = {"left_ear": 3, "right_ear": 4, "left_shoulder": 5, "right_shoulder": 6, "left_hip": 11, "right_hip": 12}


def head_turns(joints: torch.Tensor) -> list[float]:
    """Per person of ``joints`` (P, 17, 3, COCO-17), the angle (radians, 0..pi) between the ears' and the
    hips' left-right axes about the torso's axis: how far the head is turned against the pelvis."""
    j = joints.detach().double()
    c = _COCO
    up = (j[:, c["left_shoulder"]] + j[:, c["right_shoulder"]] - j[:, c["left_hip"]] - j[:, c["right_hip"]]) / 2
    up = up / up.norm(dim=-1, keepdim=True).clamp_min(1e-9)

    def across(left: str, right: str) -> torch.Tensor:
        d = j[:, c[left]] - j[:, c[right]]
        d = d - (d * up).sum(-1, keepdim=True) * up
        return d / d.norm(dim=-1, keepdim=True).clamp_min(1e-9)

    cosine = (across("left_ear", "right_ear") * across("left_hip", "right_hip")).sum(-1).clamp(-1.0, 1.0)
    return torch.arccos(cosine).tolist()


def _people(people, count: int) -> np.ndarray:
    """(N, 2) person indices of N correspondences (None: persons 0 and 1 for all)."""
    if people is None:
        return np.tile(np.asarray([[0, 1]], dtype=np.int64), (count, 1))
    return np.asarray(people, dtype=np.int64).reshape(-1, 2)


def _vertex_region(num_vertices: int, region_vertices: Sequence[np.ndarray]) -> np.ndarray:
    owner = np.full(num_vertices, -1)
    for r, idx in enumerate(region_vertices):
        owner[np.asarray(idx, dtype=np.int64)] = r
    return owner


def _box_size(keypoints: np.ndarray) -> float:
    """Larger side of the box of a person's detected keypoints (at least 32 px), as the keypoint term's."""
    seen = keypoints[keypoints[:, 2] > 0, :2]
    if len(seen) == 0:
        return 32.0
    return max(float((seen.max(0) - seen.min(0)).max()), 32.0)
