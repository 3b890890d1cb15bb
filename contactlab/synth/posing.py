"""Posing helpers: arm segments pointed at world directions, placement on the floor.

Designs are written in a person's own frame (metres, y up, facing +z, left
at +x). Anny's pose rotations are local to the parent bone and expressed in
Anny's axes; :func:`pose_from_design` converts world-frame segment
directions and rotations into those local axis-angle vectors.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import roma
import torch

from contactlab.body.params import BodyParams

# Anny (x, y, z) -> world (x, z, -y); rotation matrices conjugate with it.
_ANNY_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

# The joint a segment points to, for segments posed by direction.
SEGMENT_END = {
    "upperarm01.L": "lowerarm01.L", "lowerarm01.L": "wrist.L",
    "upperarm01.R": "lowerarm01.R", "lowerarm01.R": "wrist.R",
    "upperleg01.L": "lowerleg01.L", "lowerleg01.L": "foot.L",
    "upperleg01.R": "lowerleg01.R", "lowerleg01.R": "foot.R",
}


@dataclasses.dataclass
class PoseDesign:
    """A person's designed pose in their own world frame.

    Attributes:
        directions: bone -> unit world direction its segment should point to
            (bones of :data:`SEGMENT_END`), reached by the smallest rotation.
        rotations: bone -> world-frame axis-angle of the bone's global rotation.
    """

    directions: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    rotations: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)

    def global_rotations(self, rest_joints: np.ndarray, bone_labels: list[str]) -> dict[str, np.ndarray]:
        """bone -> (3, 3) world rotation of the bone relative to its rest."""
        out = {bone: _rotvec_to_matrix(np.asarray(vec, dtype=np.float64)) for bone, vec in self.rotations.items()}
        for bone, direction in self.directions.items():
            start = rest_joints[bone_labels.index(bone)]
            end = rest_joints[bone_labels.index(SEGMENT_END[bone])]
            out[bone] = rotation_between(end - start, np.asarray(direction, dtype=np.float64))
        return out


def rotation_between(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(3, 3) smallest rotation taking the direction ``source`` onto ``target``."""
    a = source / np.linalg.norm(source)
    b = target / np.linalg.norm(target)
    axis = np.cross(a, b)
    sin, cos = np.linalg.norm(axis), float(np.dot(a, b))
    if sin < 1e-9:
        if cos > 0:
            return np.eye(3)
        ortho = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        return _rotvec_to_matrix(np.pi * ortho / np.linalg.norm(ortho))
    return _rotvec_to_matrix(axis / sin * np.arctan2(sin, cos))


def _rotvec_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    return roma.rotvec_to_rotmat(torch.as_tensor(rotvec, dtype=torch.float64)).numpy()


def _matrix_to_rotvec(matrix: np.ndarray) -> np.ndarray:
    return roma.rotmat_to_rotvec(torch.as_tensor(matrix, dtype=torch.float64)).numpy()


def pose_from_design(
    design: PoseDesign,
    rest_joints: np.ndarray,
    bone_labels: list[str],
    bone_parents: list[int],
    pose_joint_names: list[str],
) -> np.ndarray:
    """(J, 3) local Anny axis-angle per pose joint realising ``design``.

    A bone without a design keeps its parent's global rotation (identity local).
    """
    wanted = design.global_rotations(rest_joints, bone_labels)
    pose = np.zeros((len(pose_joint_names), 3))
    for bone, world_rotation in wanted.items():
        parent_rotation = _inherited_rotation(bone, wanted, bone_labels, bone_parents)
        local_world = parent_rotation.T @ world_rotation
        local_anny = _ANNY_TO_WORLD.T @ local_world @ _ANNY_TO_WORLD
        pose[pose_joint_names.index(bone)] = _matrix_to_rotvec(local_anny)
    return pose


def _inherited_rotation(bone: str, wanted: dict[str, np.ndarray], labels: list[str], parents: list[int]) -> np.ndarray:
    """Global world rotation of the nearest designed ancestor of ``bone``."""
    index = parents[labels.index(bone)]
    while index >= 0:
        if labels[index] in wanted:
            return wanted[labels[index]]
        index = parents[index]
    return np.eye(3)


def yaw_rotvec(yaw: float) -> np.ndarray:
    """Axis-angle of a turn by ``yaw`` radians about the world's up axis."""
    return np.array([0.0, yaw, 0.0])


def place_on_floor(params: BodyParams, vertices: torch.Tensor) -> BodyParams:
    """Shift each person vertically so their lowest vertex touches y = 0."""
    lowest = vertices[..., 1].min(dim=1).values
    transl = params.transl.clone()
    transl[:, 1] = transl[:, 1] - lowest
    return params.replace(transl=transl)
