"""Start parameters from 2D keypoints: where each body stands and which way it faces.

Depth comes from body size and focal length (the 2D torso and shoulder
lengths against the neutral body's), facing from the left-right order of
shoulders and hips (and the nose's side when the body is turned), the
position from the torso keypoints. Pose stays at rest, shape at the average,
except in a limb start (``limbs``): there each seen upper and lower limb
segment is turned along its 2D segment, foreshortened by how much shorter
than the rest segment it is seen, towards the depth of the smaller turn (the
one the pose prior prefers; the keypoints leave it open).
"""

from __future__ import annotations

import math

import numpy as np
import roma
import torch

from contactlab.body.keypoints import BODY25, coco17_to_body25, with_derived_points
from contactlab.body.params import BodyParams
from contactlab.fit.camera import Camera

CONFIDENCE_MIN = 0.1
_I = {name: i for i, name in enumerate(BODY25)}
_TORSO = ["neck", "right_shoulder", "left_shoulder", "mid_hip", "right_hip", "left_hip"]


def to_body25(keypoints: np.ndarray, layout: str) -> np.ndarray:
    """(K, 3) keypoints of ``layout`` as (25, 3) BODY_25 (missing points zero, but
    neck and mid-hip derived from shoulders and hips where those are seen)."""
    return with_derived_points(keypoints) if layout == "body25" else coco17_to_body25(keypoints)


def _point(kp: np.ndarray, name: str) -> np.ndarray | None:
    row = kp[_I[name]]
    return row[:2] if row[2] >= CONFIDENCE_MIN else None


def _length(kp: np.ndarray, a: str, b: str) -> float | None:
    pa, pb = _point(kp, a), _point(kp, b)
    return None if pa is None or pb is None else float(np.linalg.norm(pa - pb))


def _facing_yaw(kp: np.ndarray, width_ratio: float | None) -> float:
    """Yaw about the body's vertical axis: 0 faces the camera, pi faces away."""
    cosines = []
    for left, right in (("left_shoulder", "right_shoulder"), ("left_hip", "right_hip")):
        pl, pr = _point(kp, left), _point(kp, right)
        if pl is not None and pr is not None:
            cosines.append(np.sign(pl[0] - pr[0]) or 1.0)
    facing = float(np.mean(cosines)) if cosines else 1.0
    cos_yaw = float(np.clip((width_ratio if width_ratio is not None else 1.0), 0.0, 1.0)) * (1.0 if facing >= 0 else -1.0)
    side = _nose_side(kp)
    return math.atan2(side * math.sqrt(max(0.0, 1.0 - cos_yaw**2)), cos_yaw)


def _nose_side(kp: np.ndarray) -> float:
    """+1 when the nose is right of the ears' (else the neck's) midpoint in the image."""
    nose = _point(kp, "nose")
    ears = [_point(kp, "left_ear"), _point(kp, "right_ear")]
    if nose is None:
        return 1.0
    if all(e is not None for e in ears):
        reference = (ears[0] + ears[1]) / 2
    else:
        reference = _point(kp, "neck")
    return 1.0 if reference is None or nose[0] >= reference[0] else -1.0


def orientation_from_yaw(yaw: float) -> torch.Tensor:
    """Axis-angle of R_x(pi) @ R_y(yaw): upright in the OpenCV camera, turned by ``yaw``."""
    flip = roma.rotvec_to_rotmat(torch.tensor([math.pi, 0.0, 0.0], dtype=torch.float64))
    turn = roma.rotvec_to_rotmat(torch.tensor([0.0, yaw, 0.0], dtype=torch.float64))
    return roma.rotmat_to_rotvec(flip @ turn)


DEPTH_ORDER_GAP = 0.25  # m between a hinted front person and the one behind
# m: the most a person of a (front, back) pair starts behind the front one. The pair is in
# contact, and a depth from the torso length is too far for a smaller body (a child seen
# as the neutral adult started 1.5 m behind the adult whose hand it holds).
DEPTH_ORDER_MAX_GAP = 1.0


