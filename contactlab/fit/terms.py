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


def keypoint_loss(projected: torch.Tensor, target: torch.Tensor, box_size: torch.Tensor, box_pixels: float, sigma: float,
                  scale: torch.Tensor | None = None) -> torch.Tensor:
    """Robust reprojection loss of (P, K, 2) projections against (P, K, 3) targets.

    Residuals are rescaled so each person's keypoint box is ``box_pixels``
    wide (box_size is (P,)), passed through Geman-McClure with ``sigma``,
    confidence-weighted and averaged over keypoints, divided by sigma^2 (so a
    residual r much below sigma costs about (r / sigma)^2), then averaged
    over people. ``scale`` ((P, K), optional) multiplies each keypoint's
    cost; the average stays over the confidences, so a scale below 1 lowers
    that keypoint's pull without raising the others'.
    """
    confidence = target[..., 2]
    residual = (projected - target[..., :2]).norm(dim=-1) * (box_pixels / box_size)[:, None]
    cost = confidence * gmof(residual, sigma) if scale is None else confidence * scale * gmof(residual, sigma)
    per_person = cost.sum(-1) / confidence.sum(-1).clamp_min(1e-9)
    return per_person.mean() / sigma**2


LIMB_KEYPOINTS = ("elbow", "wrist", "knee", "ankle", "big_toe", "small_toe", "heel")


def keypoints_near(rest_keypoints: np.ndarray, names: Sequence[str], rest_vertices: np.ndarray,
                   vertex_ids: np.ndarray, radius: float) -> np.ndarray:
    """(K,) bool: the limb keypoints (:data:`LIMB_KEYPOINTS`, either side) of ``names`` whose
    (K, 3) rest position is within ``radius`` (m) of one of ``vertex_ids`` of the (V, 3) rest mesh."""
    near = np.zeros(len(names), dtype=bool)
    if len(vertex_ids) == 0:
        return near
    points = rest_vertices[np.asarray(vertex_ids, dtype=np.int64)]
    for k, name in enumerate(names):
        if name.split("_", 1)[-1] in LIMB_KEYPOINTS:
            near[k] = float(np.min(np.linalg.norm(points - rest_keypoints[k], axis=1))) < radius
    return near


