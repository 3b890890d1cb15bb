"""Body parameters of a batch of people, and their plain-dict / ``.npz`` form.

Rotations are axis-angle vectors (radians). ``body_pose`` holds one rotation
per pose joint of the model, in the model's ``pose_joint_names`` order;
``shape`` holds the model's shape coefficients (Anny: phenotype values in
[0, 1]; SMPL-X: betas).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from contactlab.errors import ContactLabError

FIELDS = ("global_orient", "transl", "body_pose", "shape")


@dataclasses.dataclass
class BodyParams:
    """Parameters of ``B`` people for one body model.

    Attributes:
        model: body model name (``"anny"``, ``"smplx"``).
        version: body model version the parameters were made with.
        global_orient: (B, 3) root rotation, axis-angle.
        transl: (B, 3) root translation, metres.
        body_pose: (B, J, 3) per-joint rotations, axis-angle.
        shape: (B, S) shape coefficients.
    """

    model: str
    version: str
    global_orient: torch.Tensor
    transl: torch.Tensor
    body_pose: torch.Tensor
    shape: torch.Tensor

    @property
    def batch_size(self) -> int:
        return int(self.transl.shape[0])

    def tensors(self) -> dict[str, torch.Tensor]:
        return {name: getattr(self, name) for name in FIELDS}

    def replace(self, **changes: Any) -> "BodyParams":
        return dataclasses.replace(self, **changes)

    def to(self, device: torch.device | str | None = None, dtype: torch.dtype | None = None) -> "BodyParams":
        return self.replace(**{k: v.to(device=device, dtype=dtype) for k, v in self.tensors().items()})

    def detach(self) -> "BodyParams":
        return self.replace(**{k: v.detach().clone() for k, v in self.tensors().items()})

    def select(self, index: int | slice | list[int]) -> "BodyParams":
        """The parameters of some of the people, still batched."""
        if isinstance(index, int):
            index = [index]
        return self.replace(**{k: v[index] for k, v in self.tensors().items()})

    @staticmethod
    def cat(items: list["BodyParams"]) -> "BodyParams":
        """Stack several batches of the same model into one."""
        first = items[0]
        for other in items[1:]:
            if other.model != first.model:
                raise ContactLabError(f"cannot stack {first.model} and {other.model} parameters")
        return first.replace(**{k: torch.cat([getattr(p, k) for p in items]) for k in FIELDS})

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict: nested lists of floats plus model name and version."""
        out: dict[str, Any] = {"model": self.model, "version": self.version}
        for name, value in self.tensors().items():
            out[name] = value.detach().cpu().double().numpy().tolist()
        return out

    @classmethod
    def from_dict(
        cls,
        data: dict[str, Any],
        *,
        source: str | os.PathLike | None = None,
        expect: "ParamSpec | None" = None,
    ) -> "BodyParams":
        """Parse and validate; errors name ``source`` and the faulty field."""
        if not isinstance(data, dict):
            raise ContactLabError("body parameters must be an object", file=source)
        for key in ("model",) + FIELDS:
            if key not in data:
                raise ContactLabError("missing field", file=source, field=key)
        tensors = {}
        for name in FIELDS:
            try:
                array = np.asarray(data[name], dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ContactLabError(f"not an array of numbers ({exc})", file=source, field=name) from None
            tensors[name] = torch.as_tensor(array, dtype=torch.float32)
        params = cls(model=str(data["model"]), version=str(data.get("version", "")), **tensors)
        params.validate(expect, source=source)
        return params

    def save_npz(self, path: str | os.PathLike) -> None:
        """Write atomically as ``.npz`` (arrays plus ``model`` and ``version`` strings)."""
        from contactlab.atomic import atomic_path

        arrays = {k: v.detach().cpu().numpy() for k, v in self.tensors().items()}
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, model=np.array(self.model), version=np.array(self.version), **arrays)

    @classmethod
    def load_npz(cls, path: str | os.PathLike, expect: "ParamSpec | None" = None) -> "BodyParams":
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                content = {k: data[k] for k in data.files}
        except FileNotFoundError:
            raise ContactLabError("file not found", file=path) from None
        except (OSError, ValueError) as exc:
            raise ContactLabError(f"not a readable .npz file ({exc})", file=path) from None
        content["model"] = str(content["model"]) if "model" in content else None
        if content["model"] is None:
            raise ContactLabError("missing field", file=path, field="model")
        content["version"] = str(content.get("version", ""))
        return cls.from_dict(content, source=path, expect=expect)

    def validate(self, expect: "ParamSpec | None" = None, *, source: str | os.PathLike | None = None) -> None:
        """Refuse wrong shapes and non-finite values, naming the field."""
        batch = self.transl.shape[0] if self.transl.ndim == 2 else None
        shapes = {
            "global_orient": (batch, 3),
            "transl": (batch, 3),
            "body_pose": (batch, expect.num_pose_joints if expect else None, 3),
            "shape": (batch, expect.num_shape if expect else None),
        }
        for name, want in shapes.items():
            value = getattr(self, name)
            if value.ndim != len(want) or any(w is not None and w != s for w, s in zip(want, value.shape)):
                wanted = "x".join("B" if w is batch else ("*" if w is None else str(w)) for w in want)
                raise ContactLabError(
                    f"has shape {tuple(value.shape)}, expected {wanted} (B = {batch} people)",
                    file=source,
                    field=name,
                )
            if not torch.isfinite(value).all():
                raise ContactLabError("contains NaN or infinite values", file=source, field=name)
        if expect is not None and self.model != expect.model:
            raise ContactLabError(
                f"parameters are for body model {self.model!r}, expected {expect.model!r}",
                file=source,
                field="model",
            )


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """What a body model expects of its parameters."""

    model: str
    num_pose_joints: int
    num_shape: int
