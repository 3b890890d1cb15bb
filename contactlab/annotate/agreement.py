"""How far two annotators agree on the same pairs: contact class, region contact maps, facet correspondences.

For each double-annotated pair (two :class:`PairAnnotation` of the same two
persons) and over a set of them:

- **contact class**: Cohen's kappa over the pairs (classes 0, 1, 2), and the
  raw agreement;
- **region contact maps**: the 75x75 maps compared cell by cell: F1, IoU and
  Cohen's kappa (binary), per pair and pooled over the pairs' cells, at the
  75 regions and at the coarser 37, 17 and 9 levels (a coarse cell is in
  contact when any of its fine cells is);
- **facet correspondences**: those with a facet on both bodies, matched one
  to one when both ends lie within ``tolerance`` metres of each other along
  the body surface (:class:`SurfaceDistances`: shortest paths between face
  centres over shared edges of the rest-pose mesh, an upper bound of the
  geodesic distance); F1 = 2 * matched / (facets of one + facets of the other).

:func:`pair_agreement` scores one pair (what the review view shows for the
open pair); :func:`agreement_report` scores many, overall and per annotator.
No Qt, no store: callers pass annotations.
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

from contactlab.annotate.regions import LEVEL_KEYS, NUM_REGIONS, region_levels
from contactlab.annotate.signature import PairAnnotation

DEFAULT_TOLERANCE_M = 0.05
CLASSES = (0, 1, 2)


def cohen_kappa(first: Sequence[int], second: Sequence[int], classes: Sequence[int] = CLASSES) -> float:
    """Cohen's kappa of two raters' labels (1.0 when they agree on everything, even on one class only)."""
    a, b = np.asarray(first), np.asarray(second)
    if len(a) == 0:
        return float("nan")
    observed = float(np.mean(a == b))
    expected = float(sum(np.mean(a == c) * np.mean(b == c) for c in classes))
    if expected >= 1.0:
        return 1.0 if observed == 1.0 else 0.0
    return (observed - expected) / (1.0 - expected)


def _binary_scores(tp: int, fp: int, fn: int, tn: int) -> dict[str, float]:
    """F1, IoU and kappa of two binary maps from their counts (both empty: perfect agreement)."""
    total = tp + fp + fn + tn
    if tp + fp + fn == 0:
        return {"f1": 1.0, "iou": 1.0, "kappa": 1.0}
    observed = (tp + tn) / total
    expected = ((tp + fp) * (tp + fn) + (fn + tn) * (fp + tn)) / (total * total)
    kappa = 1.0 if expected >= 1.0 else (observed - expected) / (1.0 - expected)
    return {"f1": 2 * tp / (2 * tp + fp + fn), "iou": tp / (tp + fp + fn), "kappa": kappa}


def _counts(a: np.ndarray, b: np.ndarray) -> tuple[int, int, int, int]:
    tp = int(np.sum(a & b))
    fp = int(np.sum(~a & b))
    fn = int(np.sum(a & ~b))
    return tp, fp, fn, int(a.size) - tp - fp - fn


def level_maps(contact_map: np.ndarray) -> dict[str, np.ndarray]:
    """A 75x75 contact map at every level: {"75": map, "37": ..., "17": ..., "9": ...}."""
    result = {}
    for key, level in region_levels().items():
        onehot = np.zeros((NUM_REGIONS, level.num_regions))
        onehot[np.arange(NUM_REGIONS), level.fine_to_coarse] = 1
        result[key] = (onehot.T @ contact_map.astype(float) @ onehot) > 0
    return result


def _aligned(first: PairAnnotation, second: PairAnnotation) -> PairAnnotation:
    """``second`` with person A and B in ``first``'s order."""
    if (second.person_a, second.person_b) == (first.person_b, first.person_a) and first.person_a != first.person_b:
        return second.swapped()
    return second


def _facet_pairs(annotation: PairAnnotation) -> np.ndarray:
    pairs = [(c.face_a, c.face_b) for c in annotation.correspondences if c.face_a is not None and c.face_b is not None]
    return np.asarray(pairs, dtype=np.int64).reshape(-1, 2)


class SurfaceDistances:
    """Distances along a body's surface between faces, within a tolerance (cached per source face)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, tolerance: float = DEFAULT_TOLERANCE_M) -> None:
        from scipy.sparse import coo_matrix

        self.tolerance = float(tolerance)
        faces = np.asarray(faces, dtype=np.int64)
        centres = np.asarray(vertices, dtype=np.float64)[faces].mean(axis=1)
        edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
        owner = np.tile(np.arange(len(faces)), 3)
        order = np.lexsort((edges[:, 1], edges[:, 0]))
        edges, owner = edges[order], owner[order]
        same = np.all(edges[1:] == edges[:-1], axis=1)
        a, b = owner[:-1][same], owner[1:][same]
        weight = np.linalg.norm(centres[a] - centres[b], axis=1) + 1e-9
        n = len(faces)
        self.graph = coo_matrix((np.r_[weight, weight], (np.r_[a, b], np.r_[b, a])), shape=(n, n)).tocsr()
        self._rows: dict[int, dict[int, float]] = {}

    @classmethod
    def for_body_model(cls, body_model: str, tolerance: float = DEFAULT_TOLERANCE_M) -> "SurfaceDistances":
        """From the body model's rest-pose mesh (the cached neutral mesh when there is one)."""
        from contactlab.body.neutral_mesh import read_neutral_mesh

        mesh = read_neutral_mesh(body_model)
        if mesh is not None:
            return cls(mesh.vertices, mesh.faces, tolerance)
        from contactlab.body import load_body_model

        model = load_body_model(body_model)
        return cls(np.asarray(model.neutral_vertices()), np.asarray(model.faces), tolerance)

    def prepare(self, sources: Iterable[int], batch: int = 128) -> None:
        """Compute the neighbourhoods of ``sources`` not cached yet (batched shortest paths)."""
        from scipy.sparse.csgraph import dijkstra

        missing = sorted({int(s) for s in sources} - self._rows.keys())
        for start in range(0, len(missing), batch):
            chunk = missing[start:start + batch]
            dist = dijkstra(self.graph, indices=chunk, limit=self.tolerance * (1 + 1e-9))
            for source, row in zip(chunk, dist):
                near = np.flatnonzero(np.isfinite(row))
                self._rows[source] = dict(zip(near.tolist(), row[near].tolist()))

    def distance(self, a: int, b: int) -> float:
        """Surface distance from face ``a`` to face ``b``, or infinity beyond the tolerance."""
        self.prepare([a])
        return self._rows[int(a)].get(int(b), float("inf"))


