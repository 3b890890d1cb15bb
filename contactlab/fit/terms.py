"""Loss terms of the two-person fit, as plain differentiable tensor functions.

Every function takes posed vertices (``(V, 3)`` or batched ``(B, V, 3)``) and
index arrays, and returns distances or per-term losses. They know nothing of
body models or schedules; :mod:`contactlab.fit.fitter` weighs and sums them.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

# Published fitting code keeps a fixed random subset of 40 vertices per region.
REGION_SUBSET_SIZE = 40


def _as_index(idx: Sequence[int] | np.ndarray | torch.Tensor, device: torch.device) -> torch.Tensor:
    return torch.as_tensor(np.asarray(idx, dtype=np.int64), device=device)


def subset_vertices(idx: Sequence[int] | np.ndarray, max_vertices: int | None = REGION_SUBSET_SIZE, seed: int = 0) -> np.ndarray:
    """A fixed (seeded) random subset of at most ``max_vertices`` of ``idx``, sorted."""
    idx = np.unique(np.asarray(idx, dtype=np.int64))
    if max_vertices is None or len(idx) <= max_vertices:
        return idx
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(idx, size=max_vertices, replace=False))


def region_pair_distance(
    verts_a: torch.Tensor,
    verts_b: torch.Tensor,
    idx_a: Sequence[int] | np.ndarray | torch.Tensor,
    idx_b: Sequence[int] | np.ndarray | torch.Tensor,
    max_vertices: int | None = None,
    seed: int = 0,
) -> torch.Tensor:
    """Smallest distance between vertex set ``idx_a`` of A and ``idx_b`` of B.

    ``verts_a``/``verts_b`` are ``(V, 3)`` or ``(B, V, 3)``; the result is a
    scalar or ``(B,)``. With ``max_vertices`` a fixed random subset of each set
    (seeded by ``seed``) is used, as in published fitting code. Differentiable
    (the gradient flows to the closest vertex pair).
    """
    if max_vertices is not None:
        idx_a = subset_vertices(_np(idx_a), max_vertices, seed)
        idx_b = subset_vertices(_np(idx_b), max_vertices, seed + 1)
    ia = _as_index(_np(idx_a), verts_a.device)
    ib = _as_index(_np(idx_b), verts_b.device)
    if len(ia) == 0 or len(ib) == 0:
        raise ValueError("region_pair_distance needs two non-empty vertex sets")
    pa = verts_a[..., ia, :]
    pb = verts_b[..., ib, :]
    squared = ((pa[..., :, None, :] - pb[..., None, :, :]) ** 2).sum(-1)
    return squared.flatten(-2).min(-1).values.clamp_min(1e-12).sqrt()


def _np(idx) -> np.ndarray:
    if isinstance(idx, torch.Tensor):
        return idx.detach().cpu().numpy()
    return np.asarray(idx, dtype=np.int64)


class RegionSets:
    """Padded per-region vertex subsets, for many region pairs in one batched op.

    ``RegionSets(region_vertices, max_vertices=40, seed=0)`` takes a list (one
    entry per region id) of vertex id arrays; ``index`` is ``(R, S)`` and
    ``mask`` ``(R, S)`` marks real entries.
    """

    def __init__(self, region_vertices: Sequence[np.ndarray], max_vertices: int | None = REGION_SUBSET_SIZE, seed: int = 0) -> None:
        subsets = [subset_vertices(v, max_vertices, seed + 7919 * r) for r, v in enumerate(region_vertices)]
        width = max(1, max(len(s) for s in subsets))
        index = np.zeros((len(subsets), width), dtype=np.int64)
        mask = np.zeros((len(subsets), width), dtype=bool)
        for r, s in enumerate(subsets):
            index[r, : len(s)] = s
            mask[r, : len(s)] = True
        self.index = torch.as_tensor(index)
        self.mask = torch.as_tensor(mask)
        self.sizes = np.array([len(s) for s in subsets])

    @property
    def num_regions(self) -> int:
        return int(self.index.shape[0])


def region_pairs_distance(verts_a: torch.Tensor, verts_b: torch.Tensor, pairs: torch.Tensor, sets: RegionSets) -> torch.Tensor:
    """Smallest distance of each region pair ``pairs[n] = (r_a, r_b)``: ``(..., N)``.

    ``verts_a``/``verts_b`` are ``(V, 3)`` or ``(B, V, 3)``; A's regions come
    from column 0 of ``pairs`` and B's from column 1.
    """
    pairs = torch.as_tensor(pairs, dtype=torch.long)
    ia, ma = sets.index[pairs[:, 0]], sets.mask[pairs[:, 0]]  # (N, S)
    ib, mb = sets.index[pairs[:, 1]], sets.mask[pairs[:, 1]]
    pa = verts_a[..., ia, :]  # (..., N, S, 3)
    pb = verts_b[..., ib, :]
    squared = ((pa[..., :, :, None, :] - pb[..., :, None, :, :]) ** 2).sum(-1)  # (..., N, S, S)
    valid = ma[:, :, None] & mb[:, None, :]
    squared = squared.masked_fill(~valid, float("inf"))
    return squared.flatten(-2).min(-1).values.clamp_min(1e-12).sqrt()


def facet_centroids(verts: torch.Tensor, faces: torch.Tensor, face_ids: torch.Tensor) -> torch.Tensor:
    """``(..., M, 3)`` centroids of the faces ``face_ids`` of a ``(..., V, 3)`` mesh."""
    tri = faces[torch.as_tensor(face_ids, dtype=torch.long)]  # (M, 3)
    return verts[..., tri, :].mean(-2)


def facet_distance(
    verts_a: torch.Tensor,
    faces_a: np.ndarray | torch.Tensor,
    verts_b: torch.Tensor,
    faces_b: np.ndarray | torch.Tensor,
    facet_pairs: np.ndarray | torch.Tensor,
) -> torch.Tensor:
    """Distance between the centroids of each clicked facet pair: ``(..., M)``.

    ``facet_pairs[m] = (face of A, face of B)``. Zero when the facets meet.
    """
    pairs = torch.as_tensor(np.asarray(_np(facet_pairs)), dtype=torch.long)
    ca = facet_centroids(verts_a, torch.as_tensor(_np(faces_a)), pairs[:, 0])
    cb = facet_centroids(verts_b, torch.as_tensor(_np(faces_b)), pairs[:, 1])
    return ((ca - cb) ** 2).sum(-1).clamp_min(1e-12).sqrt()


def gmof(residual: torch.Tensor, sigma: float) -> torch.Tensor:
    """Geman-McClure robust penalty ``sigma^2 r^2 / (sigma^2 + r^2)`` (SMPLify's)."""
    squared = residual**2
    return sigma**2 * squared / (sigma**2 + squared)
