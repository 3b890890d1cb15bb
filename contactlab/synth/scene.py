"""Synthetic two-person scenes in contact, with their ground truth.

``generate_scene(model, kind, seed)`` designs an arrangement of the kind
(:mod:`contactlab.synth.kinds`), optimises it into contact
(:mod:`contactlab.synth.contact`), looks at it with a seeded camera, and
returns the ground truth a fit is judged against: both bodies' parameters
in the camera frame, the contact signature read off the geometry, noisy
BODY_25 keypoints, person boxes and a rendered image. Same seed, same scene.
"""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np
import torch

from contactlab.body.params import BodyParams
from contactlab.errors import ContactLabError
from contactlab.fit.camera import Camera
from contactlab.synth import observe
from contactlab.synth.contact import make_contact, single_thread
from contactlab.synth.kinds import KINDS, Arrangement
from contactlab.synth.posing import place_on_floor, pose_from_design, yaw_rotvec
from contactlab.synth.render import clothing_labels, person_colours, render_scene
from contactlab.synth.signature import ContactSignature, contact_signature

IMAGE_SIZE = (640, 480)
# Camera azimuth (about the up axis, 0 = in front of A) by kind; face-to-face pairs are seen from the side.
VIEW_AZIMUTH = {"hug": np.pi / 2, "handshake": np.pi / 2, "hand_on_shoulder": np.pi / 2}
AZIMUTH_SPREAD = np.radians(30)
# The pair fills this share of the image (the larger of height and width).
FILL_RANGE = (0.65, 0.85)
ELEVATION_RANGE = (np.radians(0), np.radians(15))


@dataclasses.dataclass
class Scene:
    """One synthetic scene and its ground truth.

    Attributes:
        kind: interaction kind (a key of :data:`KINDS`).
        seed: the seed it was generated from.
        params: ground-truth BodyParams of the 2 people, camera frame.
        image: (H, W, 3) uint8 rendering.
        camera: the pinhole it was seen through.
        keypoints: (2, 25, 3) noisy BODY_25 keypoints (x, y, confidence); missing are 0.
        keypoints_exact: (2, 25, 2) noise-free projections of the GT keypoints.
        boxes: (2, 4) person boxes x1, y1, x2, y2 from the projected vertices.
        contacts: the ground-truth contact signature (person 0 is A).
        target_distances: final distance of each designed target part pair, metres.
    """

    kind: str
    seed: int
    params: BodyParams
    image: np.ndarray
    camera: Camera
    keypoints: np.ndarray
    keypoints_exact: np.ndarray
    boxes: np.ndarray
    contacts: ContactSignature
    target_distances: np.ndarray

    @property
    def region_pairs(self) -> np.ndarray:
        return self.contacts.region_pairs

    @property
    def name(self) -> str:
        return scene_name(self.kind, self.seed)


def scene_name(kind: str, seed: int) -> str:
    """The item name of the scene of ``kind`` and ``seed`` in a project."""
    return f"synth_{kind}_{seed}"


# Independent random streams of a scene, so that e.g. skipping the render changes nothing else.
DESIGN, CAMERA, KEYPOINTS, COLOURS = range(4)


def scene_rng(kind: str, seed: int, stream: int = DESIGN) -> np.random.Generator:
    """One random stream of one (kind, seed): independent across kinds, stable across runs."""
    return np.random.default_rng([int(seed), zlib.crc32(kind.encode()), stream])


def start_params(model, arrangement: Arrangement) -> BodyParams:
    """World-frame parameters of the designed arrangement, both people on the floor."""
    params = model.neutral_params(2)
    shapes = torch.as_tensor(arrangement.shapes, dtype=params.shape.dtype)
    params = params.replace(shape=shapes)
    with torch.no_grad():
        rest = model.forward(params)
    heights = (rest.vertices[..., 1].max(dim=1).values - rest.vertices[..., 1].min(dim=1).values).tolist()
    if arrangement.taller_first and heights[1] > heights[0]:
        params = params.replace(shape=shapes.flip(0))
        with torch.no_grad():
            rest = model.forward(params)
    rest_joints = rest.joints.cpu().numpy()
    parents = bone_parents(model)
    pose = [pose_from_design(design, rest_joints[i], model.bone_labels, parents, model.pose_joint_names)
            for i, design in enumerate(arrangement.designs)]
    x, z, yaw = arrangement.b_place
    orient = torch.as_tensor(np.stack([np.zeros(3), yaw_rotvec(yaw)]), dtype=params.shape.dtype)
    transl = torch.tensor([[0.0, 0.0, 0.0], [x, 0.0, z]], dtype=params.shape.dtype)
    params = params.replace(body_pose=torch.as_tensor(np.stack(pose), dtype=params.shape.dtype),
                            global_orient=orient, transl=transl)
    with torch.no_grad():
        return place_on_floor(params, model.forward(params).vertices)


