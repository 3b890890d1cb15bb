"""2D keypoint layouts: OpenPose BODY_25 and COCO-17, and how they map.

``COCO17_IN_BODY25[k]`` is the BODY_25 index of COCO keypoint ``k`` (the
mapping of ``formats.md``); BODY_25's neck (1) and mid-hip (8) have no COCO
counterpart and are derived as midpoints of the shoulders and of the hips.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch

COCO17 = [
    "nose", "left_eye", "right_eye", "left_ear", "right_ear",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle",
]

BODY25 = [
    "nose", "neck", "right_shoulder", "right_elbow", "right_wrist",
    "left_shoulder", "left_elbow", "left_wrist", "mid_hip",
    "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee",
    "left_ankle", "right_eye", "left_eye", "right_ear", "left_ear",
    "left_big_toe", "left_small_toe", "left_heel",
    "right_big_toe", "right_small_toe", "right_heel",
]

COCO17_IN_BODY25 = [0, 16, 15, 18, 17, 5, 2, 6, 3, 7, 4, 12, 9, 13, 10, 14, 11]

LAYOUTS = {"coco17": COCO17, "body25": BODY25}

# Keypoints a model may lack, given as the mean of others (BODY_25's neck and mid-hip).
DERIVED = {"neck": ("left_shoulder", "right_shoulder"), "mid_hip": ("left_hip", "right_hip")}

# Anny's regressed shoulders sit about 4 cm below the skin at the top of the shoulder,
# lower than OpenPose's and ViTPose's shoulders on the real sample (after a fit the
# detections' upper arm is 16 % / 4 % longer and their torso 7 % / 9 % longer than
# Anny's: docs/fitting.md, seventh pass). The fraction of the way up to that skin
# Anny's shoulders are moved; 0 keeps Anny's regressor: 0.8 removes the bias but
# costs PCC on the real sample's noise runs, so it is not the default.
SHOULDER_LIFT = 0.0


def lift_to_skin(weights: torch.Tensor, rows: list[int], rest_vertices: torch.Tensor, fraction: float,
                 radius: float = 0.02, band: float = 0.005) -> torch.Tensor:
    """(K, V) keypoint vertex weights with the points of ``rows`` moved up towards the skin.

    For each row, the skin straight above its point on the (V, 3) rest mesh
    (y up) is the mean of the vertices within ``radius`` (m, horizontally)
    that lie within ``band`` of the highest of them; the point becomes
    ``(1 - fraction) x point + fraction x that skin``. Still a vertex
    blend, so it follows the pose and shape as the regressed point does.
    """
    out = weights.clone()
    point = weights[rows] @ rest_vertices  # (R, 3)
    for row, (x, y, z) in zip(rows, point.tolist()):
        near = ((rest_vertices[:, 0] - x) ** 2 + (rest_vertices[:, 2] - z) ** 2).sqrt() < radius
        above = near & (rest_vertices[:, 1] > y)
        if not bool(above.any()):
            raise ValueError(f"no rest-mesh vertex above keypoint row {row}")
        top = above & (rest_vertices[:, 1] > rest_vertices[above, 1].max() - band)
        skin = top.to(weights.dtype) / top.sum()
        out[row] = (1.0 - fraction) * weights[row] + fraction * skin
    return out


# Skeleton edges for drawing, as index pairs of each layout.
EDGES = {
    "coco17": [
        (0, 1), (0, 2), (1, 3), (2, 4), (5, 6), (5, 7), (7, 9), (6, 8), (8, 10),
        (5, 11), (6, 12), (11, 12), (11, 13), (13, 15), (12, 14), (14, 16),
    ],
    "body25": [
        (0, 1), (1, 2), (2, 3), (3, 4), (1, 5), (5, 6), (6, 7), (1, 8), (8, 9),
        (9, 10), (10, 11), (8, 12), (12, 13), (13, 14), (0, 15), (15, 17),
        (0, 16), (16, 18), (14, 19), (19, 20), (14, 21), (11, 22), (22, 23), (11, 24),
    ],
}


def layout_names(layout: str) -> list[str]:
    try:
        return LAYOUTS[layout]
    except KeyError:
        raise ValueError(f"unknown keypoint layout {layout!r}; known: {sorted(LAYOUTS)}") from None


def coco17_to_body25(points: np.ndarray) -> np.ndarray:
    """(..., 17, C) COCO points to (..., 25, C) BODY_25; missing points are zeros.

    Neck and mid-hip are the midpoints of the shoulders and hips when both are
    present (confidence, the last channel, taken as the smaller of the two).
    """
    points = np.asarray(points, dtype=np.float64)
    out = np.zeros(points.shape[:-2] + (25, points.shape[-1]))
    out[..., COCO17_IN_BODY25, :] = points
    for target, (a, b) in ((1, (5, 6)), (8, (11, 12))):
        pa, pb = points[..., a, :], points[..., b, :]
        both = (pa[..., -1] > 0) & (pb[..., -1] > 0)
        mid = (pa + pb) / 2
        mid[..., -1] = np.minimum(pa[..., -1], pb[..., -1])
        out[..., target, :] = np.where(both[..., None], mid, 0.0)
    return out


def with_derived_points(points: np.ndarray) -> np.ndarray:
    """(25, C) BODY_25 points with a missing neck / mid-hip (confidence 0) set to the
    midpoint of the shoulders / hips, as :func:`coco17_to_body25` does.

    ViTPose (and any COCO-17 detector written in OpenPose's layout) leaves
    them at zero; the keypoint initialisation needs them for the depth.
    """
    out = np.array(points, dtype=np.float64, copy=True)
    names = {name: i for i, name in enumerate(BODY25)}
    for target, (a, b) in DERIVED.items():
        t, pa, pb = names[target], out[names[a]], out[names[b]]
        if out[t, -1] <= 0 and pa[-1] > 0 and pb[-1] > 0:
            out[t] = (pa + pb) / 2
            out[t, -1] = min(pa[-1], pb[-1])
    return out


def body25_to_coco17(points: np.ndarray) -> np.ndarray:
    """(..., 25, C) BODY_25 points to (..., 17, C) COCO points."""
    return np.asarray(points)[..., COCO17_IN_BODY25, :]


def averaging_matrix(names: list[str], source_names: list[str]) -> torch.Tensor:
    """(K, S) weights giving each keypoint of ``names`` from ``source_names`` points.

    A :data:`DERIVED` keypoint is always the mean of its sources (so BODY_25's
    neck means the same for every model and for 2D data converted from COCO,
    even where a model has its own "neck" joint); others copy the point of
    the same name. ``keypoints = einsum("ks,bsc->bkc", W, points)``.
    """
    import torch  # imported late: the window draws skeletons (layouts, edges) before torch has loaded

    weights = torch.zeros(len(names), len(source_names), dtype=torch.float64)
    for row, name in enumerate(names):
        sources = DERIVED.get(name, (name,))
        for source in sources:
            weights[row, source_names.index(source)] = 1.0 / len(sources)
    return weights
