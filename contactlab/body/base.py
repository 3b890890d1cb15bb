"""The body-model interface every body model of ContactLab implements.

A body model maps :class:`~contactlab.body.params.BodyParams` of a batch of
people to posed vertices, joints and 2D-projectable keypoints, differentiably
in PyTorch. All models share one world frame: metres, y up, the body facing
+z, its left side towards +x (the SMPL convention).
"""

from __future__ import annotations

import dataclasses
from typing import Protocol, runtime_checkable

import numpy as np
import torch

from contactlab.body.params import BodyParams, ParamSpec


@dataclasses.dataclass
class BodyOutput:
    """Posed bodies of a batch.

    Attributes:
        vertices: (B, V, 3) posed vertices.
        joints: (B, J, 3) posed joint centres, in ``BodyModel.joint_names`` order.
    """

    vertices: torch.Tensor
    joints: torch.Tensor


@runtime_checkable
class BodyModel(Protocol):
    """A posable, shape-able body (see module docstring for the frame)."""

    name: str
    version: str
    faces: np.ndarray  # (F, 3) int64, the topology regions are defined on
    pose_joint_names: list[str]  # rows of BodyParams.body_pose
    shape_names: list[str]  # columns of BodyParams.shape
    joint_names: list[str]  # rows of BodyOutput.joints
    device: torch.device
    dtype: torch.dtype

    @property
    def num_vertices(self) -> int: ...

    @property
    def spec(self) -> ParamSpec: ...

    def neutral_params(self, batch_size: int = 1) -> BodyParams: ...

    def forward(self, params: BodyParams) -> BodyOutput: ...

    def neutral_vertices(self) -> np.ndarray:
        """(V, 3) vertices at rest pose and the model's neutral shape."""
        ...

    def keypoints(self, output: BodyOutput, layout: str) -> torch.Tensor:
        """(B, K, 3) 3D keypoints of ``layout`` (``"coco17"`` or ``"body25"``).

        Takes the whole :class:`BodyOutput` of :meth:`forward`: Anny regresses
        keypoints from vertices, SMPL-X takes them from its joints.
        """
        ...
