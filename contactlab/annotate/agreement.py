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
  geodesic distance, cached per body model and tolerance); F1 = 2 * matched / (facets of one + facets of the other).

:func:`pair_agreement` scores one pair (what the review view shows for the
open pair); :func:`agreement_report` scores many, overall and per annotator.
No Qt, no store: callers pass annotations.
"""

from __future__ import annotations

import functools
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


@functools.lru_cache(maxsize=1)
def _level_onehots() -> dict[str, np.ndarray]:
    """(75, K) membership matrix of each level."""
    result = {}
    for key, level in region_levels().items():
        onehot = np.zeros((NUM_REGIONS, level.num_regions))
        onehot[np.arange(NUM_REGIONS), level.fine_to_coarse] = 1
        result[key] = onehot
    return result


def level_maps(contact_map: np.ndarray) -> dict[str, np.ndarray]:
    """A 75x75 contact map at every level: {"75": map, "37": ..., "17": ..., "9": ...}."""
    fine = contact_map.astype(float)
    return {key: (onehot.T @ fine @ onehot) > 0 for key, onehot in _level_onehots().items()}


def _aligned(first: PairAnnotation, second: PairAnnotation) -> PairAnnotation:
    """``second`` with person A and B in ``first``'s order."""
    if (second.person_a, second.person_b) == (first.person_b, first.person_a) and first.person_a != first.person_b:
        return second.swapped()
    return second


def _facet_pairs(annotation: PairAnnotation) -> np.ndarray:
    pairs = [(c.face_a, c.face_b) for c in annotation.correspondences if c.face_a is not None and c.face_b is not None]
    return np.asarray(pairs, dtype=np.int64).reshape(-1, 2)


class SurfaceDistances:
    """Distances along a body's surface between faces, up to a tolerance: a sparse (F, F) matrix of neighbourhoods.

    Computing every face's neighbourhood takes seconds (one bounded Dijkstra
    per face); :meth:`for_body_model` keeps the result in the cache folder,
    beside the neutral mesh, so later runs load it.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, tolerance: float = DEFAULT_TOLERANCE_M,
                 near=None) -> None:
        self.tolerance = float(tolerance)
        self.near = near if near is not None else _neighbourhoods(_face_graph(vertices, faces), self.tolerance)

    @classmethod
    def for_body_model(cls, body_model: str, tolerance: float = DEFAULT_TOLERANCE_M) -> "SurfaceDistances":
        """From the body model's rest-pose mesh (the cached neutral mesh when there is one), neighbourhoods cached."""
        from contactlab.body.neutral_mesh import neutral_mesh_path, package_version, read_neutral_mesh

        mesh = read_neutral_mesh(body_model)
        if mesh is None:
            from contactlab.body import load_body_model

            model = load_body_model(body_model)
            vertices, faces = np.asarray(model.neutral_vertices()), np.asarray(model.faces)
        else:
            vertices, faces = mesh.vertices, mesh.faces
        version = package_version(body_model)
        if version is None:
            return cls(vertices, faces, tolerance)
        path = neutral_mesh_path(body_model, version).with_name(
            f"{body_model}-{version}-surface-{int(round(tolerance * 1e4))}e-4m.npz")
        near = _read_neighbourhoods(path, len(faces))
        if near is None:
            near = _neighbourhoods(_face_graph(vertices, faces), float(tolerance))
            _write_neighbourhoods(path, near)
        return cls(vertices, faces, tolerance, near)

    def distances(self, sources: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """(len(sources), len(targets)) surface distances, infinity beyond the tolerance."""
        targets = np.asarray(targets)
        out = np.full((len(sources), len(targets)), np.inf)
        indptr, indices, data = self.near.indptr, self.near.indices, self.near.data
        for row, source in enumerate(np.asarray(sources)):
            near = indices[indptr[source]:indptr[source + 1]]
            pos = np.minimum(np.searchsorted(near, targets), max(len(near) - 1, 0))
            hit = (near[pos] == targets) if len(near) else np.zeros(len(targets), bool)
            out[row, hit] = data[indptr[source] + pos[hit]] - _SELF
        return out

    def distance(self, a: int, b: int) -> float:
        """Surface distance from face ``a`` to face ``b``, or infinity beyond the tolerance."""
        return float(self.distances(np.array([a]), np.array([b]))[0, 0])


# Stored distances are shifted by this so that a face's distance to itself is not an implicit zero.
_SELF = 1e-6


def _face_graph(vertices: np.ndarray, faces: np.ndarray):
    """Faces as nodes, shared edges as links weighted by the distance between face centres."""
    from scipy.sparse import coo_matrix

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
    return coo_matrix((np.r_[weight, weight], (np.r_[a, b], np.r_[b, a])), shape=(n, n)).tocsr()


def _neighbourhoods(graph, tolerance: float, batch: int = 512):
    """Sparse (F, F) float32 matrix: distance + _SELF for every face within ``tolerance`` of each face."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    n = graph.shape[0]
    rows, cols, values = [], [], []
    for start in range(0, n, batch):
        dist = dijkstra(graph, indices=np.arange(start, min(n, start + batch)), limit=tolerance * (1 + 1e-9))
        r, c = np.nonzero(dist <= tolerance)
        rows.append(r + start)
        cols.append(c)
        values.append(dist[r, c] + _SELF)
    near = csr_matrix((np.concatenate(values).astype(np.float32), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n))
    near.sort_indices()
    return near


def _read_neighbourhoods(path, num_faces: int):
    from scipy.sparse import csr_matrix

    try:
        with np.load(path) as data:
            near = csr_matrix((data["data"], data["indices"], data["indptr"]), shape=(num_faces, num_faces))
    except (OSError, KeyError, ValueError):
        return None
    return near


def _write_neighbourhoods(path, near) -> None:
    from contactlab.atomic import atomic_path

    with atomic_path(path) as tmp:
        with open(tmp, "wb") as handle:
            np.savez(handle, data=near.data, indices=near.indices, indptr=near.indptr)


def match_facets(first: np.ndarray, second: np.ndarray, distances: SurfaceDistances) -> int:
    """How many (face on A, face on B) of ``first`` match one of ``second`` one to one, both ends within tolerance."""
    if len(first) == 0 or len(second) == 0:
        return 0
    from scipy.optimize import linear_sum_assignment

    cost = distances.distances(first[:, 0], second[:, 0]) + distances.distances(first[:, 1], second[:, 1])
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