def bone_parents(model) -> list[int]:
    """Parent index of each bone of ``model.bone_labels`` (-1 for the root)."""
    parents = getattr(model, "bone_parents", None)
    if parents is None:  # AnnyBody keeps the rig on the wrapped Anny model
        parents = model._model.bone_parents
    return [int(p) for p in parents]


def generate_scene(model, kind: str, seed: int, scheme=None, render: bool = True) -> Scene:
    """A scene of ``kind`` from ``seed`` (deterministic); ``scheme`` defaults to the model's regions."""
    with single_thread():
        return _generate(model, kind, seed, scheme, render)


def _generate(model, kind: str, seed: int, scheme, render: bool) -> Scene:
    if kind not in KINDS:
        raise ContactLabError(f"unknown scene kind {kind!r}; known: {', '.join(KINDS)}")
    scheme = scheme if scheme is not None else _default_scheme(model)
    arrangement = KINDS[kind](scene_rng(kind, seed, DESIGN))
    result = make_contact(model, start_params(model, arrangement), arrangement.targets,
                          arrangement.free_bones, seed=seed)
    world = result.params
    with torch.no_grad():
        world_vertices = model.forward(world).vertices
    rotation, translation, floor = _place_camera(world_vertices.numpy(), kind, scene_rng(kind, seed, CAMERA))
    params = observe.to_camera_frame(world, rotation, translation)
    camera = Camera.default(*IMAGE_SIZE)
    with torch.no_grad():
        vertices = model.forward(params).vertices
        exact = observe.project(camera, model.keypoints(vertices, "body25"))
    vertices_np = vertices.numpy()
    contacts = contact_signature(vertices_np[0], vertices_np[1], np.asarray(model.faces), scheme)
    image = _render(model, vertices_np, camera, floor, scene_rng(kind, seed, COLOURS)) if render else np.zeros(IMAGE_SIZE[::-1] + (3,), np.uint8)
    return Scene(
        kind=kind, seed=int(seed), params=params, image=image, camera=camera,
        keypoints=observe.noisy_keypoints(exact, IMAGE_SIZE, scene_rng(kind, seed, KEYPOINTS)), keypoints_exact=exact,
        boxes=observe.person_boxes(observe.project(camera, vertices), IMAGE_SIZE),
        contacts=contacts, target_distances=result.target_distances,
    )


def generate_scenes(model, n: int, seed: int, kinds: list[str] | None = None, progress=None) -> list[Scene]:
    """``n`` scenes cycling through ``kinds`` (all by default), seeds ``seed``, ``seed + 1``, ..."""
    kinds = list(kinds or KINDS)
    scheme = _default_scheme(model)
    scenes = []
    for index in range(n):
        scenes.append(generate_scene(model, kinds[index % len(kinds)], seed + index, scheme=scheme))
        if progress is not None:
            progress(scenes[-1])
    return scenes


def _default_scheme(model):
    from contactlab.annotate.regions import load_region_scheme

    return load_region_scheme(model.name)


def _place_camera(world_vertices: np.ndarray, kind: str, rng: np.random.Generator):
    """(R, t, floor) of a seeded camera looking at the pair's centre."""
    low, high = world_vertices.reshape(-1, 3).min(axis=0), world_vertices.reshape(-1, 3).max(axis=0)
    centre = (low + high) / 2
    azimuth = VIEW_AZIMUTH.get(kind, 0.0) + rng.uniform(-AZIMUTH_SPREAD, AZIMUTH_SPREAD)
    distance = _framing_distance(high - low, rng.uniform(*FILL_RANGE))
    position = observe.orbit_position(centre, azimuth, rng.uniform(*ELEVATION_RANGE), distance)
    rotation, translation = observe.look_at(position, centre)
    floor_point = rotation @ np.array([centre[0], 0.0, centre[2]]) + translation
    return rotation, translation, (floor_point, rotation @ np.array([0.0, 1.0, 0.0]))


def _framing_distance(extent: np.ndarray, fill: float) -> float:
    """Camera distance at which a box of ``extent`` fills ``fill`` of the default camera's view."""
    camera = Camera.default(*IMAGE_SIZE)
    half_tan_y = IMAGE_SIZE[1] / (2 * camera.fy)
    half_tan_x = IMAGE_SIZE[0] / (2 * camera.fx)
    width = float(np.hypot(extent[0], extent[2]))
    return max(extent[1] / (2 * half_tan_y * fill), width / (2 * half_tan_x * fill)) + width / 2


def _render(model, vertices: np.ndarray, camera: Camera, floor, rng: np.random.Generator) -> np.ndarray:
    labels = clothing_labels(model)
    colours = np.stack([person_colours(rng, labels) for _ in range(len(vertices))])
    return render_scene(vertices, np.asarray(model.faces), colours, camera.matrix, IMAGE_SIZE, floor=floor)