def initial_params(model, keypoints: list[np.ndarray], layouts: list[str], camera: Camera,
                   flip_facing: tuple[int, ...] = (), depth_order: tuple[tuple[int, int], ...] = (),
                   limbs: bool = False) -> BodyParams:
    """Start parameters for each person from its (K, 3) keypoints (pixels + confidence).

    ``flip_facing`` turns the listed persons by 180 degrees from the guess;
    each ``(front, back)`` of ``depth_order`` puts ``front`` at least
    :data:`DEPTH_ORDER_GAP` and ``back`` at most :data:`DEPTH_ORDER_MAX_GAP`
    behind ``front`` (the annotator's hints, and the starts of ``fit.fitter``:
    every pair in contact with either in front). ``limbs``: the seen limbs
    start along their keypoints (:class:`LimbRig`; models without Anny's limb
    bones keep them at rest).
    """
    params = model.neutral_params(len(keypoints))
    with torch.no_grad():
        rest = model.keypoints(model.forward(model.neutral_params(1)).vertices, "body25")[0].double().numpy()
    torso_3d, widths_3d = _rest_lengths(rest)
    focal = (camera.fx + camera.fy) / 2
    body25 = [to_body25(np.asarray(raw, dtype=np.float64), layout) for raw, layout in zip(keypoints, layouts)]
    guesses = [_depth(kp, torso_3d, widths_3d, focal) for kp in body25]
    depths = _ordered([g[0] for g in guesses], depth_order)
    rig = LimbRig.of(model) if limbs else None
    for person, kp in enumerate(body25):
        yaw = _facing_yaw(kp, guesses[person][1]) + (math.pi if person in flip_facing else 0.0)
        orient = orientation_from_yaw(yaw)
        rotated = rest @ roma.rotvec_to_rotmat(orient).numpy().T
        params.global_orient[person] = orient.to(params.global_orient.dtype)
        params.transl[person] = torch.as_tensor(_translation(kp, rotated, depths[person], camera), dtype=params.transl.dtype)
        if rig is not None:
            pose = rig.pose(kp, orient, focal / depths[person])
            params.body_pose[person] = torch.as_tensor(pose, dtype=params.body_pose.dtype)
    return params


LIMB_CONFIDENCE = 0.3  # both keypoints of a segment at least this sure, or the segment stays at rest
# (bone, its segment's end bone, BODY_25 keypoints at the segment's ends), upper segments before lower
_LIMBS = [("upperarm01", "lowerarm01", "shoulder", "elbow"), ("lowerarm01", "wrist", "elbow", "wrist"),
          ("upperleg01", "lowerleg01", "hip", "knee"), ("lowerleg01", "foot", "knee", "ankle")]
_PARENT_SEGMENT = {"lowerarm01": "upperarm01", "lowerleg01": "upperleg01"}  # the posed bone above each lower one


class LimbRig:
    """Rest directions of a body model's limb segments (Anny's bones), to point them along 2D keypoints."""

    def __init__(self, model) -> None:
        from contactlab.fit.priors import joint_limits

        self.names = list(model.pose_joint_names)
        with torch.no_grad():
            joints = model.forward(model.neutral_params(1)).joints[0].double().cpu()
        self.to_world = model._to_world.double().cpu()  # the model frame -> world (AnnyBody's; LimbRig.of checks)
        own = (joints @ self.to_world).numpy()  # bone heads in the model's own (Anny) frame
        labels = list(model.bone_labels)
        self.rest = {(bone, side): own[labels.index(end + side)] - own[labels.index(bone + side)]
                     for bone, end, _, _ in _LIMBS for side in (".L", ".R")}
        self.low, self.high = joint_limits(self.names)

    @classmethod
    def of(cls, model) -> "LimbRig | None":
        """The rig of ``model`` (built once per model), or None when it lacks Anny's limb bones."""
        labels = set(getattr(model, "bone_labels", ()))
        needed = {b + side for bone, end, _, _ in _LIMBS for b in (bone, end) for side in (".L", ".R")}
        if not needed <= labels or not hasattr(model, "_to_world"):
            return None
        if getattr(model, "_limb_rig", None) is None:
            model._limb_rig = cls(model)
        return model._limb_rig

    def pose(self, kp: np.ndarray, orient: torch.Tensor, pixels_per_m: float) -> np.ndarray:
        """(J, 3) rest pose with each seen limb segment of (25, 3) keypoints ``kp`` turned along its 2D
        segment (see module docstring); ``pixels_per_m``: the image scale at the person's depth."""
        pose = np.zeros((len(self.names), 3))
        to_camera = (roma.rotvec_to_rotmat(orient.double()) @ self.to_world).numpy()  # model frame -> camera
        for side, prefix in ((".L", "left_"), (".R", "right_")):
            for bone, _, start, end in _LIMBS:
                a, b = kp[_I[prefix + start]], kp[_I[prefix + end]]
                step = b[:2] - a[:2]
                if min(a[2], b[2]) < LIMB_CONFIDENCE or np.linalg.norm(step) < 1.0:
                    continue
                above = _PARENT_SEGMENT.get(bone)
                parent = _rotation(pose[self.names.index(above + side)]) if above else np.eye(3)
                rest = self.rest[bone, side]
                seen = min(1.0, float(np.linalg.norm(step)) / (pixels_per_m * float(np.linalg.norm(rest))))
                flat = np.array([step[0], step[1], 0.0]) / np.linalg.norm(step) * seen
                depth = math.sqrt(max(0.0, 1.0 - seen**2))
                j = self.names.index(bone + side)
                turns = [np.clip(_rotvec_between(rest, parent.T @ to_camera.T @ (flat + [0.0, 0.0, sign * depth])),
                                 self.low[j], self.high[j]) for sign in (1.0, -1.0)]
                pose[j] = min(turns, key=lambda t: float(np.linalg.norm(t)))
        return pose


def _rotation(rotvec: np.ndarray) -> np.ndarray:
    return roma.rotvec_to_rotmat(torch.as_tensor(rotvec, dtype=torch.float64)).numpy()


