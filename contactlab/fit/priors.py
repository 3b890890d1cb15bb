"""Pose and shape priors for Anny in its ``local-ref`` parameterization.

Anny's local-ref rotations are expressed in axes aligned with the rest-pose
(Anny) frame: component 0 turns about the body's left-right axis (flexion
and extension), component 1 about its front-back axis (abduction, side
bending), component 2 about its vertical axis (twist). Checked by rotating
each bone and watching the keypoints: +x on ``lowerleg01`` moves the ankle
backwards (knee flexion).

The prior is deliberately simple (no learned pose distribution): a
quadratic pull of every rotation towards the rest pose, weighted per joint,
plus a squared hinge outside per-joint, per-axis bounds. The bounds are
generous anatomical ranges split over the bones of a chain (Anny has two
bones for each thigh, shin, upper arm and forearm, five spine bones and four
neck/head bones).
"""

from __future__ import annotations

import numpy as np
import torch

# (low, high) per axis (flexion x, abduction y', twist z') in radians, per bone kind.
_LIMITS = {
    "upperleg01": ((-1.4, 0.5), (-0.6, 0.6), (-0.5, 0.5)),
    "upperleg02": ((-0.6, 0.25), (-0.25, 0.25), (-0.4, 0.4)),
    "lowerleg01": ((-0.05, 2.3), (-0.1, 0.1), (-0.3, 0.3)),
    "lowerleg02": ((-0.05, 0.5), (-0.05, 0.05), (-0.3, 0.3)),
    "foot": ((-0.7, 0.7), (-0.4, 0.4), (-0.4, 0.4)),
    "spine": ((-0.35, 0.3), (-0.2, 0.2), (-0.25, 0.25)),
    "clavicle": ((-0.35, 0.35), (-0.35, 0.35), (-0.35, 0.35)),
    "shoulder01": ((-0.5, 0.5), (-0.5, 0.5), (-0.5, 0.5)),
    "upperarm01": ((-1.6, 1.6), (-1.6, 1.6), (-1.6, 1.6)),
    "upperarm02": ((-0.8, 0.8), (-0.6, 0.6), (-0.9, 0.9)),
    "lowerarm01": ((-1.6, 1.6), (-1.6, 1.6), (-1.6, 1.6)),
    "lowerarm02": ((-0.5, 0.5), (-0.4, 0.4), (-0.9, 0.9)),
    "wrist": ((-1.2, 1.2), (-0.6, 0.6), (-0.8, 0.8)),
    "neck": ((-0.35, 0.35), (-0.3, 0.3), (-0.45, 0.45)),
    "head": ((-0.5, 0.5), (-0.35, 0.35), (-0.5, 0.5)),
}

# Weight of the quadratic pull to rest, per bone kind (helper bones pulled harder).
_PULL = {"upperleg02": 4.0, "lowerleg02": 4.0, "upperarm02": 4.0, "lowerarm02": 4.0, "shoulder01": 2.0, "clavicle": 2.0}

SHAPE_MEAN = 0.5


def _kind(bone: str) -> str:
    stem = bone.split(".")[0]
    for prefix in ("spine", "neck"):
        if stem.startswith(prefix):
            return prefix
    return stem


def joint_limits(pose_joint_names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(J, 3) lower and upper bounds; right-side bones mirror axes 1 and 2."""
    low = np.zeros((len(pose_joint_names), 3))
    high = np.zeros((len(pose_joint_names), 3))
    for j, bone in enumerate(pose_joint_names):
        limits = np.array(_LIMITS[_kind(bone)], dtype=np.float64)
        if bone.endswith(".R"):
            limits[1:] = -limits[1:, ::-1]
        low[j], high[j] = limits[:, 0], limits[:, 1]
    return low, high


def pull_weights(pose_joint_names: list[str]) -> np.ndarray:
    """(J,) weight of each bone's quadratic pull towards the rest pose."""
    return np.array([_PULL.get(_kind(b), 1.0) for b in pose_joint_names])


class PosePrior:
    """``limits(pose)`` and ``rest(pose)`` penalties of (B, J, 3) axis-angle poses."""

    def __init__(self, pose_joint_names: list[str], device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32) -> None:
        low, high = joint_limits(pose_joint_names)
        self.low = torch.as_tensor(low, device=device, dtype=dtype)
        self.high = torch.as_tensor(high, device=device, dtype=dtype)
        self.pull = torch.as_tensor(pull_weights(pose_joint_names), device=device, dtype=dtype)

    def limits(self, pose: torch.Tensor) -> torch.Tensor:
        """Sum over joints of the squared excess outside the bounds, mean over people."""
        excess = torch.relu(self.low - pose) + torch.relu(pose - self.high)
        return (excess**2).sum((-1, -2)).mean()

    def rest(self, pose: torch.Tensor) -> torch.Tensor:
        """Weighted sum of squared rotation components, mean over people."""
        return ((pose**2).sum(-1) * self.pull).sum(-1).mean()

    def __call__(self, pose: torch.Tensor) -> torch.Tensor:
        return self.rest(pose) + 100.0 * self.limits(pose)


def shape_prior(shape: torch.Tensor) -> torch.Tensor:
    """Squared distance of Anny's phenotype from the average adult (0.5), mean over people."""
    return ((shape - SHAPE_MEAN) ** 2).sum(-1).mean()
