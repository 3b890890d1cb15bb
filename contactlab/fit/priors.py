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

    def rest(self, pose: torch.Tensor, target: torch.Tensor | None = None, extra: torch.Tensor | None = None) -> torch.Tensor:
        """Weighted sum of squared rotation components (from ``target``, (B, J, 3), else
        rest), each bone's weight times ``1 + extra`` ((B, J)), mean over people."""
        offset = pose if target is None else pose - target
        weight = self.pull if extra is None else self.pull * (1.0 + extra)
        return ((offset**2).sum(-1) * weight).sum(-1).mean()

    def __call__(self, pose: torch.Tensor, target: torch.Tensor | None = None, extra: torch.Tensor | None = None) -> torch.Tensor:
        return self.rest(pose, target, extra) + 100.0 * self.limits(pose)


def shape_prior(shape: torch.Tensor) -> torch.Tensor:
    """Squared distance of Anny's phenotype from the average adult (0.5), mean over people."""
    return ((shape - SHAPE_MEAN) ** 2).sum(-1).mean()


# Bones and the BODY_25 keypoints that show where they point: without those
# keypoints (out of frame, occluded) nothing but the prior decides the bone.
_EVIDENCE = {
    "upperleg01": ("{s}_knee",), "upperleg02": ("{s}_knee",),
    "lowerleg01": ("{s}_ankle",), "lowerleg02": ("{s}_ankle",),
    "foot": ("{s}_big_toe", "{s}_heel"),
    "upperarm01": ("{s}_elbow",), "upperarm02": ("{s}_elbow",),
    "lowerarm01": ("{s}_wrist",), "lowerarm02": ("{s}_wrist",),
    "spine": ("mid_hip",),
}
EVIDENCE_CONFIDENCE = 0.3
ARM_PULL_SHARE = 0.1  # share of the extra pull an arm without keypoints gets
SITTING_KNEE_FLEXION = 1.5  # rad on lowerleg01: a seated shin


def natural_pose(pose_joint_names: list[str], keypoints25: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(J,) evidence in [0, 1] and (J, 3) natural target of each bone, from (25, 3) BODY_25 keypoints.

    A bone's evidence is the confidence of its keypoints (relative to
    :data:`EVIDENCE_CONFIDENCE`). The target is the rest pose (standing),
    except a shin without ankle whose visible knee is about level with its
    hip (a seated thigh): its knee bends by :data:`SITTING_KNEE_FLEXION`.
    """
    from contactlab.body.keypoints import BODY25

    index = {name: i for i, name in enumerate(BODY25)}
    confidence = np.asarray(keypoints25, dtype=np.float64)[:, 2]
    evidence = np.ones(len(pose_joint_names))
    target = np.zeros((len(pose_joint_names), 3))
    for j, bone in enumerate(pose_joint_names):
        names = _EVIDENCE.get(_kind(bone))
        if names is None:
            continue
        side = "left" if bone.endswith(".L") else "right"
        seen = max(confidence[index[n.format(s=side)]] for n in names)
        evidence[j] = min(1.0, seen / EVIDENCE_CONFIDENCE)
        if "arm" in bone:  # an occluded arm is often the one in contact: hold it only a little
            evidence[j] = 1.0 - ARM_PULL_SHARE * (1.0 - evidence[j])
        if _kind(bone) == "lowerleg01" and evidence[j] < 1.0 and _seated(keypoints25, side, index):
            target[j, 0] = SITTING_KNEE_FLEXION
    return evidence, target


def _seated(kp: np.ndarray, side: str, index: dict[str, int]) -> bool:
    """The knee is seen and is less than half a torso below its hip (the thigh is about horizontal)."""
    hip, knee, neck = kp[index[f"{side}_hip"]], kp[index[f"{side}_knee"]], kp[index["neck"]]
    if min(hip[2], knee[2], neck[2]) < EVIDENCE_CONFIDENCE:
        return False
    torso = abs(hip[1] - neck[1])
    return torso > 1.0 and (knee[1] - hip[1]) < 0.5 * torso


def upright_loss(global_orient: torch.Tensor, people: torch.Tensor) -> torch.Tensor:
    """Mean over ``people`` (bool (P,)) of 1 - cos(tilt of the body's up axis from the image's up)."""
    import roma

    if not bool(people.any()):
        return global_orient.new_zeros(())
    up = roma.rotvec_to_rotmat(global_orient[people])[..., :, 1]  # body +y in the camera frame
    return (1.0 + up[..., 1]).mean()  # the camera's up is -y
