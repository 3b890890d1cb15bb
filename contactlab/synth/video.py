"""Synthetic videos: a scene of :mod:`contactlab.synth.scene` played as approach, touch, release.

Person B starts ``APART`` metres away from its contact pose (along the line
from A's centre to B's), moves in on a smooth (cosine) ramp, holds the
contact pose, and moves back out. Poses stay those of the scene; only B's
translation changes, so the ground truth per frame is the scene's bodies
plus B's offset. Each frame's signature is read off the geometry as for a
still scene; the ground-truth span is the frames whose signature is not
empty. ``write_video_scene`` stores it as a video item (see docs/video.md):
the video, one OpenPose file of noisy keypoints per frame, the pair with
the contact frame's signature, its span with every frame's signature, and
the scene's bodies as the reference fit (offsets per frame in the item's
``extra["synthetic"]["offsets"]``).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import torch

from contactlab.atomic import write_text_atomic
from contactlab.synth import observe
from contactlab.synth.scene import IMAGE_SIZE, KEYPOINTS, Scene, scene_rng
from contactlab.synth.signature import contact_signature

APART = 0.4  # metres between B's first (and last) position and its contact position
DEFAULT_FRAMES = 24


@dataclasses.dataclass
class VideoScene:
    """A synthetic sequence: per frame B's offset, the signature (region pairs) and the keypoints."""

    scene: Scene
    offsets: np.ndarray  # (T, 3) B's translation offset from the contact pose, camera frame
    signatures: list[tuple[tuple[int, int], ...]]  # per frame
    keypoints: np.ndarray  # (T, 2, 25, 3) noisy BODY_25 (x, y, confidence)
    frames: list[np.ndarray]  # (H, W, 3) uint8 per frame

    @property
    def name(self) -> str:
        return f"{self.scene.name}_video"

    @property
    def span(self) -> tuple[int, int] | None:
        """(first, last) frame with contact, or None."""
        touching = [k for k, sig in enumerate(self.signatures) if sig]
        return (touching[0], touching[-1]) if touching else None

    def params_at(self, frame: int):
        """Ground-truth bodies of frame ``frame`` (camera frame)."""
        transl = self.scene.params.transl.clone()
        transl[1] += torch.as_tensor(self.offsets[frame], dtype=transl.dtype)
        return self.scene.params.replace(transl=transl)


def approach_profile(count: int) -> np.ndarray:
    """(T,) share of ``APART`` per frame: 1 -> 0 over the first third, 0, then 0 -> 1 over the last third."""
    third = max(1, count // 3)
    ramp = 0.5 * (1 + np.cos(np.linspace(0, np.pi, third)))  # 1 -> 0
    middle = np.zeros(count - 2 * third)
    return np.concatenate([ramp, middle, ramp[::-1]])[:count]


def generate_video_scene(model, scene: Scene, frames: int = DEFAULT_FRAMES, scheme=None,
                         render: bool = True) -> VideoScene:
    """The sequence of ``scene`` over ``frames`` frames (at least 3)."""
    from contactlab.synth.scene import _default_scheme, _render

    scheme = scheme if scheme is not None else _default_scheme(model)
    with torch.no_grad():
        vertices = model.forward(scene.params).vertices.numpy()
    direction = vertices[1].mean(axis=0) - vertices[0].mean(axis=0)
    direction /= max(np.linalg.norm(direction), 1e-9)
    offsets = approach_profile(max(3, frames))[:, None] * APART * direction[None, :]
    faces = np.asarray(model.faces)
    signatures, keypoints, images = [], [], []
    rng = scene_rng(scene.kind, scene.seed, KEYPOINTS + 10)
    for offset in offsets:
        moved = vertices.copy()
        moved[1] += offset
        contacts = contact_signature(moved[0], moved[1], faces, scheme)
        signatures.append(tuple(dict.fromkeys((int(a), int(b)) for a, b in contacts.region_pairs)))
        points = observe.project(scene.camera, model.keypoints(torch.as_tensor(moved), "body25"))
        keypoints.append(observe.noisy_keypoints(points, IMAGE_SIZE, rng))
        if render:
            images.append(_render(model, moved, scene.camera, None, scene_rng(scene.kind, scene.seed, 3)))
        else:
            images.append(np.full((IMAGE_SIZE[1], IMAGE_SIZE[0], 3), 128, np.uint8))
    return VideoScene(scene, offsets, signatures, np.stack(keypoints), images)


def write_video_scene(project, video: VideoScene) -> int | None:
    """Store the sequence as a video item with its pair, span and reference fit; None when it exists."""
    from contactlab.synth.project import scene_annotation
    from contactlab.video.frames import write_video
    from contactlab.video.item import add_video_item
    from contactlab.video.spans import Span, save_spans

    if project.item_by_name(video.name) is not None:
        return None
    folder = project.folder / "videos"
    path = folder / f"{video.name}.mp4"
    write_video(path, video.frames, fps=25)
    keypoint_folder = folder / f"{video.name}_openpose"
    for k, people in enumerate(video.keypoints):
        data = {"version": 1.3, "people": [{"pose_keypoints_2d": [float(v) for v in person.ravel()]}
                                           for person in people]}
        write_text_atomic(keypoint_folder / f"{video.name}_{k:012d}_keypoints.json", json.dumps(data))
    with project.edits():
        truth = {"kind": video.scene.kind, "seed": video.scene.seed, "camera": video.scene.camera.to_dict(),
                 "offsets": video.offsets.tolist(), "span": list(video.span) if video.span else None}
        item_id = add_video_item(project, video.name, path, keypoint_folder, extra={"synthetic": truth})
        pair_id = project.add_pair(item_id, scene_annotation(video.scene))
        if video.span is not None:
            start, end = video.span
            middle = video.signatures[(start + end) // 2]
            frames = {k: sig for k in range(start, end + 1) if (sig := video.signatures[k]) != middle}
            save_spans(project, project.pair(pair_id), [Span(start, end, middle, frames)])
        project.add_fit(pair_id, {0: video.scene.params.select(0), 1: video.scene.params.select(1)},
                        {"pose": "contact"}, kind="reference")
        for k in range(len(video.offsets)):  # each frame's ground truth, the reference of that frame
            params = video.params_at(k)
            project.add_fit(pair_id, {0: params.select(0), 1: params.select(1)},
                            {"frame": k, "source": "synthetic"}, kind="reference")
    return item_id
