"""SMPL-X behind the body-model interface, from model files the user supplies.

SMPL-X files are licensed (https://smpl-x.is.tue.mpg.de) and never shipped:
``SmplxBody(model_path)`` accepts a model file (``SMPLX_NEUTRAL.npz``), a
folder holding ``SMPLX_<GENDER>.npz`` or ``.pkl``, or the folder layout
``smplx.create`` accepts (``<folder>/smplx/SMPLX_<GENDER>.npz``).

No code from data: an ``.npz`` model is read with ``allow_pickle=False``
(its object entries, which smplx does not use, are dropped) and handed to
smplx as a pickle-free copy; a ``.pkl`` model is a Python pickle, read only
after :func:`trust_model_file` (``--trust-model-file`` on the command line).

SMPL-X's own frame already is ContactLab's (y up, facing +z, left +x).
``global_orient`` is applied here, about the origin (SMPL-X's own rotates
about the pelvis joint), then ``transl`` is added. Hands stay at SMPL-X's
mean hand pose, jaw, eyes and expression at zero. Shape is the first 10 betas.
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
import zipfile
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np
import roma
import torch

from contactlab.body.base import BodyOutput
from contactlab.body.keypoints import BODY25, COCO17, averaging_matrix
from contactlab.body.params import BodyParams, ParamSpec
from contactlab.errors import ContactLabError

NAME = "smplx"
NUM_BETAS = 10
NUM_BODY_JOINTS = 21
GENDERS = ("neutral", "female", "male")
_TRUSTED: set[Path] = set()  # .pkl model files the user vouched for (--trust-model-file)


def trust_model_file(model_path: str | Path) -> list[Path]:
    """Allow the .pkl files ``model_path`` resolves to (every gender) to be unpickled; returns them."""
    trusted = []
    for gender in GENDERS:
        with contextlib.suppress(ContactLabError):
            path = resolve_model_file(model_path, gender)
            if path.suffix.lower() == ".pkl" and path.resolve() not in _TRUSTED:
                _TRUSTED.add(path.resolve())
                trusted.append(path)
    return trusted



def resolve_model_file(model_path: str | Path | None, gender: str = "neutral") -> Path:
    """The SMPL-X file for ``gender`` under ``model_path``; ContactLabError if absent."""
    if gender not in GENDERS:
        raise ContactLabError(f"unknown SMPL-X gender {gender!r} (known: {', '.join(GENDERS)})", field="gender")
    if model_path is None:
        raise ContactLabError("SMPL-X needs --model-path: the folder holding SMPLX_NEUTRAL.npz (or .pkl)")
    root = Path(model_path).expanduser()
    if root.is_file():
        return root
    stem = f"SMPLX_{gender.upper()}"
    candidates = [root / f"{stem}.{ext}" for ext in ("npz", "pkl")]
    candidates += [root / "smplx" / f"{stem}.{ext}" for ext in ("npz", "pkl")]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise ContactLabError(
        f"no SMPL-X model file found; expected {stem}.npz or {stem}.pkl in this folder or in its "
        f"smplx/ sub-folder (as smplx.create accepts), downloaded from https://smpl-x.is.tue.mpg.de",
        file=root,
    )


@contextlib.contextmanager
def _pickle_free_copy(model_file: Path):
    """A temporary .npz holding the model's plain arrays, read with ``allow_pickle=False``.

    smplx reads .npz files with ``allow_pickle=True``; giving it this copy means
    no object entry of the user's file is ever unpickled (smplx uses none).
    """
    arrays = {}
    with np.load(model_file, allow_pickle=False) as data:
        for key in data.files:
            try:
                arrays[key] = data[key]
            except ValueError:  # an object array (a pickled dict such as joint2num): skipped unread
                continue
    fd, name = tempfile.mkstemp(prefix="contactlab-smplx-", suffix=".npz")
    os.close(fd)
    try:
        np.savez(name, **arrays)
        yield Path(name)
    finally:
        os.unlink(name)


def _smplx_version() -> str:
    try:
        return version("smplx")
    except PackageNotFoundError:
        return "unknown"


class SmplxBody:
    """SMPL-X (user-given files) behind the :class:`~contactlab.body.base.BodyModel` interface."""

    name = NAME

    def __init__(
        self,
        model_path: str | Path | None,
        device: str | torch.device = "cpu",
        gender: str = "neutral",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        import smplx
        from smplx.joint_names import JOINT_NAMES

        self.model_file = resolve_model_file(model_path, gender)
        self.version = _smplx_version()
        self.device = torch.device(device)
        self.dtype = dtype
        self.gender = gender
        self._model = self._build(smplx, self.model_file, gender, dtype).to(self.device)
        self._model.requires_grad_(False)
        self.faces = np.asarray(self._model.faces, dtype=np.int64)
        num_joints = self._joint_count()
        self.joint_names: list[str] = list(JOINT_NAMES[:num_joints])
        self.pose_joint_names = list(JOINT_NAMES[1:1 + NUM_BODY_JOINTS])
        self.shape_names = [f"beta{i}" for i in range(NUM_BETAS)]
        self._layout_weights = {
            layout: averaging_matrix(names, self.joint_names).to(device=self.device, dtype=dtype)
            for layout, names in (("coco17", COCO17), ("body25", BODY25))
        }

    @staticmethod
    def _build(smplx, model_file: Path, gender: str, dtype: torch.dtype):
        """smplx.SMPLX from one file; smplx's own prints (shape-space warnings) are swallowed."""
        ext = model_file.suffix.lstrip(".").lower()
        if ext not in ("npz", "pkl"):
            raise ContactLabError("SMPL-X model file must be .npz or .pkl", file=model_file)
        if ext == "pkl" and model_file.resolve() not in _TRUSTED:
            raise ContactLabError(
                "this SMPL-X model file is a Python pickle, which can run any code when read; ContactLab "
                "reads one only with --trust-model-file (use it only for a file you downloaded from "
                "smpl-x.is.tue.mpg.de), or use the .npz model file", file=model_file)
        try:
            with contextlib.ExitStack() as stack:
                source = stack.enter_context(_pickle_free_copy(model_file)) if ext == "npz" else model_file
                stack.enter_context(contextlib.redirect_stdout(io.StringIO()))
                return smplx.SMPLX(
                    str(source), gender=gender, ext=ext, num_betas=NUM_BETAS, use_pca=False,
                    flat_hand_mean=False, use_face_contour=False, dtype=dtype,
                )
        except (KeyError, AttributeError, ValueError, OSError, EOFError, IndexError, RuntimeError,
                zipfile.BadZipFile) as exc:
            raise ContactLabError(f"not a readable SMPL-X model file ({type(exc).__name__}: {exc})",
                                  file=model_file) from None

    def _joint_count(self) -> int:
        with torch.no_grad():
            return int(self._raw_forward(self.neutral_params()).joints.shape[1])

    # -- interface -------------------------------------------------------
    @property
    def num_vertices(self) -> int:
        return int(self._model.v_template.shape[0])

    @property
    def spec(self) -> ParamSpec:
        return ParamSpec(NAME, NUM_BODY_JOINTS, NUM_BETAS)

    def neutral_params(self, batch_size: int = 1) -> BodyParams:
        kw = dict(device=self.device, dtype=self.dtype)
        return BodyParams(
            model=NAME,
            version=self.version,
            global_orient=torch.zeros(batch_size, 3, **kw),
            transl=torch.zeros(batch_size, 3, **kw),
            body_pose=torch.zeros(batch_size, NUM_BODY_JOINTS, 3, **kw),
            shape=torch.zeros(batch_size, NUM_BETAS, **kw),
        )

    def forward(self, params: BodyParams) -> BodyOutput:
        """Posed vertices and joints (``joint_names`` order) in the world frame."""
        params.validate(self.spec)
        out = self._raw_forward(params)
        rotation = roma.rotvec_to_rotmat(params.global_orient.to(self.dtype))
        transl = params.transl.to(self.dtype)[:, None, :]
        return BodyOutput(
            vertices=out.vertices @ rotation.transpose(1, 2) + transl,
            joints=out.joints @ rotation.transpose(1, 2) + transl,
        )

    __call__ = forward

    def _raw_forward(self, params: BodyParams) -> BodyOutput:
        """SMPL-X at the identity root rotation and no translation."""
        batch = params.batch_size
        zeros = torch.zeros(batch, 3, device=self.device, dtype=self.dtype)
        hand = torch.zeros(batch, 45, device=self.device, dtype=self.dtype)
        out = self._model(
            betas=params.shape.to(self.dtype),
            global_orient=zeros,
            body_pose=params.body_pose.to(self.dtype).reshape(batch, -1),
            left_hand_pose=hand,
            right_hand_pose=hand,
            jaw_pose=zeros,
            leye_pose=zeros,
            reye_pose=zeros,
            expression=torch.zeros(batch, self._model.num_expression_coeffs, device=self.device, dtype=self.dtype),
            transl=zeros,
            return_shaped=False,
        )
        return BodyOutput(vertices=out.vertices, joints=out.joints)

    def keypoints(self, output: BodyOutput, layout: str) -> torch.Tensor:
        """(B, K, 3) keypoints from SMPL-X joints (and its vertex-based face/feet joints)."""
        weights = self._layout_weights.get(layout)
        if weights is None:
            raise ContactLabError(f"unknown keypoint layout {layout!r} (known: coco17, body25)")
        if not isinstance(output, BodyOutput):
            raise TypeError("SmplxBody.keypoints needs the BodyOutput of forward() (it uses joints)")
        return torch.einsum("kj,bjc->bkc", weights, output.joints)

    def neutral_vertices(self) -> np.ndarray:
        """(V, 3) vertices at rest pose and mean shape, in the world frame."""
        with torch.no_grad():
            return self.forward(self.neutral_params()).vertices[0].cpu().numpy()
