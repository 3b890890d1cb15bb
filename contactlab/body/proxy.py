"""A low-resolution proxy mesh of a body, for fast inside/outside tests.

The proxy is built once from the model's neutral mesh by quadric decimation
(open3d), then each proxy vertex is snapped to its nearest full-mesh vertex.
A proxy is therefore just ``vertex_index`` (into the full vertices) plus its
own faces: the posed proxy of any pose is ``vertices[:, vertex_index]``
(exact follow, differentiable, no extra skinning).

Inside tests use the generalised winding number (van Oosterom-Strackee solid
angles): about 1 inside a closed surface, 0 outside. A point is *inside* when
its winding number is at least :data:`INSIDE_THRESHOLD` (0.99, the
convention of formats.md). :func:`winding_number` is the exact sum (torch,
differentiable, chunked); :func:`winding_number_tree` a cluster-tree
approximation (error a few 1e-3) for larger meshes; :func:`inside` tests
only the points within the mesh's bounding box. Pass
:meth:`ProxyMesh.faces_tensor` (the clustered, padded ``tree_faces``) to them.

Use :func:`load_proxy(model) <load_proxy>`: it memoises per model object and
caches the proxy on disk in ``<cache>/proxy/`` (atomic write).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import weakref
from pathlib import Path

import numpy as np
import torch
from torch.utils.checkpoint import checkpoint

from contactlab import paths

INSIDE_THRESHOLD = 0.99
DEFAULT_TARGET_FACES = 2000
# Elements (points x faces) handled per chunk: bounds memory to ~10 tensors of this size.
_CHUNK_ELEMENTS = 1 << 18
# Bumped when the way proxies are built changes (face order, snapping).
_CACHE_FORMAT = "t1"
# Cluster tree of winding_number: faces per leaf cluster, children per cluster,
# and the distance (in cluster radii) beyond which a cluster counts as a dipole.
_LEAF_FACES = 8
_BRANCHING = 4
_FAR_RATIO = 2.0
# Points handled together by the tree walk (bounds the pair lists' memory).
_TREE_POINT_CHUNK = 4096


@dataclasses.dataclass(frozen=True)
class ProxyMesh:
    """A proxy mesh whose vertices are fixed vertices of the full mesh.

    Attributes:
        vertex_index: (P,) int64, full-mesh vertex of each proxy vertex.
        faces: (G, 3) int64, triangles over proxy vertices.
        tree_faces: (G', 3) int64, the same faces ordered into compact clusters
            and padded with degenerate faces (:func:`tree_layout`): what
            :meth:`faces_tensor` gives to :func:`winding_number`.
    """

    vertex_index: np.ndarray
    faces: np.ndarray
    tree_faces: np.ndarray

    @property
    def num_faces(self) -> int:
        return int(self.faces.shape[0])

    def posed(self, vertices: torch.Tensor) -> torch.Tensor:
        """(B, V, 3) full vertices -> (B, P, 3) proxy vertices."""
        index = torch.as_tensor(self.vertex_index, device=vertices.device)
        return vertices.index_select(1, index)

    def faces_tensor(self, device: torch.device | str = "cpu") -> torch.Tensor:
        """Faces for :func:`winding_number` / :func:`inside`: ``tree_faces`` (clustered, padded)."""
        return torch.as_tensor(self.tree_faces, device=device)

    def inside(self, points: torch.Tensor, vertices: torch.Tensor) -> torch.Tensor:
        """(B, N) bool: points inside the body posed as full ``vertices`` (B, V, 3)."""
        return inside(points, self.posed(vertices), self.faces_tensor(points.device))

    def parent_faces(self, faces: np.ndarray) -> np.ndarray:
        """(G,) int64: for each proxy face, a full-mesh face (of the model's (F, 3) ``faces``) at its first
        corner, so that a face colouring of the body colours the proxy too."""
        faces = np.asarray(faces, dtype=np.int64)
        face_at = np.empty(int(faces.max()) + 1, dtype=np.int64)
        face_at[faces.ravel()] = np.repeat(np.arange(len(faces), dtype=np.int64), 3)
        return face_at[self.vertex_index[self.faces[:, 0]]]


# -- building ------------------------------------------------------------
def build_proxy(model, target_faces: int = DEFAULT_TARGET_FACES) -> ProxyMesh:
    """Decimate the neutral mesh of ``model`` and snap it onto its vertices."""
    return build_proxy_from_mesh(np.asarray(model.neutral_vertices()), np.asarray(model.faces), target_faces)


def build_proxy_from_mesh(vertices: np.ndarray, faces: np.ndarray, target_faces: int) -> ProxyMesh:
    """Deterministic proxy of a (V, 3) / (F, 3) mesh with about ``target_faces`` faces."""
    import open3d as o3d
    from scipy.spatial import cKDTree

    mesh = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(vertices.astype(np.float64)),
        o3d.utility.Vector3iVector(faces.astype(np.int32)),
    )
    low = mesh.simplify_quadric_decimation(target_number_of_triangles=int(target_faces))
    low_vertices = np.asarray(low.vertices)
    low_faces = np.asarray(low.triangles, dtype=np.int64)
    _, nearest = cKDTree(vertices).query(low_vertices)
    snapped_faces = np.asarray(nearest, dtype=np.int64)[low_faces]
    vertex_index, proxy_faces = _compact(snapped_faces)
    return ProxyMesh(vertex_index, proxy_faces, tree_layout(vertices[vertex_index], proxy_faces))


def tree_layout(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Faces reordered into the cluster tree of :func:`winding_number`, padded.

    A recursive median split of face centroids (longest axis first) whose
    halves are whole leaves; each leaf holds ``_LEAF_FACES`` consecutive faces,
    padded with degenerate faces (which add nothing to a winding number).
    Consecutive faces are then spatially close: clusters are compact, which
    is what the tree walk relies on for speed (not for correctness).
    """
    centroids = vertices[faces].mean(axis=1)
    top = _cluster_sizes(len(faces))[0]
    out: list[np.ndarray] = []

    def split(index: np.ndarray, capacity: int) -> None:
        if capacity <= _LEAF_FACES or len(index) <= 1:
            filler = np.repeat(faces[index[:1], :1], 3, axis=1)
            out.append(faces[index])
            out.append(np.repeat(filler, capacity - len(index), axis=0))
            return
        points = centroids[index]
        axis = int(np.argmax(points.max(axis=0) - points.min(axis=0)))
        index = index[np.argsort(points[:, axis], kind="stable")]
        left_capacity = (capacity // _LEAF_FACES // 2) * _LEAF_FACES
        right_capacity = capacity - left_capacity
        left = min(left_capacity, max(len(index) - right_capacity, round(len(index) * left_capacity / capacity)))
        split(index[:left], left_capacity)
        split(index[left:], right_capacity)

    split(np.arange(len(faces)), -(-len(faces) // top) * top)
    return np.concatenate(out).astype(np.int64)


def _compact(full_index_faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop degenerate/duplicate faces; (full-mesh index of each vertex, renumbered faces)."""
    f = full_index_faces
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = f[keep]
    # Duplicate faces (same vertex set) would count twice: keep the first.
    _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    f = f[np.sort(first)]
    vertex_index, local = np.unique(f, return_inverse=True)
    return vertex_index.astype(np.int64), local.reshape(-1, 3).astype(np.int64)


# -- caching -------------------------------------------------------------
_MEMO: "weakref.WeakKeyDictionary[object, dict[int, ProxyMesh]]" = weakref.WeakKeyDictionary()


def load_proxy(model, target_faces: int = DEFAULT_TARGET_FACES) -> ProxyMesh:
    """The proxy of ``model``: memoised per model, cached on disk, else built."""
    per_model = _MEMO.setdefault(model, {})
    if target_faces not in per_model:
        per_model[target_faces] = _load_or_build(model, target_faces)
    return per_model[target_faces]


def proxy_cache_path(model, target_faces: int) -> Path:
    """``<cache>/proxy/<name>-<version>-<target>-<mesh hash>.npz``."""
    key = f"{model.name}-{model.version}-{target_faces}-{_mesh_key(model)}-{_CACHE_FORMAT}"
    return paths.cache_dir() / "proxy" / f"{key}.npz"


def _mesh_key(model) -> str:
    """Short hash of the topology and rounded neutral mesh (tells model files apart)."""
    digest = hashlib.sha1(np.ascontiguousarray(model.faces, dtype=np.int64).tobytes())
    rounded = np.round(np.asarray(model.neutral_vertices(), dtype=np.float64), 4)
    digest.update(np.ascontiguousarray(rounded).tobytes())
    return digest.hexdigest()[:12]


def _load_or_build(model, target_faces: int) -> ProxyMesh:
    path = proxy_cache_path(model, target_faces)
    cached = _read_cached(path, model.num_vertices)
    if cached is not None:
        return cached
    proxy = build_proxy(model, target_faces)
    _write_cached(path, proxy)
    return proxy


def _read_cached(path: Path, num_vertices: int) -> ProxyMesh | None:
    try:
        with np.load(path, allow_pickle=False) as data:
            proxy = ProxyMesh(*(data[k].astype(np.int64) for k in ("vertex_index", "faces", "tree_faces")))
    except (OSError, KeyError, ValueError):
        return None
    size = proxy.vertex_index.size
    valid = size and proxy.vertex_index.max() < num_vertices and max(proxy.faces.max(), proxy.tree_faces.max()) < size
    return proxy if valid else None


def _write_cached(path: Path, proxy: ProxyMesh) -> None:
    from contactlab.atomic import atomic_path

    try:
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, vertex_index=proxy.vertex_index, faces=proxy.faces, tree_faces=proxy.tree_faces)
    except OSError:
        pass  # a read-only cache only costs a rebuild next time


# -- winding numbers -----------------------------------------------------
def winding_number_tree(points: torch.Tensor, proxy_vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """(B, N) winding numbers like :func:`winding_number`, by a cluster tree (approximate).

    Consecutive
    faces form a cluster tree (leaves of 8 faces, 8 children per cluster;
    :func:`build_proxy` orders faces so that clusters are compact). A cluster
    farther than twice its radius from a point contributes its dipole term
    ``n . (c - p) / (4 pi |c - p|^3)``, nearer leaf clusters their exact van
    Oosterom-Strackee solid angles (Barill et al. 2018, expansion to order 2).
    Differentiable in points and vertices; the error against
    :func:`winding_number` is a few 1e-3 at most. Work grows as log G
    instead of G, but in eager PyTorch its gathers cost as much as the exact
    matmuls at G = 2000 faces: use it for much larger meshes.
    """
    faces = torch.as_tensor(faces, device=points.device, dtype=torch.long)
    if faces.shape[0] == 0 or points.shape[1] == 0:
        return points.new_zeros(points.shape[:2])
    padded = _pad_faces(faces)
    rows = []
    for b in range(points.shape[0]):
        tree = _ClusterTree(proxy_vertices[b], padded)
        parts = [tree.winding(points[b, start:start + _TREE_POINT_CHUNK])
                 for start in range(0, points.shape[1], _TREE_POINT_CHUNK)]
        rows.append(torch.cat(parts))
    return torch.stack(rows)


def _cluster_sizes(num_faces: int) -> list[int]:
    """Faces per cluster at each tree level, top first (ends with the leaf size)."""
    sizes = [_LEAF_FACES]
    while sizes[-1] * _BRANCHING < num_faces:
        sizes.append(sizes[-1] * _BRANCHING)
    return sizes[::-1]


def _pad_faces(faces: torch.Tensor) -> torch.Tensor:
    """Pad with degenerate faces (zero solid angle, zero area) to whole top clusters."""
    top = _cluster_sizes(faces.shape[0])[0]
    missing = -faces.shape[0] % top
    filler = faces[-1:, :1].expand(missing, 3)
    return torch.cat([faces, filler])


class _ClusterTree:
    """Per-cluster dipoles of one posed mesh, and the tree walk for points."""

    def __init__(self, vertices: torch.Tensor, faces: torch.Tensor) -> None:
        self.corners = vertices[faces]  # (G, 3, 3)
        a, b, c = self.corners.unbind(1)
        self.area_vectors = 0.5 * torch.cross(b - a, c - a, dim=-1)
        self.centroids = self.corners.mean(dim=1)
        self.sizes = _cluster_sizes(faces.shape[0])
        self.levels = [self._level(size) for size in self.sizes]

    def _level(self, size: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(centre, summed area vector, radius) of each cluster of ``size`` faces."""
        areas = self.area_vectors.reshape(-1, size, 3)
        weight = areas.detach().norm(dim=-1)
        total = weight.sum(dim=1, keepdim=True)
        weight = torch.where(total > 0, weight / total.clamp_min(1e-30), 1.0 / size)
        centre = (self.centroids.reshape(-1, size, 3) * weight[..., None]).sum(dim=1)
        corners = self.corners.detach().reshape(-1, size * 3, 3)
        radius = (corners - centre.detach()[:, None]).norm(dim=-1).amax(dim=1)
        spread = self.centroids.reshape(-1, size, 3) - centre[:, None]
        third = torch.einsum("csi,csj,csk->cijk", spread, spread, areas)
        moments = (
            areas.sum(dim=1),
            torch.einsum("csi,csj->cij", spread, areas),
            third.reshape(-1, 9, 3),
            torch.einsum("ckjk->cj", third),
            torch.einsum("ciik->ck", third),
        )
        return centre, moments, radius

    def winding(self, points: torch.Tensor) -> torch.Tensor:
        """(n,) winding numbers of (n, 3) points."""
        n = points.shape[0]
        total = points.new_zeros(n)
        num_top = self.levels[0][0].shape[0]
        point_ids = torch.arange(n, device=points.device).repeat_interleave(num_top)
        cluster_ids = torch.arange(num_top, device=points.device).repeat(n)
        for depth, (centre, moments, radius) in enumerate(self.levels):
            offset = centre[cluster_ids] - points[point_ids]
            distance = offset.norm(dim=-1)
            far = distance.detach() > _FAR_RATIO * radius[cluster_ids]
            far_clusters = cluster_ids[far]
            terms = _far_field(offset[far], distance[far], *(m[far_clusters] for m in moments))
            total = total.index_add(0, point_ids[far], terms)
            point_ids, cluster_ids = point_ids[~far], cluster_ids[~far]
            if depth + 1 < len(self.levels):
                point_ids = point_ids.repeat_interleave(_BRANCHING)
                cluster_ids = (cluster_ids[:, None] * _BRANCHING + torch.arange(_BRANCHING, device=points.device)).reshape(-1)
        return total.index_add(0, *self._leaf_terms(points, point_ids, cluster_ids))

    def _leaf_terms(self, points, point_ids, cluster_ids) -> tuple[torch.Tensor, torch.Tensor]:
        """Exact solid angles of the faces of the near leaf clusters."""
        leaf = self.sizes[-1]
        face_ids = (cluster_ids[:, None] * leaf + torch.arange(leaf, device=points.device)).reshape(-1)
        point_ids = point_ids.repeat_interleave(leaf)
        rel = self.corners[face_ids] - points[point_ids][:, None, :]  # (Q, 3, 3)
        return point_ids, _solid_angle_over_4pi(rel[:, 0], rel[:, 1], rel[:, 2])


def _far_field(offset: torch.Tensor, distance: torch.Tensor, normal: torch.Tensor, second: torch.Tensor,
               third: torch.Tensor, u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Taylor expansion (to second order) of a cluster's winding number, seen from ``offset = c - p``.

    Each face t (area vector a_t, centroid c + d_t) adds f(R + d_t) / 4 pi with
    f(r) = a . r / |r|^3 and R = c - p. Expanded about R with the cluster's
    moments n = sum a_t, T = sum d_t (x) a_t, S = sum d_t (x) d_t (x) a_t
    (``third``, flattened to (9, 3)), u_j = S_kjk, v_k = S_iik:
    order 0 n . R / |R|^3; order 1 tr T / |R|^3 - 3 R.T.R / |R|^5; order 2
    (-6 R.u - 3 R.v) / (2 |R|^5) + 15 S(R, R, R) / (2 |R|^7).
    Order 1 alone is biased on curved clusters (2 % at a sphere's centre).
    """
    r2 = distance.square()
    inv3 = distance.reciprocal() ** 3
    inv5 = inv3 / r2
    column = offset[..., None]
    order0 = (normal * offset).sum(-1) * inv3
    trace = second.diagonal(dim1=-2, dim2=-1).sum(-1)
    order1 = trace * inv3 - 3.0 * (column * (second @ column)).sum((-2, -1)) * inv5
    s_r = (third @ column).reshape(-1, 3, 3)  # S_ijk R_k
    cubic = (column * (s_r @ column)).sum((-2, -1))
    order2 = (-3.0 * (offset * u).sum(-1) - 1.5 * (offset * v).sum(-1)) * inv5 + 7.5 * cubic * inv5 / r2
    return (order0 + order1 + order2) / (4 * math.pi)


def _solid_angle_over_4pi(a: torch.Tensor, b: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    """Van Oosterom-Strackee solid angle of triangles (a, b, c) seen from the origin, / 4 pi."""
    la, lb, lc = a.norm(dim=-1), b.norm(dim=-1), c.norm(dim=-1)
    triple = (a * torch.cross(b, c, dim=-1)).sum(-1)
    denominator = la * lb * lc + (a * b).sum(-1) * lc + (b * c).sum(-1) * la + (c * a).sum(-1) * lb
    return torch.atan2(triple, denominator) / (2.0 * math.pi)


def winding_number(points: torch.Tensor, proxy_vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """(B, N) generalised winding number of (B, N, 3) points w.r.t. a (B, P, 3) mesh.

    About 1 inside a closed, outward-oriented surface, 0 outside. Exact sum
    of van Oosterom-Strackee solid angles over the (G, 3) ``faces``, over
    4 pi, every point against every face (N x G terms, as matmuls).
    Differentiable in both points and vertices; chunked over points
    (recomputed in backward) so memory stays bounded.
    """
    faces = torch.as_tensor(faces, device=points.device, dtype=torch.long)
    # Centre the geometry: the expanded dot products below lose precision far from the origin.
    centre = proxy_vertices.detach().mean(dim=1, keepdim=True)
    points, proxy_vertices = points - centre, proxy_vertices - centre
    chunk = max(1, _CHUNK_ELEMENTS // max(1, faces.shape[0]))
    needs_grad = torch.is_grad_enabled() and (points.requires_grad or proxy_vertices.requires_grad)
    parts = []
    mesh_terms = None if needs_grad or points.shape[1] == 0 else _mesh_terms(proxy_vertices, faces)  # once, not per chunk
    for start in range(0, points.shape[1], chunk):
        block = points[:, start:start + chunk]
        if needs_grad:
            parts.append(checkpoint(_winding_chunk, block, proxy_vertices, faces, use_reentrant=False))
        else:
            parts.append(_winding_of(block, mesh_terms, faces))
    if not parts:
        return points.new_zeros(points.shape[:2])
    return torch.cat(parts, dim=1)


def _winding_chunk(points: torch.Tensor, vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """Winding number of (B, n, 3) points; all (point, face) terms via matmuls.

    With a, b, c the face corners relative to p: the triple product is
    det(A, B, C) - p . (A x B + B x C + C x A) and a . b = A . B - p . (A + B) + |p|^2,
    so each is a (n, 4) x (4, G) product instead of a gather of (n, G, 3).
    """
    return _winding_of(points, _mesh_terms(vertices, faces), faces)


def _mesh_terms(vertices: torch.Tensor, faces: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """The points' matmul partners of :func:`_winding_chunk`, which depend on the mesh only: (B, G, 4) for the
    triple product and the three corner dot products, (B, P, 4) for the distances to the vertices."""
    va, vb, vc = (vertices[:, faces[:, k]] for k in range(3))  # (B, G, 3)

    def augmented(linear: torch.Tensor, constant: torch.Tensor) -> torch.Tensor:
        return torch.cat([linear, constant[..., None]], dim=-1)

    triple = augmented(-(torch.cross(va, vb, dim=-1) + torch.cross(vb, vc, dim=-1) + torch.cross(vc, va, dim=-1)),
                       (va * torch.cross(vb, vc, dim=-1)).sum(-1))
    dot_ab = augmented(-(va + vb), (va * vb).sum(-1))
    dot_bc = augmented(-(vb + vc), (vb * vc).sum(-1))
    dot_ca = augmented(-(vc + va), (vc * va).sum(-1))
    v_aug = torch.cat([-2.0 * vertices, (vertices * vertices).sum(-1, keepdim=True)], dim=-1)  # (B, P, 4)
    return triple, dot_ab, dot_bc, dot_ca, v_aug


def _winding_of(points: torch.Tensor, mesh_terms: tuple[torch.Tensor, ...], faces: torch.Tensor) -> torch.Tensor:
    """Winding number of (B, n, 3) points against the mesh of ``mesh_terms`` (:func:`_mesh_terms`)."""
    triple_terms, ab_terms, bc_terms, ca_terms, v_aug = mesh_terms
    p_aug = torch.cat([points, torch.ones_like(points[..., :1])], dim=-1)  # (B, n, 4)
    p_sq = (points * points).sum(-1, keepdim=True)  # (B, n, 1)

    def affine(terms: torch.Tensor) -> torch.Tensor:
        # p . linear + constant for every (point, face): (B, n, G)
        return p_aug @ terms.transpose(1, 2)

    triple = affine(triple_terms)
    dot_ab = affine(ab_terms) + p_sq
    dot_bc = affine(bc_terms) + p_sq
    dot_ca = affine(ca_terms) + p_sq
    # Distances from each point to each proxy vertex, then per face corner.
    dist = (p_aug @ v_aug.transpose(1, 2) + p_sq).clamp_min(1e-12).sqrt()  # (B, n, P)
    la, lb, lc = (dist[..., faces[:, k]] for k in range(3))
    denominator = la * lb * lc + dot_ab * lc + dot_bc * la + dot_ca * lb
    return torch.atan2(triple, denominator).sum(-1) / (2.0 * math.pi)


def inside(points: torch.Tensor, proxy_vertices: torch.Tensor, faces: torch.Tensor,
           threshold: float = INSIDE_THRESHOLD) -> torch.Tensor:
    """(B, N) bool: winding number >= ``threshold``; only points in the mesh's box are tested."""
    with torch.no_grad():
        low = proxy_vertices.amin(dim=1, keepdim=True)
        high = proxy_vertices.amax(dim=1, keepdim=True)
        in_box = ((points >= low) & (points <= high)).all(dim=-1)  # (B, N)
        result = torch.zeros_like(in_box)
        for b in range(points.shape[0]):
            candidates = in_box[b].nonzero().squeeze(1)
            if candidates.numel():
                w = winding_number(points[b:b + 1, candidates], proxy_vertices[b:b + 1], faces)[0]
                result[b, candidates] = w >= threshold
        return result
