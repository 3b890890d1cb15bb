"""A low-resolution proxy mesh of a body, for fast inside/outside tests.

The proxy is built once from the model's neutral mesh by quadric decimation
(open3d), then each proxy vertex is snapped to its nearest full-mesh vertex.
A proxy is therefore just ``vertex_index`` (into the full vertices) plus its
own faces: the posed proxy of any pose is ``vertices[:, vertex_index]``
(exact follow, differentiable, no extra skinning).

Inside tests use the generalised winding number (van Oosterom-Strackee solid
angles): about 1 inside a closed surface, 0 outside. A point is *inside* when
its winding number is at least :data:`INSIDE_THRESHOLD` (0.99, the
convention of formats.md).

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


@dataclasses.dataclass(frozen=True)
class ProxyMesh:
    """A proxy mesh whose vertices are fixed vertices of the full mesh.

    Attributes:
        vertex_index: (P,) int64, full-mesh vertex of each proxy vertex.
        faces: (G, 3) int64, triangles over proxy vertices.
    """

    vertex_index: np.ndarray
    faces: np.ndarray

    @property
    def num_faces(self) -> int:
        return int(self.faces.shape[0])

    def posed(self, vertices: torch.Tensor) -> torch.Tensor:
        """(B, V, 3) full vertices -> (B, P, 3) proxy vertices."""
        index = torch.as_tensor(self.vertex_index, device=vertices.device)
        return vertices.index_select(1, index)

    def faces_tensor(self, device: torch.device | str = "cpu") -> torch.Tensor:
        return torch.as_tensor(self.faces, device=device)

    def inside(self, points: torch.Tensor, vertices: torch.Tensor) -> torch.Tensor:
        """(B, N) bool: points inside the body posed as full ``vertices`` (B, V, 3)."""
        return inside(points, self.posed(vertices), self.faces_tensor(points.device))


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
    return _compact(snapped_faces)


def _compact(full_index_faces: np.ndarray) -> ProxyMesh:
    """Drop degenerate/duplicate faces and renumber vertices compactly."""
    f = full_index_faces
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    f = f[keep]
    # Duplicate faces (same vertex set) would count twice: keep the first.
    _, first = np.unique(np.sort(f, axis=1), axis=0, return_index=True)
    f = f[np.sort(first)]
    vertex_index, local = np.unique(f, return_inverse=True)
    return ProxyMesh(vertex_index=vertex_index.astype(np.int64), faces=local.reshape(-1, 3).astype(np.int64))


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
    return paths.cache_dir() / "proxy" / f"{model.name}-{model.version}-{target_faces}-{_mesh_key(model)}.npz"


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
            proxy = ProxyMesh(vertex_index=data["vertex_index"].astype(np.int64), faces=data["faces"].astype(np.int64))
    except (OSError, KeyError, ValueError):
        return None
    valid = proxy.vertex_index.size and proxy.vertex_index.max() < num_vertices and proxy.faces.max() < proxy.vertex_index.size
    return proxy if valid else None


def _write_cached(path: Path, proxy: ProxyMesh) -> None:
    from contactlab.io.atomic import atomic_path

    try:
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, vertex_index=proxy.vertex_index, faces=proxy.faces)
    except OSError:
        pass  # a read-only cache only costs a rebuild next time


# -- winding numbers -----------------------------------------------------
def winding_number(points: torch.Tensor, proxy_vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """(B, N) generalised winding number of (B, N, 3) points w.r.t. a (B, P, 3) mesh.

    Sum of van Oosterom-Strackee solid angles over the (G, 3) ``faces``, over
    4 pi. Differentiable in both points and vertices; chunked over points
    (recomputed in backward) so memory stays bounded.
    """
    faces = torch.as_tensor(faces, device=points.device, dtype=torch.long)
    # Centre the geometry: the expanded dot products below lose precision far from the origin.
    centre = proxy_vertices.detach().mean(dim=1, keepdim=True)
    points, proxy_vertices = points - centre, proxy_vertices - centre
    chunk = max(1, _CHUNK_ELEMENTS // max(1, faces.shape[0]))
    needs_grad = torch.is_grad_enabled() and (points.requires_grad or proxy_vertices.requires_grad)
    parts = []
    for start in range(0, points.shape[1], chunk):
        block = points[:, start:start + chunk]
        if needs_grad:
            parts.append(checkpoint(_winding_chunk, block, proxy_vertices, faces, use_reentrant=False))
        else:
            parts.append(_winding_chunk(block, proxy_vertices, faces))
    if not parts:
        return points.new_zeros(points.shape[:2])
    return torch.cat(parts, dim=1)


def _winding_chunk(points: torch.Tensor, vertices: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """Winding number of (B, n, 3) points; all (point, face) terms via matmuls.

    With a, b, c the face corners relative to p: the triple product is
    det(A, B, C) - p . (A x B + B x C + C x A) and a . b = A . B - p . (A + B) + |p|^2,
    so each is a (n, 4) x (4, G) product instead of a gather of (n, G, 3).
    """
    va, vb, vc = (vertices[:, faces[:, k]] for k in range(3))  # (B, G, 3)
    p_aug = torch.cat([points, torch.ones_like(points[..., :1])], dim=-1)  # (B, n, 4)
    p_sq = (points * points).sum(-1, keepdim=True)  # (B, n, 1)

    def affine(linear: torch.Tensor, constant: torch.Tensor) -> torch.Tensor:
        # p . linear + constant for every (point, face): (B, n, G)
        return p_aug @ torch.cat([linear, constant[..., None]], dim=-1).transpose(1, 2)

    triple = affine(-(torch.cross(va, vb, dim=-1) + torch.cross(vb, vc, dim=-1) + torch.cross(vc, va, dim=-1)),
                    (va * torch.cross(vb, vc, dim=-1)).sum(-1))
    dot_ab = affine(-(va + vb), (va * vb).sum(-1)) + p_sq
    dot_bc = affine(-(vb + vc), (vb * vc).sum(-1)) + p_sq
    dot_ca = affine(-(vc + va), (vc * va).sum(-1)) + p_sq
    # Distances from each point to each proxy vertex, then per face corner.
    v_aug = torch.cat([-2.0 * vertices, (vertices * vertices).sum(-1, keepdim=True)], dim=-1)  # (B, P, 4)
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