def match_facets(first: np.ndarray, second: np.ndarray, distances: SurfaceDistances) -> int:
    """How many (face on A, face on B) of ``first`` match one of ``second`` one to one, both ends within tolerance."""
    if len(first) == 0 or len(second) == 0:
        return 0
    from scipy.optimize import linear_sum_assignment

    distances.prepare(first.ravel())
    cost = np.full((len(first), len(second)), np.inf)
    for i, (fa, fb) in enumerate(first):
        for j, (sa, sb) in enumerate(second):
            da, db = distances.distance(fa, sa), distances.distance(fb, sb)
            if da <= distances.tolerance and db <= distances.tolerance:
                cost[i, j] = da + db
    if not np.isfinite(cost).any():
        return 0
    big = 1e6
    rows, cols = linear_sum_assignment(np.where(np.isfinite(cost), cost, big))
    return int(np.sum(cost[rows, cols] < big))


def pair_agreement(first: PairAnnotation, second: PairAnnotation,
                   distances: SurfaceDistances | None = None) -> dict:
    """The figures of one double-annotated pair (contact classes, maps at every level, facets when ``distances``)."""
    second = _aligned(first, second)
    maps_a, maps_b = level_maps(first.contact_map()), level_maps(second.contact_map())
    result: dict = {
        "contact_class": [first.contact_class, second.contact_class],
        "regions": {key: _binary_scores(*_counts(maps_a[key], maps_b[key])) for key in LEVEL_KEYS},
        "_counts": {key: _counts(maps_a[key], maps_b[key]) for key in LEVEL_KEYS},
    }
    facets_a, facets_b = _facet_pairs(first), _facet_pairs(second)
    if distances is not None and (len(facets_a) or len(facets_b)):
        matched = match_facets(facets_a, facets_b, distances)
        result["facets"] = {"matched": matched, "first": len(facets_a), "second": len(facets_b),
                            "f1": 2 * matched / (len(facets_a) + len(facets_b))}
    return result


def summary(per_pair: list[dict]) -> dict:
    """Pooled figures over scored pairs (:func:`pair_agreement` results)."""
    classes = [p["contact_class"] for p in per_pair]
    result: dict = {"pairs": len(per_pair)}
    if not per_pair:
        return result
    first, second = [c[0] for c in classes], [c[1] for c in classes]
    result["contact_class"] = {"kappa": cohen_kappa(first, second),
                               "agreement": float(np.mean(np.asarray(first) == np.asarray(second)))}
    regions = {}
    for key in LEVEL_KEYS:
        pooled = np.sum([p["_counts"][key] for p in per_pair], axis=0)
        scores = _binary_scores(*map(int, pooled))
        scores["mean_f1"] = float(np.mean([p["regions"][key]["f1"] for p in per_pair]))
        scores["mean_iou"] = float(np.mean([p["regions"][key]["iou"] for p in per_pair]))
        regions[key] = scores
    result["regions"] = regions
    facets = [p["facets"] for p in per_pair if "facets" in p]
    if facets:
        matched = sum(f["matched"] for f in facets)
        total = sum(f["first"] + f["second"] for f in facets)
        result["facets"] = {"pairs": len(facets), "matched": matched, "f1": 2 * matched / total if total else 1.0}
    return result


def agreement_report(doubles: Iterable[tuple[str, PairAnnotation, str, PairAnnotation, dict]],
                     distances: SurfaceDistances | None = None) -> dict:
    """Overall and per-annotator figures of ``(first name, first, second name, second, info)`` tuples.

    ``info`` (e.g. pair id and item name) is copied into each per-pair entry.
    """
    doubles = list(doubles)
    if distances is not None:
        distances.prepare(int(f) for _, first, _, _, _ in doubles for f in _facet_pairs(first).ravel())
    per_pair, by_annotator = [], {}
    for first_name, first, second_name, second, info in doubles:
        scored = pair_agreement(first, second, distances)
        per_pair.append(scored | info | {"first": first_name, "second": second_name})
        for name in {first_name, second_name}:
            by_annotator.setdefault(name, []).append(scored)
    public = [{k: v for k, v in p.items() if not k.startswith("_")} for p in per_pair]
    return {
        "tolerance_m": None if distances is None else distances.tolerance,
        "overall": summary(per_pair),
        "per_annotator": {name: summary(scored) for name, scored in sorted(by_annotator.items())},
        "per_pair": public,
    }
