"""Metrics of two-person fits, as in published work (formats.md), plus a few more.

- :func:`pcc`: fraction of annotated region pairs closer than t, t = 0..0.95 m.
- :func:`contact_scores`: precision / recall / F1 / IoU over 75x75 region pairs,
  a pair predicted in contact when its smallest distance is below 13 mm.
- :func:`interpenetration`: inside-vertex count, deepest point, approximate volume.
- :func:`penetration_depths`: THE inside test (evaluate, bench_real, the live
  fit's numbers and the review heat map all call it): the generalised winding
  number of the other body's full mesh (27 420 faces), both directions, for
  the vertices a normal prefilter leaves. Cost grows with the overlap:
  measured 0.7 s for 400 inside vertices, 4.7 s for 1 500 (one thread,
  loaded machine); a fitted pair has tens, well under a second, so the app
  uses it too. The fit's loss uses its own cheap depth
  (:class:`contactlab.fit.terms.SurfaceOverlap`), never this.
- :func:`outside_contact`: depths with the annotated contact regions left out.
- :func:`reprojection_errors`: pixels per keypoint.
- :func:`mpjpe`, :func:`pa_mpjpe`, :func:`pair_pa_mpjpe`: in mm, on the COCO-17
  keypoints regressed from the vertices (Anny has no SMPL joint set).
Functions take numpy or torch arrays and return plain floats / arrays.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from contactlab.geometry import vertex_normals

PCC_THRESHOLDS = np.round(np.arange(0.0, 0.951, 0.05), 2)
CONTACT_THRESHOLD = 0.013


def _np(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().double().numpy()
    return np.asarray(x, dtype=np.float64)


# -- contact ------------------------------------------------------------------
def region_distances(verts_a, verts_b, pairs: np.ndarray, region_vertices: Sequence[np.ndarray]) -> np.ndarray:
    """(N,) smallest distance (m) between all vertices of each region pair (A, B)."""
    from scipy.spatial import cKDTree

    a, b = _np(verts_a), _np(verts_b)
    out = np.empty(len(pairs))
    for n, (ra, rb) in enumerate(np.asarray(pairs, dtype=np.int64).reshape(-1, 2)):
        out[n] = cKDTree(b[np.asarray(region_vertices[rb])]).query(a[np.asarray(region_vertices[ra])])[0].min()
    return out


def facet_distances(verts_a, verts_b, faces: np.ndarray, facet_pairs: np.ndarray) -> np.ndarray:
    """(M,) distance (m) between the centroids of each clicked facet pair."""
    a, b, f = _np(verts_a), _np(verts_b), np.asarray(faces)
    pairs = np.asarray(facet_pairs, dtype=np.int64).reshape(-1, 2)
    return np.linalg.norm(a[f[pairs[:, 0]]].mean(1) - b[f[pairs[:, 1]]].mean(1), axis=-1)


def pcc(distances: np.ndarray, thresholds: np.ndarray = PCC_THRESHOLDS) -> np.ndarray:
    """PCC(t) x 100 for each threshold: percentage of pairs with distance below t."""
    d = np.asarray(distances, dtype=np.float64)
    if d.size == 0:
        return np.full(len(thresholds), np.nan)
    return 100.0 * (d[None, :] < np.asarray(thresholds)[:, None]).mean(axis=1)


def predicted_contact(verts_a, verts_b, vertex_region_a: np.ndarray, vertex_region_b: np.ndarray,
                      num_regions: int = 75, threshold: float = CONTACT_THRESHOLD) -> np.ndarray:
    """(R, R) bool: region pairs whose smallest vertex distance is below ``threshold``."""
    from scipy.spatial import cKDTree

    tree_b = cKDTree(_np(verts_b))
    pairs = cKDTree(_np(verts_a)).query_ball_tree(tree_b, threshold)
    matrix = np.zeros((num_regions, num_regions), dtype=bool)
    for i, near in enumerate(pairs):
        if near:
            matrix[vertex_region_a[i], vertex_region_b[np.asarray(near)]] = True
    return matrix


def contact_matrix(region_pairs: np.ndarray, num_regions: int = 75) -> np.ndarray:
    """(R, R) bool matrix of annotated region pairs."""
    matrix = np.zeros((num_regions, num_regions), dtype=bool)
    pairs = np.asarray(region_pairs, dtype=np.int64).reshape(-1, 2)
    matrix[pairs[:, 0], pairs[:, 1]] = True
    return matrix


def contact_scores(predicted: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Precision, recall, F1 and IoU of predicted vs true contact matrices."""
    tp = float((predicted & truth).sum())
    fp = float((predicted & ~truth).sum())
    fn = float((~predicted & truth).sum())
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    iou = tp / (tp + fp + fn) if tp + fp + fn else 1.0
    return {"precision": precision, "recall": recall, "f1": f1, "iou": iou}


# -- interpenetration ---------------------------------------------------------
NEAR_RADIUS_M = 0.08


