"""Writing synthetic scenes into a project: images, persons, GT signatures, reference bodies.

Each scene becomes one item named after its kind and seed (``synth_hug_3``)
whose PNG lives in ``<project>/images/``; its two persons carry the box and
the noisy BODY_25 keypoints (source ``synthetic``); its pair carries the
ground-truth signature as a contact-class-2 annotation; the ground-truth
bodies are stored as a fit of kind ``reference`` (which the fitter never
reads). A scene whose item already exists is skipped, so re-running is safe.
"""

from __future__ import annotations

import numpy as np
from PIL import Image

from contactlab.annotate.signature import Correspondence, PairAnnotation
from contactlab.atomic import atomic_path
from contactlab.io.store import Project
from contactlab.synth.scene import Scene

SOURCE = "synthetic"
DESCRIPTIONS = {
    "hug": "Person A and person B hug; A's arms are over B's shoulders, B's arms around A's waist.",
    "handshake": "Person A shakes hands with person B (right hands).",
    "hand_on_shoulder": "Person A rests their right hand on person B's left shoulder.",
    "arm_around_waist": "Person A stands beside person B with their left arm around B's waist.",
    "holding_hands": "Person A holds person B's right hand with their left hand.",
    "child_and_adult": "Person A, an adult, holds the hand of person B, a child.",
}


def write_png(path, image: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 image as PNG, atomically."""
    with atomic_path(path) as tmp:
        Image.fromarray(image).save(tmp, format="PNG")


def scene_annotation(scene: Scene) -> PairAnnotation:
    """The ground-truth signature of ``scene`` as a pair annotation (A = person 0)."""
    sig = scene.contacts
    correspondences = tuple(
        Correspondence(int(r[0]), int(r[1]), face_a=int(f[0]), face_b=int(f[1]), vertex_a=int(v[0]), vertex_b=int(v[1]))
        for r, f, v in zip(sig.region_pairs, sig.facet_pairs, sig.vertex_pairs)
    )
    return PairAnnotation(person_a=0, person_b=1, contact_class=2, description=DESCRIPTIONS.get(scene.kind, ""),
                          correspondences=correspondences, annotator=SOURCE)


def _keypoint_list(points: np.ndarray) -> list[list[float]]:
    return [[float(x), float(y), float(c)] for x, y, c in points]


def write_scene(project: Project, scene: Scene) -> int | None:
    """Add one scene; returns its item id, or None when an item of that name exists."""
    if project.item_by_name(scene.name) is not None:
        return None
    image_path = project.folder / "images" / f"{scene.name}.png"
    write_png(image_path, scene.image)
    height, width = scene.image.shape[:2]
    extra = {"synthetic": {"kind": scene.kind, "seed": scene.seed, "camera": scene.camera.to_dict()}}
    item_id = project.add_item(scene.name, image=project.relative_path(image_path), width=width, height=height,
                               extra=extra)
    for idx in (0, 1):
        project.add_person(item_id, box=[float(v) for v in scene.boxes[idx]], keypoints=_keypoint_list(scene.keypoints[idx]),
                           layout="body25", source=SOURCE, idx=idx)
    pair_id = project.add_pair(item_id, scene_annotation(scene))
    metrics = {"max_contact_distance": float(scene.contacts.distances.max()) if len(scene.contacts) else 0.0,
               "target_distances": [float(d) for d in scene.target_distances]}
    project.add_fit(pair_id, {0: scene.params.select(0), 1: scene.params.select(1)}, metrics, kind="reference")
    return item_id


def write_scenes(project: Project, scenes: list[Scene]) -> list[int | None]:
    """Add every scene (see :func:`write_scene`); returns the item ids (None for skipped)."""
    return [write_scene(project, scene) for scene in scenes]