def nearest_distance(points: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """(N,) distance of each of (N, 3) points to its nearest of (M, 3) targets."""
    if points.shape[0] == 0 or targets.shape[0] == 0:
        return points.new_zeros(points.shape[0])
    return torch.cdist(points, targets).min(dim=1).values


def penetration_candidates(points: torch.Tensor, other: torch.Tensor, radius: float) -> torch.Tensor:
    """Indices of (N, 3) points within ``radius`` of a vertex of (M, 3) ``other`` and inside its box."""
    with torch.no_grad():
        low = other.amin(0) - 1e-6
        high = other.amax(0) + 1e-6
        in_box = ((points >= low) & (points <= high)).all(-1)
        index = in_box.nonzero().squeeze(1)
        if index.numel() == 0:
            return index
        close = nearest_distance(points[index], other) < radius
        return index[close]


def vertex_normals(vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """(..., V, 3) unit area-weighted vertex normals of a (..., V, 3) mesh."""
    a, b, c = (vertices[..., faces[:, k], :] for k in range(3))
    face_normals = torch.cross(b - a, c - a, dim=-1)
    normals = torch.zeros_like(vertices)
    for k in range(3):
        normals = normals.index_add(-2, faces[:, k], face_normals)
    return normals / normals.norm(dim=-1, keepdim=True).clamp_min(1e-12)


def inside_by_normals(points: torch.Tensor, other: torch.Tensor, other_normals: torch.Tensor) -> torch.Tensor:
    """(N,) bool: points behind the normal of their nearest vertex of ``other``.

    A cheap inside test that agrees with the winding number for points near
    the surface (within its local thickness), which is what a fit that starts
    from touching bodies meets; :func:`contactlab.body.proxy.inside` is the
    exact test (used by the metrics).
    """
    nearest = torch.cdist(points, other).argmin(dim=1)
    return ((points - other[nearest]) * other_normals[nearest]).sum(-1) < 0


def penetration_loss(
    proxy_a: torch.Tensor,
    proxy_b: torch.Tensor,
    proxy_faces: torch.Tensor,
    radius: float,
    winding_inside=None,
) -> tuple[torch.Tensor, int]:
    """Interpenetration of two posed proxies (P, 3), in both directions.

    Every proxy vertex of one body within ``radius`` of the other and inside
    it is pulled to the nearest proxy vertex of the other body: the loss is
    the sum of those distances (metres); the count of inside vertices is
    returned too. Inside means behind the nearest vertex's normal
    (:func:`inside_by_normals`) or, given ``winding_inside`` (such as
    :func:`contactlab.body.proxy.inside`), a winding number of at least 0.99.
    """
    total = proxy_a.new_zeros(())
    count = 0
    for points, other in ((proxy_a, proxy_b), (proxy_b, proxy_a)):
        candidates = penetration_candidates(points, other, radius)
        if candidates.numel() == 0:
            continue
        with torch.no_grad():
            if winding_inside is None:
                inside = inside_by_normals(points[candidates], other, vertex_normals(other, proxy_faces))
            else:
                inside = winding_inside(points[candidates][None], other[None], proxy_faces)[0]
        index = candidates[inside]
        count += int(index.numel())
        if index.numel():
            total = total + nearest_distance(points[index], other).sum()
    return total, count


def hinge(distances: torch.Tensor, tolerance: float) -> torch.Tensor:
    """``relu(distances - tolerance)``: no pull once a pair is within ``tolerance`` (m); 0 leaves the distances."""
    if tolerance <= 0.0:
        return distances
    return torch.relu(distances - tolerance)


class RegionContact:
    """Smallest distance of each annotated region pair over all the vertices of both regions.

    The 40-vertex subsets of published code (:class:`RegionSets`) sit 0.5-3 cm
    apart where the full regions touch, so a fit that closes them pushes
    touching bodies into each other. Here every ``refresh`` calls the
    ``candidates`` closest vertex pairs of each correspondence are found on
    the full regions (a KD-tree, no gradient); a step's distance is the
    smallest current distance among them, so the gradient flows to the
    pair that is closest now. ``region_vertices`` lists each region's vertex
    ids; ``pairs[n] = (r_a, r_b)`` of persons ``people[n] = (a, b)``.
    """

    def __init__(self, region_vertices: Sequence[np.ndarray], pairs, people, candidates: int = 8, refresh: int = 4) -> None:
        self.regions = [np.asarray(v, dtype=np.int64) for v in region_vertices]
        self.pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        self.people = torch.as_tensor(np.asarray(people, dtype=np.int64).reshape(-1, 2))
        self.candidates, self.refresh = max(1, int(candidates)), max(1, int(refresh))
        if any(len(self.regions[r]) == 0 for r in self.pairs.reshape(-1)):
            raise ValueError("RegionContact needs non-empty regions")
        self._calls = 0
        self._ia = self._ib = None

    def __call__(self, vertices: torch.Tensor) -> torch.Tensor:
        """(N,) distance (m) of each correspondence of the (P, V, 3) ``vertices``."""
        if self._calls % self.refresh == 0:
            self._match(vertices.detach().cpu().numpy())
        self._calls += 1
        pa = vertices[self.people[:, :1], self._ia]  # (N, K, 3)
        pb = vertices[self.people[:, 1:], self._ib]
        return ((pa - pb) ** 2).sum(-1).min(-1).values.clamp_min(1e-12).sqrt()

    def _match(self, v: np.ndarray) -> None:
        from scipy.spatial import cKDTree

        k = self.candidates
        ia = np.zeros((len(self.pairs), k), dtype=np.int64)
        ib = np.zeros_like(ia)
        for n, ((ra, rb), (a, b)) in enumerate(zip(self.pairs, self.people.numpy())):
            region_a, region_b = self.regions[ra], self.regions[rb]
            distance, nearest = cKDTree(v[b][region_b]).query(v[a][region_a])
            order = np.argsort(distance, kind="stable")[:k]
            order = np.resize(order, k)  # a region of fewer than k vertices repeats its pairs
            ia[n], ib[n] = region_a[order], region_b[nearest[order]]
        self._ia, self._ib = torch.as_tensor(ia), torch.as_tensor(ib)


def ground_loss(vertices: torch.Tensor, normal: torch.Tensor, offset: float) -> torch.Tensor:
    """Mean over people of the summed squared depth (m^2) of vertices below the plane."""
    signed = vertices @ normal + offset
    return (torch.relu(-signed) ** 2).sum(-1).mean()


def people_region_distances(vertices: torch.Tensor, people: torch.Tensor, pairs: torch.Tensor, sets: RegionSets) -> torch.Tensor:
    """(N,) smallest distance of region ``pairs[n] = (r_a, r_b)`` between persons ``people[n] = (a, b)``.

    ``vertices`` is (P, V, 3): the correspondences of every pair of an image in one op.
    """
    ia, ma = sets.index[pairs[:, 0]], sets.mask[pairs[:, 0]]  # (N, S)
    ib, mb = sets.index[pairs[:, 1]], sets.mask[pairs[:, 1]]
    pa = vertices[people[:, :1], ia]  # (N, S, 3)
    pb = vertices[people[:, 1:], ib]
    squared = ((pa[:, :, None, :] - pb[:, None, :, :]) ** 2).sum(-1)  # (N, S, S)
    squared = squared.masked_fill(~(ma[:, :, None] & mb[:, None, :]), float("inf"))
    return squared.flatten(-2).min(-1).values.clamp_min(1e-12).sqrt()


def people_facet_distances(vertices: torch.Tensor, faces: torch.Tensor, people: torch.Tensor, pairs: torch.Tensor) -> torch.Tensor:
    """(M,) centroid distance of facet ``pairs[m]`` between persons ``people[m]`` of (P, V, 3) ``vertices``."""
    ca = vertices[people[:, 0][:, None], faces[pairs[:, 0]]].mean(-2)
    cb = vertices[people[:, 1][:, None], faces[pairs[:, 1]]].mean(-2)
    return ((ca - cb) ** 2).sum(-1).clamp_min(1e-12).sqrt()


class SurfaceOverlap:
    """Excess depth of each body's vertices behind another body's surface (full mesh).

    For a vertex ``p`` of A near B, its depth is ``-(p - q) . n_q`` with ``q``
    the nearest vertex of B and ``n_q`` B's normal there (point to tangent
    plane: 0 on the surface, the true depth for shallow overlaps). The cost
    of a vertex is ``relu(depth - allowance)`` where the allowance is
    ``contact_allowance`` for A's vertices in an annotated contact region
    with B (soft tissue may overlap there) and ``-clearance`` elsewhere (kept
    slightly apart). The nearest vertices come from a KD-tree refreshed every
    ``refresh`` calls (they move little between steps); depths and gradients
    use the current vertices.
    """

    def __init__(self, person_pairs: Sequence[tuple[int, int]], allowed: dict[tuple[int, int], np.ndarray],
                 faces: torch.Tensor, radius: float, allowance: float, clearance: float, refresh: int,
                 soft: float = 0.0) -> None:
        self.person_pairs = [tuple(p) for p in person_pairs]
        self.allowed = allowed  # (a, b) -> bool (V,) of A's vertices in its contact regions with B
        self.faces = faces
        self.radius, self.allowance, self.clearance, self.refresh = radius, allowance, clearance, max(1, refresh)
        self.soft = soft  # m: excesses below it cost quadratically (soft_excess)
        self.deepest_outside = 0.0  # m: the last call's deepest depth of a vertex outside the annotated regions
        self._calls = 0
        self._matches: dict[tuple[int, int], tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = {}

    def __call__(self, vertices: torch.Tensor) -> tuple[torch.Tensor, int]:
        """Summed excess depth (m) over both directions of every person pair, and the count of vertices with excess."""
        if self._calls % self.refresh == 0:
            self._match(vertices.detach())
        self._calls += 1
        total, count, self.deepest_outside = vertices.new_zeros(()), 0, 0.0
        for (a, b), (points, nearest, limit, corners, inverse, outside) in self._matches.items():
            if points.numel() == 0:
                continue
            normals = _corner_normals(vertices[b].detach(), corners)[inverse]
            depth = -((vertices[a, points] - vertices[b, nearest]) * normals).sum(-1)
            excess = torch.relu(depth - limit)
            total = total + soft_excess(excess, self.soft).sum()
            count += int((excess.detach() > 0).sum())
            if bool(outside.any()):
                self.deepest_outside = max(self.deepest_outside, float(depth.detach()[outside].max()))
        return total, count

    def _corners(self, nearest: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The faces around the distinct ``nearest`` vertices, as (U, D, 3) corner ids and the (K,) index of each
        of ``nearest`` into them: fixed until the next match, so a step only gathers the current vertices."""
        if not hasattr(self, "_vertex_faces"):
            self._vertex_faces = _vertex_face_table(self.faces)
        distinct, inverse = torch.unique(nearest, return_inverse=True)
        faces = self._vertex_faces[distinct]  # (U, D), -1 padded
        corners = torch.where((faces >= 0)[..., None], self.faces[faces.clamp_min(0)], -1)
        return corners, inverse

    def _match(self, vertices: torch.Tensor) -> None:
        from scipy.spatial import cKDTree

        v = vertices.cpu().numpy()
        self._matches = {}
        for a, b in self.person_pairs:
            low = np.maximum(v[a].min(0), v[b].min(0)) - self.radius
            high = np.minimum(v[a].max(0), v[b].max(0)) + self.radius
            near = [np.flatnonzero(((v[p] >= low) & (v[p] <= high)).all(-1)) for p in (a, b)]
            for (p, q), points, targets in (((a, b), near[0], near[1]), ((b, a), near[1], near[0])):
                if len(points) == 0 or len(targets) == 0:
                    self._matches[(p, q)] = (torch.zeros(0, dtype=torch.long),) * 2 + (torch.zeros(0),) + (None,) * 3
                    continue
                distance, nearest = cKDTree(v[q][targets], balanced_tree=False, compact_nodes=False).query(v[p][points], distance_upper_bound=self.radius)
                close = distance < self.radius
                points, nearest = points[close], targets[nearest[close]]
                allowed = self.allowed.get((p, q))
                in_contact = allowed[points] if allowed is not None else np.zeros(len(points), dtype=bool)
                limit = np.where(in_contact, self.allowance, -self.clearance)
                nearest = torch.as_tensor(nearest)
                self._matches[(p, q)] = (torch.as_tensor(points), nearest, torch.as_tensor(limit, dtype=vertices.dtype),
                                         *self._corners(nearest), torch.as_tensor(~in_contact))


def soft_excess(excess: torch.Tensor, soft: float) -> torch.Tensor:
    """Huber-like cost of non-negative ``excess`` (m): ``e^2 / (2 soft)`` below ``soft``, ``e - soft / 2`` beyond.

    A shallow overlap pushes back in proportion to its depth instead of at full strength, so a vertex
    grazing the other body does not jolt the fit; ``soft`` 0 leaves the excess (linear).
    """
    if soft <= 0.0:
        return excess
    return torch.where(excess < soft, excess**2 / (2.0 * soft), excess - 0.5 * soft)


def _corner_normals(vertices: torch.Tensor, corners: torch.Tensor) -> torch.Tensor:
    """(U, 3) unit area-weighted vertex normals from the (U, D, 3) corner ids of the faces around each vertex
    (-1: no face, counted as none)."""
    present = corners[..., 0] >= 0
    tri = vertices[corners.clamp_min(0)]  # (U, D, 3 corners, 3)
    a, b, c = tri.unbind(-2)
    normals = (torch.cross(b - a, c - a, dim=-1) * present[..., None]).sum(1)
    return normals / normals.norm(dim=-1, keepdim=True).clamp_min(1e-12)


def _vertex_face_table(faces: torch.Tensor) -> torch.Tensor:
    """(V, D) ids of the faces around each vertex, padded with -1."""
    f = faces.cpu().numpy()
    owners = f.reshape(-1)
    face_ids = np.repeat(np.arange(len(f)), 3)
    order = np.argsort(owners, kind="stable")
    owners, face_ids = owners[order], face_ids[order]
    counts = np.bincount(owners, minlength=int(f.max()) + 1)
    table = np.full((len(counts), max(1, counts.max())), -1, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(len(owners)) - starts[owners]
    table[owners, slot] = face_ids
    return torch.as_tensor(table)