def interpenetration(vertices, faces: np.ndarray, proxy, voxel: float = 0.01, max_grid: int = 5000,
                      radius: float = NEAR_RADIUS_M, *, volume: bool = True,
                      depths: np.ndarray | None = None) -> dict[str, float]:
    """Inside vertices of each body in the other, the deepest one and the shared volume.

    ``vertices`` is (2, V, 3); the inside test is :func:`penetration_depths`
    (the one used everywhere: evaluate, the live fit's candidate, the review
    heat map: full-mesh winding number). The volume (litres) counts points of a grid over the boxes'
    intersection that are inside both proxies (grid step ``voxel``, coarsened
    to at most ``max_grid`` points); ``volume=False`` skips it. ``depths``: the vertices'
    :func:`penetration_depths` when the caller has them.
    """
    from scipy.spatial import cKDTree

    if depths is None:
        depths = penetration_depths(vertices, faces, radius=radius)
    out = interpenetration_summary(depths)
    if volume:
        v = torch.as_tensor(_np(vertices), dtype=torch.float32)
        trees = [cKDTree(v[p].numpy()) for p in range(2)]
        out["volume_l"] = _shared_volume(v, trees, proxy, voxel, max_grid, radius)
    return out


def penetration_depths(vertices, faces: np.ndarray, proxy=None, radius: float = NEAR_RADIUS_M) -> np.ndarray:
    """(2, V): for each vertex inside the other body, its depth: the distance to the other body's surface.

    The one inside test of the project (evaluate, bench_real, the live fit's
    numbers, the review heat map): candidates are the vertices within
    ``radius`` of the other body that lie behind its surface (against the
    normal of its nearest vertex); the generalised winding number of the
    other body's full mesh (``faces``, at least :data:`INSIDE_WINDING`)
    decides which of them are inside. The depth is the exact distance to the
    nearest point of the other body's triangles (:func:`surface_distances`),
    not to its nearest vertex: with Anny's edges of 0.5-1.5 cm the vertex
    distance added up to 0.8 cm to a shallow overlap (docs/fitting.md,
    seventh pass). ``proxy`` is not used any more (the proxy's winding number
    missed shallow overlaps the full mesh has); it is accepted so older
    callers keep working.
    """
    from scipy.spatial import cKDTree

    v = np.asarray(_np(vertices), dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    depths = np.zeros(v.shape[:2])
    for a, b in ((0, 1), (1, 0)):
        distance, nearest = cKDTree(v[b]).query(v[a], distance_upper_bound=radius)
        near = np.flatnonzero(distance < radius)
        behind = near[np.einsum("ij,ij->i", v[a][near] - v[b][nearest[near]], vertex_normals(v[b], faces)[nearest[near]]) < 0]
        if behind.size == 0:
            continue
        inside = behind[full_mesh_winding(v[a][behind], v[b], faces) >= INSIDE_WINDING]
        depths[a, inside] = surface_distances(v[a][inside], v[b], faces, distance[inside])
    return depths


def surface_distances(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """(N,) distance of (N, 3) points to the nearest point of the mesh's triangles.

    open3d's bounding-volume hierarchy finds each point's nearest point on the
    triangles (float32: about 0.1 um at a body's coordinates); ``bound`` (N,),
    the distance to the nearest vertex, caps it. 27 ms for 1 416 inside points
    of two overlapping bodies; testing every face near each point (trimesh)
    took 5-10x as long, and importing trimesh alone 1 s at a first review.
    """
    import open3d as o3d

    points = np.asarray(points, dtype=np.float64)
    bound = np.asarray(bound, dtype=np.float64)
    if len(points) == 0:
        return bound.copy()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(vertices, dtype=np.float32)),
                        o3d.core.Tensor(np.ascontiguousarray(faces, dtype=np.uint32)))
    nearest = scene.compute_closest_points(o3d.core.Tensor(np.ascontiguousarray(points, dtype=np.float32)))
    on_surface = nearest["points"].numpy().astype(np.float64)
    return np.minimum(np.linalg.norm(points - on_surface, axis=-1), bound)


INSIDE_WINDING = 0.5


def full_mesh_winding(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, chunk: int = 1024) -> np.ndarray:
    """(N,) generalised winding number of (N, 3) points against the full (V, 3) mesh (exact)."""
    from contactlab.body.proxy import winding_number

    mesh = torch.as_tensor(vertices, dtype=torch.float32)[None]
    f = torch.as_tensor(faces, dtype=torch.long)
    query = torch.as_tensor(points, dtype=torch.float32)
    with torch.no_grad():
        parts = [winding_number(query[s:s + chunk][None], mesh, f)[0] for s in range(0, len(query), chunk)]
    return torch.cat(parts).numpy() if parts else np.zeros(0)


def outside_contact(depths: np.ndarray, region_pairs, vertex_region: np.ndarray) -> np.ndarray:
    """``depths`` with the vertices of each body's annotated contact regions set to 0.

    Inside the annotated regions a soft-tissue overlap is expected; the
    targets count penetration elsewhere only.
    """
    out = np.array(depths, copy=True)
    pairs = np.asarray(region_pairs, dtype=np.int64).reshape(-1, 2)
    for person in range(2):
        out[person, np.isin(vertex_region, pairs[:, person])] = 0.0
    return out