def _rotvec_between(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Axis-angle of the smallest rotation taking direction ``source`` onto ``target`` (zero if parallel or
    opposite: the fit decides)."""
    a, b = source / np.linalg.norm(source), target / np.linalg.norm(target)
    axis = np.cross(a, b)
    sin, cos = float(np.linalg.norm(axis)), float(np.dot(a, b))
    return np.zeros(3) if sin < 1e-9 else axis / sin * math.atan2(sin, cos)


AMBIGUOUS_WIDTH = 0.6  # shoulders narrower than this share of a frontal view: facing is a guess


def ambiguous_facing(model, keypoints: list[np.ndarray], layouts: list[str], camera: Camera) -> list[int]:
    """Persons whose facing the keypoints leave open: turned sideways (narrow shoulders) or no nose."""
    with torch.no_grad():
        rest = model.keypoints(model.forward(model.neutral_params(1)).vertices, "body25")[0].double().numpy()
    torso_3d, widths_3d = _rest_lengths(rest)
    focal = (camera.fx + camera.fy) / 2
    out = []
    for person, (raw, layout) in enumerate(zip(keypoints, layouts)):
        kp = to_body25(np.asarray(raw, dtype=np.float64), layout)
        _, ratio = _depth(kp, torso_3d, widths_3d, focal)
        if ratio is None or ratio < AMBIGUOUS_WIDTH or _point(kp, "nose") is None:
            out.append(person)
    return out


def _ordered(depths: list[float], depth_order: tuple[tuple[int, int], ...]) -> list[float]:
    """Depths with each hinted front person moved in front of its back person, and the back
    person no further than :data:`DEPTH_ORDER_MAX_GAP` behind (the nearer guess is kept: a
    torso seen shorter, smaller or foreshortened, only ever makes a guess too far)."""
    depths = list(depths)
    for front, back in depth_order:
        if depths[front] > depths[back] - DEPTH_ORDER_GAP:
            middle = (depths[front] + depths[back]) / 2
            depths[front], depths[back] = middle - DEPTH_ORDER_GAP / 2, middle + DEPTH_ORDER_GAP / 2
        depths[back] = min(depths[back], depths[front] + DEPTH_ORDER_MAX_GAP)
    return depths


# Width of the body seen frontally: the shoulders, else the hips (a shoulder hidden or missed).
_WIDTHS = (("left_shoulder", "right_shoulder"), ("left_hip", "right_hip"))


def _rest_lengths(rest: np.ndarray) -> tuple[float, tuple[float, ...]]:
    """The rest body's torso length and its widths of :data:`_WIDTHS` (m)."""
    torso = float(np.linalg.norm((rest[_I["left_shoulder"]] + rest[_I["right_shoulder"]]) / 2 - rest[_I["mid_hip"]]))
    return torso, tuple(float(np.linalg.norm(rest[_I[a]] - rest[_I[b]])) for a, b in _WIDTHS)


def _depth(kp: np.ndarray, torso_3d: float, widths_3d: tuple[float, ...], focal: float) -> tuple[float, float | None]:
    """Depth from the 2D torso length (or the keypoints' extent), and the width ratio.

    The ratio is the 2D shoulder width against a frontal view's at that depth;
    with a shoulder missing, the hips' (without either, None: the facing is a
    guess). Treating a missing width as a frontal view turned people seen in
    profile by 70-90 degrees at the start (synthetic hand on shoulder).
    """
    neck, mid_hip = _point(kp, "neck"), _point(kp, "mid_hip")
    if neck is not None and mid_hip is not None:
        torso_2d = float(np.linalg.norm(neck - mid_hip))
    else:
        visible = kp[kp[:, 2] >= CONFIDENCE_MIN, :2]
        extent = float(np.ptp(visible[:, 1])) if len(visible) >= 2 else 0.0
        torso_2d = extent / 3.0  # a standing body's keypoints span about three torso lengths
    if torso_2d <= 1.0:
        torso_2d = 100.0
    depth = focal * torso_3d / torso_2d
    for (a, b), width_3d in zip(_WIDTHS, widths_3d):
        width_2d = _length(kp, a, b)
        if width_2d is not None:
            return depth, width_2d / (focal * width_3d / depth)
    return depth, None


def _translation(kp: np.ndarray, rotated_rest: np.ndarray, depth: float, camera: Camera) -> np.ndarray:
    """Translation putting the rest body's torso keypoints over the 2D torso at ``depth``."""
    rows = [_I[n] for n in _TORSO if kp[_I[n], 2] >= CONFIDENCE_MIN]
    if not rows:
        rows = list(np.flatnonzero(kp[:, 2] >= CONFIDENCE_MIN))
    centre_2d = kp[rows, :2].mean(axis=0)
    centre_3d = rotated_rest[rows].mean(axis=0)
    ray = np.array([(centre_2d[0] - camera.cx) / camera.fx, (centre_2d[1] - camera.cy) / camera.fy, 1.0])
    return ray * depth - centre_3d
