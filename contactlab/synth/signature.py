"""The ground-truth contact signature, read off two posed bodies.

A region pair touches when the smallest distance between its vertices on
the two bodies is under :data:`CONTACT_DISTANCE` (the field's 1.3 cm). For
each touching region pair the closest vertex pair gives the
correspondence: on each side, the facet of that region around the vertex
that lies nearest to the other body, and that vertex.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import cKDTree

CONTACT_DISTANCE = 0.013


@dataclasses.dataclass
class ContactSignature:
    """Touching region pairs of persons A and B and one correspondence each.

    Attributes:
        region_pairs: (N, 2) region of A, region of B.
        facet_pairs: (N, 2) facet of A, facet of B.
        vertex_pairs: (N, 2) vertex of A, vertex of B (the closest pair).
        distances: (N,) smallest distance of each region pair, metres.
    """

    region_pairs: np.ndarray
    facet_pairs: np.ndarray
    vertex_pairs: np.ndarray
    distances: np.ndarray

    def __len__(self) -> int:
        return int(len(self.region_pairs))


def close_vertex_pairs(verts_a: np.ndarray, verts_b: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(M, 2) vertex pairs (a, b) closer than ``radius`` and their (M,) distances."""
    tree_b = cKDTree(verts_b)
    distance, nearest = tree_b.query(verts_a, distance_upper_bound=radius)
    hits_a = np.flatnonzero(np.isfinite(distance))
    pairs = [np.stack([hits_a, nearest[hits_a]], axis=1)]
    dists = [distance[hits_a]]
    # The other direction finds B vertices whose nearest A vertex is not reciprocal.
    tree_a = cKDTree(verts_a)
    distance_b, nearest_a = tree_a.query(verts_b, distance_upper_bound=radius)
    hits_b = np.flatnonzero(np.isfinite(distance_b))
    pairs.append(np.stack([nearest_a[hits_b], hits_b], axis=1))
    dists.append(distance_b[hits_b])
    return np.concatenate(pairs).astype(np.int64), np.concatenate(dists)


def contact_signature(verts_a: np.ndarray, verts_b: np.ndarray, faces: np.ndarray, scheme,
                      radius: float = CONTACT_DISTANCE) -> ContactSignature:
    """The signature of A (``verts_a``) and B (``verts_b``) under a region ``scheme``.

    Vertex pairs closer than ``radius`` are grouped by the region pair of the
    two vertices; each group's closest pair becomes the correspondence.
    """
    pairs, dists = close_vertex_pairs(verts_a, verts_b, radius)
    vertex_region = np.asarray(scheme.vertex_region)
    regions = np.stack([vertex_region[pairs[:, 0]], vertex_region[pairs[:, 1]]], axis=1)
    order = np.lexsort((dists, regions[:, 1], regions[:, 0]))
    regions, pairs, dists = regions[order], pairs[order], dists[order]
    first = np.ones(len(regions), dtype=bool)
    first[1:] = np.any(regions[1:] != regions[:-1], axis=1)
    regions, pairs, dists = regions[first], pairs[first], dists[first]
    face_region = np.asarray(scheme.face_region)
    facets = np.array([[_facet_near(v_a, r_a, verts_a, verts_b[v_b], faces, face_region),
                        _facet_near(v_b, r_b, verts_b, verts_a[v_a], faces, face_region)]
                       for (r_a, r_b), (v_a, v_b) in zip(regions, pairs)], dtype=np.int64).reshape(-1, 2)
    return ContactSignature(region_pairs=regions.astype(np.int64), facet_pairs=facets,
                            vertex_pairs=pairs, distances=dists)


def _facet_near(vertex: int, region: int, verts: np.ndarray, toward: np.ndarray,
                faces: np.ndarray, face_region: np.ndarray) -> int:
    """The facet of ``region`` around ``vertex`` whose centroid is nearest ``toward``.

    Falls back to any facet of the region nearest ``toward`` when none of the
    vertex's facets is in the region (a vertex on a region border).
    """
    around = np.flatnonzero((faces == vertex).any(axis=1))
    candidates = around[face_region[around] == region]
    if len(candidates) == 0:
        candidates = np.flatnonzero(face_region == region)
    centroids = verts[faces[candidates]].mean(axis=1)
    return int(candidates[np.argmin(np.linalg.norm(centroids - toward, axis=1))])