def interpenetration_summary(depths: np.ndarray) -> dict:
    """Counts and deepest point of :func:`penetration_depths` (no shared volume: fast enough after every fit)."""
    counts = [int((d > 0).sum()) for d in depths]
    return {"inside_a_in_b": counts[0], "inside_b_in_a": counts[1], "inside_vertices": sum(counts),
            "deepest_m": float(depths.max()) if depths.size else 0.0}


def _inside_near(points: np.ndarray, body: torch.Tensor, tree, proxy, radius: float) -> np.ndarray:
    """(N,) bool: points inside ``body``'s proxy, testing only those within ``radius`` of it."""
    result = np.zeros(len(points), dtype=bool)
    near = np.flatnonzero(tree.query(points, distance_upper_bound=radius)[0] < radius)
    if near.size:
        query = torch.as_tensor(points[near], dtype=torch.float32)[None]
        result[near] = proxy.inside(query, body[None])[0].numpy()
    return result


def _shared_volume(v: torch.Tensor, trees, proxy, voxel: float, max_grid: int, radius: float) -> float:
    low = torch.maximum(v[0].amin(0), v[1].amin(0))
    high = torch.minimum(v[0].amax(0), v[1].amax(0))
    if (high <= low).any():
        return 0.0
    extent = (high - low).numpy()
    step = max(voxel, float((np.prod(extent) / max_grid) ** (1 / 3)))
    axes = [np.arange(float(lo) + step / 2, float(hi), step) for lo, hi in zip(low, high)]
    if any(len(a) == 0 for a in axes):
        return 0.0
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    both = _inside_near(grid, v[0], trees[0], proxy, radius)
    if both.any():
        both[both] = _inside_near(grid[both], v[1], trees[1], proxy, radius)
    return float(both.sum()) * step**3 * 1000.0


# -- keypoints and joints -----------------------------------------------------
def reprojection_errors(projected, target) -> np.ndarray:
    """(K,) pixel distance per keypoint; NaN where the target confidence is 0."""
    p, t = _np(projected), _np(target)
    err = np.linalg.norm(p[..., :2] - t[..., :2], axis=-1)
    return np.where(t[..., 2] > 0, err, np.nan)


def procrustes_align(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``source`` (N, 3) after the similarity transform that best fits it to ``target``."""
    mu_s, mu_t = source.mean(0), target.mean(0)
    s, t = source - mu_s, target - mu_t
    u, sigma, vt = np.linalg.svd(s.T @ t)
    d = np.sign(np.linalg.det(u @ vt))
    fix = np.diag([1.0, 1.0, d])
    rotation = u @ fix @ vt
    scale = (sigma * np.diag(fix)).sum() / max((s**2).sum(), 1e-12)
    return scale * s @ rotation + mu_t


def mpjpe(joints, truth) -> float:
    """Mean per-joint position error (mm) after aligning the root (mean joint)."""
    j, t = _np(joints), _np(truth)
    return float(np.linalg.norm((j - j.mean(0)) - (t - t.mean(0)), axis=-1).mean() * 1000.0)


def pa_mpjpe_per_joint(joints, truth) -> np.ndarray:
    """(J,) error (mm) of each joint of one person after the similarity transform (rotation, translation,
    scale; no reflection) that best fits all its ``joints`` to ``truth``."""
    j, t = _np(joints), _np(truth)
    return np.linalg.norm(procrustes_align(j, t) - t, axis=-1) * 1000.0


def pa_mpjpe(joints, truth) -> float:
    """Procrustes-aligned MPJPE (mm) of one person: the mean of :func:`pa_mpjpe_per_joint`."""
    return float(pa_mpjpe_per_joint(joints, truth).mean())


def pair_pa_mpjpe(joints_pair, truth_pair) -> float:
    """PA-MPJPE (mm) with one Procrustes fit over both people's joints (2, J, 3)."""
    j, t = _np(joints_pair).reshape(-1, 3), _np(truth_pair).reshape(-1, 3)
    return float(np.linalg.norm(procrustes_align(j, t) - t, axis=-1).mean() * 1000.0)


# -- summaries ----------------------------------------------------------------
def fit_summary(model, vertices: torch.Tensor, problem, region_vertices: Sequence[np.ndarray] | None) -> dict:
    """Cheap metrics of a fit: contact residuals, PCC and reprojection error."""
    out: dict = {}
    if region_vertices is not None and len(problem.region_pairs):
        distances = region_distances(vertices[0], vertices[1], problem.region_pairs, region_vertices)
        out["region_distances_m"] = distances.tolist()
        out["pcc"] = dict(zip(PCC_THRESHOLDS.tolist(), pcc(distances).tolist()))
    if len(problem.facet_pairs):
        out["facet_distances_m"] = facet_distances(vertices[0], vertices[1], model.faces, problem.facet_pairs).tolist()
    errors = []
    with torch.no_grad():
        for p, (target, layout) in enumerate(zip(problem.keypoints, problem.layouts)):
            projected = problem.camera.project(model.keypoints(vertices[p:p + 1], layout))[0]
            errors.append(reprojection_errors(projected, target))
    out["reprojection_px"] = [float(np.nanmean(e)) for e in errors]
    return out
