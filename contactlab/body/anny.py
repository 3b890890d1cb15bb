"""Anny, the default body model (``pip install anny``; ships its own data).

Shape is Anny's phenotype: ``gender, age, muscle, weight, height,
proportions``, each in [0, 1] (0.5 is the average adult), so one model fits
infants to elders. Anny's own frame is z up, facing -y; :class:`AnnyBody`
turns it into ContactLab's frame (y up, facing +z, left +x).

The first construction builds Anny's cache (about a minute or two) in
:func:`contactlab.paths.anny_cache_dir`; intermediate build files that later
loads never read are deleted, so the cache stays about 50 MB.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
import roma
import torch

from contactlab import paths
from contactlab.body.base import BodyOutput
from contactlab.body import keypoints as layouts
from contactlab.body.keypoints import BODY25, COCO17, averaging_matrix, lift_to_skin
from contactlab.body.neutral_mesh import neutral_mesh_path, write_neutral_mesh
from contactlab.body.params import BodyParams, ParamSpec
from contactlab.errors import ContactLabError

NAME = "anny"

# Bones the fitter poses, in BodyParams.body_pose order. Other bones (fingers,
# toes, eyes, the pelvis helpers) stay at their rest orientation.
POSE_JOINTS = [
    "upperleg01.L", "upperleg02.L", "lowerleg01.L", "lowerleg02.L", "foot.L",
    "upperleg01.R", "upperleg02.R", "lowerleg01.R", "lowerleg02.R", "foot.R",
    "spine05", "spine04", "spine03", "spine02", "spine01",
    "clavicle.L", "shoulder01.L", "upperarm01.L", "upperarm02.L", "lowerarm01.L", "lowerarm02.L", "wrist.L",
    "clavicle.R", "shoulder01.R", "upperarm01.R", "upperarm02.R", "lowerarm01.R", "lowerarm02.R", "wrist.R",
    "neck01", "neck02", "neck03", "head",
]

# Anny (x, y, z) -> ContactLab (x, z, -y): z-up/facing -y to y-up/facing +z.
_TO_WORLD = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

ProgressCallback = Callable[[str], None]


def cache_is_built() -> bool:
    """True when Anny's compact model cache exists in our cache folder."""
    return any(paths.anny_cache_dir().glob("v*/build_compact_model_data_*.safetensors"))


def _prune_cache() -> None:
    """Drop the intermediate build files (~750 MB) that warm loads never read."""
    for pattern in ("v*/load_data_*.safetensors", "v*/build_model_data_*.safetensors"):
        for path in paths.anny_cache_dir().glob(pattern):
            path.unlink(missing_ok=True)


class _LogRelay(logging.Handler):
    def __init__(self, callback: ProgressCallback, start: float) -> None:
        super().__init__(logging.INFO)
        self.callback, self.start = callback, start

    def emit(self, record: logging.LogRecord) -> None:
        self.callback(f"[{time.monotonic() - self.start:5.1f} s] {record.getMessage()}")


# Printed by warp's C library on every machine without an NVIDIA driver (ours run on CPU).
_WARP_NO_DRIVER = b"Warp CUDA warning: Could not find or load the NVIDIA CUDA driver"


def _init_warp_quietly() -> None:
    """Initialise warp (which anny uses) without its greeting, module-load lines and no-driver line.

    Anny's modules call ``wp.init()`` at import; initialising first, quietly,
    makes those calls no-ops.
    """
    try:
        import warp
    except ImportError:
        return
    warp.config.log_level = getattr(warp, "LOG_WARNING", 30)  # warp >= 1.10; older ones used config.quiet
    warp.config.quiet = True
    with _without_warp_driver_warning():
        warp.init()


