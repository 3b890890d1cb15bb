"""What a camera sees of a scene: its placement, noisy keypoints, person boxes.

The camera looks at the pair from a seeded azimuth, elevation and distance;
the bodies are then expressed in its OpenCV frame (x right, y down, z
forward), which is the frame the scene's parameters are stored in.
"""

from __future__ import annotations

import numpy as np
import roma
import torch

from contactlab.body.params import BodyParams
from contactlab.fit.camera import Camera

CONFIDENCE_RANGE = (0.3, 0.95)
# Pixel noise: sigma grows from NOISE_SIGMA_MIN at full confidence to NOISE_SIGMA_MAX at the lowest.
NOISE_SIGMA_MIN = 1.0
NOISE_SIGMA_MAX = 4.0
MAX_MISSING = 3


def look_at(position: np.ndarray, target: np.ndarray, up: np.ndarray = np.array([0.0, 1.0, 0.0])) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) of world -> OpenCV camera at ``position`` looking at ``target``."""
    forward = (target - position) / np.linalg.norm(target - position)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rotation = np.stack([right, down, forward])
    return rotation, -rotation @ position


def orbit_position(target: np.ndarray, azimuth: float, elevation: float, distance: float) -> np.ndarray:
    """A point ``distance`` from ``target``; azimuth 0 is in front (+z), elevation up."""
    direction = np.array([np.sin(azimuth) * np.cos(elevation), np.sin(elevation), np.cos(azimuth) * np.cos(elevation)])
    return target + distance * direction


def to_camera_frame(params: BodyParams, rotation: np.ndarray, translation: np.ndarray) -> BodyParams:
    """The same bodies with global orientation and translation in the camera frame."""
    rot = torch.as_tensor(rotation, dtype=params.transl.dtype)
    shift = torch.as_tensor(translation, dtype=params.transl.dtype)
    global_rot = rot @ roma.rotvec_to_rotmat(params.global_orient)
    return params.replace(global_orient=roma.rotmat_to_rotvec(global_rot), transl=params.transl @ rot.T + shift)


def noisy_keypoints(points_2d: np.ndarray, size: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """(P, K, 3) OpenPose-style (x, y, confidence) from exact (P, K, 2) pixels.

    Each point gets a confidence in :data:`CONFIDENCE_RANGE` and Gaussian noise
    whose sigma shrinks with it; a few points per person, and every point
    outside the image, are missing (0, 0, 0).
    """
    width, height = size
    people, count = points_2d.shape[:2]
    confidence = rng.uniform(*CONFIDENCE_RANGE, size=(people, count))
    share = (CONFIDENCE_RANGE[1] - confidence) / (CONFIDENCE_RANGE[1] - CONFIDENCE_RANGE[0])
    sigma = NOISE_SIGMA_MIN + share * (NOISE_SIGMA_MAX - NOISE_SIGMA_MIN)
    noisy = points_2d + rng.normal(size=points_2d.shape) * sigma[..., None]
    out = np.concatenate([noisy, confidence[..., None]], axis=-1)
    for person in range(people):
        missing = rng.choice(count, size=rng.integers(0, MAX_MISSING + 1), replace=False)
        out[person, missing] = 0.0
    outside = (noisy[..., 0] < 0) | (noisy[..., 0] >= width) | (noisy[..., 1] < 0) | (noisy[..., 1] >= height)
    out[outside] = 0.0
    return out


def person_boxes(vertices_2d: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(P, 4) boxes ``x1, y1, x2, y2`` around each person's projected vertices, clipped to the image."""
    width, height = size
    low = vertices_2d.min(axis=1)
    high = vertices_2d.max(axis=1)
    boxes = np.concatenate([low, high], axis=1)
    return np.clip(boxes, 0.0, [width, height, width, height])


def project(camera: Camera, points: torch.Tensor) -> np.ndarray:
    """(..., 3) camera-frame points to (..., 2) pixels, as numpy."""
    return camera.project(points).detach().cpu().numpy().astype(np.float64)
