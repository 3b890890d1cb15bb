"""BlazePose's 33 landmarks and how they map to COCO-17 and OpenPose BODY_25.

BlazePose names sides from the person's point of view, as COCO and OpenPose
do. BODY_25's neck and mid-hip are derived (midpoints, the smaller
confidence) by :func:`contactlab.body.keypoints.coco17_to_body25`; its feet
take BlazePose's heels and foot tips (big toes); the small toes have no
counterpart and stay zero (not detected).
"""

from __future__ import annotations

import numpy as np

from contactlab.body.keypoints import BODY25, COCO17, coco17_to_body25

BLAZEPOSE33 = [
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye", "right_eye_outer",
    "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_pinky", "right_pinky",
    "left_index", "right_index", "left_thumb", "right_thumb", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle", "left_heel", "right_heel",
    "left_foot_index", "right_foot_index",
]

# COCO17_FROM_BLAZEPOSE[k] is the BlazePose index of COCO keypoint k (same names).
COCO17_FROM_BLAZEPOSE = [BLAZEPOSE33.index(name) for name in COCO17]

# BODY_25 foot points from BlazePose (big toe = foot tip; small toes are not detected).
BODY25_FEET = {"left_big_toe": "left_foot_index", "left_heel": "left_heel",
               "right_big_toe": "right_foot_index", "right_heel": "right_heel"}


def blazepose_to_coco17(points: np.ndarray) -> np.ndarray:
    """(33, 3) BlazePose points (x, y, confidence) to (17, 3) COCO-17."""
    return np.asarray(points, dtype=np.float64)[COCO17_FROM_BLAZEPOSE]


def blazepose_to_body25(points: np.ndarray) -> np.ndarray:
    """(33, 3) BlazePose points to (25, 3) BODY_25 (neck and mid-hip derived, small toes zero)."""
    points = np.asarray(points, dtype=np.float64)
    out = coco17_to_body25(blazepose_to_coco17(points))
    for target, source in BODY25_FEET.items():
        out[BODY25.index(target)] = points[BLAZEPOSE33.index(source)]
    return out