@contextlib.contextmanager
def _without_warp_driver_warning() -> Iterator[None]:
    """Hide warp's no-CUDA-driver line (a C fprintf to fd 2); other stderr output is replayed."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):
        yield
        return
    with tempfile.TemporaryFile() as captured:
        os.dup2(captured.fileno(), 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            captured.seek(0)
            rest = [line for line in captured.read().splitlines(keepends=True) if not line.startswith(_WARP_NO_DRIVER)]
            if rest:
                sys.stderr.write(b"".join(rest).decode(errors="replace"))


def _load_anny(progress: ProgressCallback | None):
    os.environ.setdefault("WARP_CACHE_PATH", str(paths.cache_dir() / "warp"))
    _init_warp_quietly()
    import anny
    import anny.paths

    anny.paths.set_anny_cache_path(paths.anny_cache_dir())
    building = not cache_is_built()
    logger = logging.getLogger("anny")
    relay = None
    if progress is not None and building:
        progress(f"Building the Anny body model cache in {paths.anny_cache_dir()} (first use, 1-3 minutes)...")
        relay = _LogRelay(progress, time.monotonic())
        logger.addHandler(relay)
        previous_level = logger.level
        logger.setLevel(logging.INFO)
    _cache_skinning_kernel()
    try:
        model = anny.Anny()
    finally:
        if relay is not None:
            logger.removeHandler(relay)
            logger.setLevel(previous_level)
    if building:
        _prune_cache()
    return anny, model


def _cache_skinning_kernel() -> None:
    """Build Anny's warp skinning kernel once per dtype instead of on every forward and backward.

    ``anny.skinning.warp_skinning.get_kernel`` re-runs warp's code generation
    (about 0.5 ms of a 14 ms body forward + backward, more under load) for the
    same kernel each call; the cached kernel is the same object, so the
    vertices are bit-for-bit the same.
    """
    import functools

    from anny.skinning import warp_skinning

    if not hasattr(warp_skinning.get_kernel, "cache_info"):
        warp_skinning.get_kernel = functools.lru_cache(maxsize=None)(warp_skinning.get_kernel)


class _RestModelCache:
    """Anny's rest model (the shape's blend shapes and bones) kept while the shape coefficients stay the
    same and need no gradient (a fit's later stage, a warm-started video frame, drawing): the same
    tensors, one blend-shape pass less per step (forward + backward 25 -> 15 ms CPU for two people)."""

    def __init__(self, compute: Callable[[torch.Tensor], dict]) -> None:
        self.compute = compute
        self._coeffs: torch.Tensor | None = None
        self._rest: dict = {}

    def __call__(self, coeffs: torch.Tensor) -> dict:
        if coeffs.requires_grad:
            return self.compute(coeffs)
        cached = self._coeffs
        if cached is None or cached.shape != coeffs.shape or not torch.equal(cached, coeffs):
            self._coeffs, self._rest = coeffs.detach().clone(), self.compute(coeffs)
        return dict(self._rest)  # the caller adds its own keys


class AnnyBody:
    """Anny behind the :class:`~contactlab.body.base.BodyModel` interface."""

    name = NAME

    def __init__(
        self,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
        progress: ProgressCallback | None = None,
    ) -> None:
        anny, model = _load_anny(progress)
        self.version = anny.__version__
        self.device = torch.device(device)
        self.dtype = dtype
        self._neutral_cached = False
        self._model = model.to(device=self.device, dtype=dtype)
        self._model.requires_grad_(False)
        self._model.get_rest_model = _RestModelCache(self._model.get_rest_model)
        self.faces = self._model.get_triangular_faces().cpu().numpy().astype(np.int64)
        self.bone_labels: list[str] = list(self._model.bone_labels)
        self.joint_names = self.bone_labels
        self.pose_joint_names = list(POSE_JOINTS)
        self.shape_names = list(self._model.phenotype_labels)
        self._pose_bone_index = torch.tensor([self.bone_labels.index(b) for b in POSE_JOINTS], device=self.device)
        self._to_world = _TO_WORLD.to(device=self.device, dtype=dtype)
        regressor = anny.KeypointsRegressor.coco(self._model)
        self._keypoint_labels = list(regressor.labels)
        regressor_weights = self._placed_like_detections(regressor.regression_weights.to(device=self.device, dtype=dtype))
        # Keypoint layouts as (K, V) vertex weights: layout averaging x Anny's regressor.
        self._layout_weights = {
            layout: (averaging_matrix(names, self._keypoint_labels).to(self.device, dtype) @ regressor_weights)
            for layout, names in (("coco17", COCO17), ("body25", BODY25))
        }

    def _placed_like_detections(self, weights: torch.Tensor) -> torch.Tensor:
        """Anny's regressor with its shoulders moved up towards the skin, where OpenPose's and
        ViTPose's shoulders are (``keypoints.SHOULDER_LIFT``; read when the model is built)."""
        if not layouts.SHOULDER_LIFT:
            return weights
        with torch.no_grad():
            rest = self.forward(self.neutral_params()).vertices[0]
        rows = [self._keypoint_labels.index(name) for name in ("left_shoulder", "right_shoulder")]
        return lift_to_skin(weights, rows, rest, layouts.SHOULDER_LIFT)

    # -- interface -------------------------------------------------------
    @property
    def num_vertices(self) -> int:
        return int(self._model.template_vertices.shape[0])

    @property
    def spec(self) -> ParamSpec:
        return ParamSpec(NAME, len(self.pose_joint_names), len(self.shape_names))

    def neutral_params(self, batch_size: int = 1) -> BodyParams:
        kw = dict(device=self.device, dtype=self.dtype)
        return BodyParams(
            model=NAME,
            version=self.version,
            global_orient=torch.zeros(batch_size, 3, **kw),
            transl=torch.zeros(batch_size, 3, **kw),
            body_pose=torch.zeros(batch_size, len(self.pose_joint_names), 3, **kw),
            shape=torch.full((batch_size, len(self.shape_names)), 0.5, **kw),
        )

    def forward(self, params: BodyParams) -> BodyOutput:
        """Posed vertices and joints; ``global_orient`` rotates about the origin."""
        params.validate(self.spec)
        batch = params.batch_size
        rotations = torch.eye(3, device=self.device, dtype=self.dtype).repeat(batch, len(self.bone_labels), 1, 1)
        pose_rot = roma.rotvec_to_rotmat(params.body_pose.to(self.dtype))
        rotations = rotations.index_copy(1, self._pose_bone_index, pose_rot)
        deltas = torch.zeros(batch, len(self.bone_labels), 4, 4, device=self.device, dtype=self.dtype)
        deltas[..., :3, :3] = rotations
        deltas[..., 3, 3] = 1.0
        out = self._model(deltas, params.shape.to(self.dtype))
        global_rot = roma.rotvec_to_rotmat(params.global_orient.to(self.dtype)) @ self._to_world
        transl = params.transl.to(self.dtype)[:, None, :]
        vertices = out["vertices"] @ global_rot.transpose(1, 2) + transl
        joints = out["bone_poses"][..., :3, 3] @ global_rot.transpose(1, 2) + transl
        return BodyOutput(vertices=vertices, joints=joints)

    __call__ = forward

    def keypoints(self, output: BodyOutput | torch.Tensor, layout: str) -> torch.Tensor:
        """(B, K, 3) keypoints regressed from vertices (Anny's COCO regressor).

        ``output`` is the BodyOutput of :meth:`forward`; a (B, V, 3) vertex
        tensor is still accepted (the interface's former signature).
        """
        weights = self._layout_weights.get(layout)
        if weights is None:
            raise ContactLabError(f"unknown keypoint layout {layout!r} (known: coco17, body25)")
        vertices = output.vertices if isinstance(output, BodyOutput) else output
        return torch.einsum("kv,bvc->bkc", weights, vertices)

    # -- helpers ---------------------------------------------------------
    def neutral_vertices(self) -> np.ndarray:
        """(V, 3) vertices at rest pose and average phenotype, in the world frame.

        The first call also writes them to the neutral-mesh cache
        (:mod:`contactlab.body.neutral_mesh`), which the window reads without torch.
        """
        with torch.no_grad():
            vertices = self.forward(self.neutral_params()).vertices[0].cpu().numpy()
        if not self._neutral_cached:
            self._neutral_cached = True
            if self.dtype == torch.float32 and not neutral_mesh_path(NAME, self.version).is_file():
                try:
                    write_neutral_mesh(NAME, self.version, vertices, self.faces)
                except OSError as exc:  # a read-only cache only costs launch time
                    logging.getLogger(__name__).warning("could not cache the neutral mesh: %s", exc)
        return vertices

    @property
    def skinning_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """(V, K) bone indices and weights of each vertex (into ``bone_labels``)."""
        return (
            self._model.vertex_bone_indices.cpu().numpy(),
            self._model.vertex_bone_weights.cpu().numpy(),
        )

    @property
    def base_mesh_vertex_indices(self) -> np.ndarray:
        """For each vertex, its MakeHuman base-mesh vertex (for symmetry data)."""
        return self._model.base_mesh_vertex_indices.cpu().numpy()

    @property
    def data_dir(self) -> Path:
        import anny.paths

        return Path(anny.paths.get_anny_root_dir()) / "data"
