"""Contact suggestions: where two posed bodies are closer than a threshold.

:func:`suggest_contacts` finds the vertex pairs of A and B closer than the
threshold, groups them by region pair and proposes the closest pair of each
group as a correspondence (facet level: a face around each vertex), nearest
first, leaving out region pairs the annotation already has. Arrays in,
values out; no Qt, no store.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from contactlab.annotate.signature import Correspondence

SUGGEST_DISTANCE_M = 0.02


@dataclasses.dataclass(frozen=True)
class Suggestion:
    """One proposed correspondence and how close its two vertices are (metres)."""

    correspondence: Correspondence
    distance: float


def _face_of_vertex(faces: np.ndarray, num_vertices: int, face_region: np.ndarray, vertex_region: np.ndarray) -> np.ndarray:
    """(V,) a face around each vertex, preferring one of the vertex's own region (-1: none)."""
    out = np.full(num_vertices, -1, dtype=np.int64)
    for corner in range(3):
        ids = faces[:, corner]
        same = face_region == vertex_region[ids]
        out[ids[~same]] = np.flatnonzero(~same)
    for corner in range(3):
        ids = faces[:, corner]
        same = face_region == vertex_region[ids]
        out[ids[same]] = np.flatnonzero(same)
    return out


def suggest_contacts(verts_a: np.ndarray, verts_b: np.ndarray, faces: np.ndarray, vertex_region: np.ndarray,
                     face_region: np.ndarray, threshold: float = SUGGEST_DISTANCE_M,
                     existing: tuple[Correspondence, ...] = ()) -> list[Suggestion]:
    """Region pairs of A and B closer than ``threshold``, one facet-level correspondence each, nearest first."""
    from scipy.spatial import cKDTree

    a, b = np.asarray(verts_a, dtype=np.float64), np.asarray(verts_b, dtype=np.float64)
    pairs = cKDTree(a).sparse_distance_matrix(cKDTree(b), threshold, output_type="ndarray")
    if len(pairs) == 0:
        return []
    vertex_region, face_region, faces = np.asarray(vertex_region), np.asarray(face_region), np.asarray(faces)
    region_a, region_b = vertex_region[pairs["i"]], vertex_region[pairs["j"]]
    order = np.lexsort((pairs["v"], region_b, region_a))
    first = np.ones(len(order), dtype=bool)
    first[1:] = (region_a[order][1:] != region_a[order][:-1]) | (region_b[order][1:] != region_b[order][:-1])
    best = order[first]
    best = best[np.argsort(pairs["v"][best], kind="stable")]
    known = {(c.region_a, c.region_b) for c in existing}
    face_of = _face_of_vertex(faces, len(a), face_region, vertex_region)
    out = []
    for k in best:
        ra, rb, va, vb = int(region_a[k]), int(region_b[k]), int(pairs["i"][k]), int(pairs["j"][k])
        if (ra, rb) in known:
            continue
        corr = Correspondence(ra, rb, int(face_of[va]), int(face_of[vb]), va, vb)
        out.append(Suggestion(corr, float(pairs["v"][k])))
    return out
