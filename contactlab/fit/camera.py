"""The fitting camera: an OpenCV pinhole (x right, y down, z forward), fixed.

Bodies are fitted directly in this camera's frame; a body seen from the
front has a global orientation of pi about x.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

from contactlab.errors import ContactLabError

# The field's default when the camera is unknown: a 60 degree field of view.
DEFAULT_FOV_DEGREES = 60.0
MIN_DEPTH = 0.05


@dataclasses.dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics in pixels (no distortion)."""

    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def default(cls, width: float, height: float) -> "Camera":
        """Focal ``max(W, H) / (2 tan 30 deg)``, principal point at the image centre."""
        if not (width > 0 and height > 0):
            raise ContactLabError(f"image size must be positive, got {width} x {height}", field="camera")
        focal = max(width, height) / (2.0 * math.tan(math.radians(DEFAULT_FOV_DEGREES / 2)))
        return cls(focal, focal, width / 2.0, height / 2.0)

    def validate(self) -> None:
        values = (self.fx, self.fy, self.cx, self.cy)
        if not all(math.isfinite(v) for v in values) or self.fx <= 0 or self.fy <= 0:
            raise ContactLabError(f"camera intrinsics must be finite with positive focal, got {values}", field="camera")

    @property
    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) camera-frame points to (..., 2) pixels; depth clamped at 5 cm."""
        z = points[..., 2].clamp_min(MIN_DEPTH)
        u = self.fx * points[..., 0] / z + self.cx
        v = self.fy * points[..., 1] / z + self.cy
        return torch.stack([u, v], dim=-1)

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "Camera":
        try:
            camera = cls(*(float(data[k]) for k in ("fx", "fy", "cx", "cy")))
        except (KeyError, TypeError, ValueError) as exc:
            raise ContactLabError(f"camera needs numeric fx, fy, cx, cy ({exc})", field="camera") from None
        camera.validate()
        return camera


def item_camera(item, image_size: tuple[int, int] | None = None) -> Camera:
    """The one rule for an item's camera: its stored camera (``extra["camera"]``, or a
    synthetic scene's), else the field's default from the image size (the item's,
    else ``image_size`` as (width, height))."""
    extra = item.extra if isinstance(item.extra, dict) else {}
    stored = extra.get("camera") or (extra.get("synthetic") or {}).get("camera")
    if isinstance(stored, dict):
        return Camera.from_dict(stored)
    width, height = item.width, item.height
    if (not width or not height) and image_size is not None:
        width, height = image_size
    if not width or not height:
        raise ContactLabError("image size unknown: cannot make the default camera", entry=item.name, field="width")
    return Camera.default(width, height)
