"""Persons and keypoints of one photo (numpy in, numpy out): per box, and boxes found from faces.

BlazePose sees one person per region. :func:`pose_in_box` tries a few
regions around a person's box and keeps the landmarks that fill the box
best (in a crowd the model may lock onto a neighbour in a loose region).
:func:`find_persons` starts from faces (a good cue in group photos): a body
box guessed from each face by body proportions, the landmarks in it, then
once more in the region those landmarks span, turned upright. A find whose
nose is not at its face belongs to someone else and is dropped.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from contactlab.detect.layouts import blazepose_to_body25, blazepose_to_coco17
from contactlab.io.formats.matching import iou

# Regions tried around a box: (side as a multiple of the box's larger side, shift down as a fraction of its height).
BOX_REGIONS = [(1.25, 0.0), (1.0, 0.0), (1.5, 0.0), (1.0, -0.1), (1.25, 0.1), (1.5, -0.1), (2.0, 0.1), (2.0, 0.0)]
GOOD_FIT = 0.65  # box overlap that ends the search
MIN_FIT = 0.2  # below it the landmarks are someone else's
VISIBLE = 0.5  # landmark visibility that counts when matching a box
EXTENT = 0.2  # landmark confidence that counts for the box of a person found from its face
BOX_MARGIN = 0.1  # a person's box from its landmarks, widened by this fraction on each side
# A body guessed from a face (its width fw, height fh): regions (side, centre below the face top) in face heights.
# The landmark model's presence gate is fickle in crowds: several regions are tried, the likeliest first.
FACE_REGIONS = [(8.0, 3.5), (5.0, 2.0), (10.0, 4.5), (12.0, 3.5), (7.0, 3.5), (9.0, 4.5), (6.0, 2.5), (12.0, 2.5)]
NOSE_AT_FACE = 0.35  # the nose may lie this many face sizes outside the face box


class LandmarkModel(Protocol):
    """What the pipeline needs of a detector (:class:`contactlab.detect.blazepose.BlazePose`)."""

    def landmarks(self, image: np.ndarray, center: tuple[float, float], size: float,
                  rotation: float = 0.0) -> np.ndarray | None: ...

    def faces(self, image: np.ndarray) -> list[tuple[list[float], float]]: ...


@dataclasses.dataclass(frozen=True)
class DetectedPerson:
    """One person found: its box ``[x1, y1, x2, y2]``, BlazePose's 33 points (x, y, confidence), a score."""

    box: list[float]
    points: np.ndarray
    score: float

    def body25(self) -> list[list[float]]:
        """BODY_25 rows ``[x, y, confidence]`` (what the store keeps)."""
        return [[round(float(v), 3) for v in row] for row in blazepose_to_body25(self.points)]

    def coco17(self) -> list[list[float]]:
        return [[round(float(v), 3) for v in row] for row in blazepose_to_coco17(self.points)]

    def in_layout(self, layout: str) -> list[list[float]]:
        """:meth:`body25` or :meth:`coco17` by layout name."""
        return self.coco17() if layout == "coco17" else self.body25()


def landmark_box(points: np.ndarray, margin: float = BOX_MARGIN, visible: float = VISIBLE) -> list[float]:
    """The box of the landmarks seen with confidence ``visible`` (all when too few), widened by ``margin``."""
    seen = points[points[:, 2] >= visible]
    if len(seen) < 4:
        seen = points
    x1, y1 = seen[:, 0].min(), seen[:, 1].min()
    x2, y2 = seen[:, 0].max(), seen[:, 1].max()
    dx, dy = (x2 - x1) * margin, (y2 - y1) * margin
    return [float(x1 - dx), float(y1 - dy), float(x2 + dx), float(y2 + dy)]


def _score(points: np.ndarray) -> float:
    return float(blazepose_to_coco17(points)[:, 2].mean())


def _clean(points: np.ndarray, width: int, height: int) -> np.ndarray:
    """Points outside the image are not detected (confidence 0), as OpenPose reports them."""
    points = points.copy()
    outside = (points[:, 0] < 0) | (points[:, 1] < 0) | (points[:, 0] >= width) | (points[:, 1] >= height)
    points[outside, 2] = 0.0
    return points


def pose_in_box(model: LandmarkModel, image: np.ndarray, box: list[float]) -> DetectedPerson | None:
    """The keypoints of the person in ``box`` (its box is kept as given), or None when none is found."""
    x1, y1, x2, y2 = box
    side = max(x2 - x1, y2 - y1, 1.0)
    best: tuple[float, np.ndarray] | None = None
    for scale, shift in BOX_REGIONS:
        center = ((x1 + x2) / 2, (y1 + y2) / 2 + shift * (y2 - y1))
        points = model.landmarks(image, center, side * scale)
        if points is None:
            continue
        fit = iou(landmark_box(points), box)
        if best is None or fit > best[0]:
            best = (fit, points)
        if fit >= GOOD_FIT:
            break
    if best is None or best[0] < MIN_FIT:
        return None
    fit, points = best
    refined = _upright_again(model, image, points)
    if refined is not None and iou(landmark_box(refined), box) >= fit:
        points = refined
    points = _clean(points, image.shape[1], image.shape[0])
    return DetectedPerson(list(map(float, box)), points, _score(points))


def _upright_again(model: LandmarkModel, image: np.ndarray, points: np.ndarray) -> np.ndarray | None:
    """The landmarks once more in the region the first ones span, turned so that the body is upright.

    This is how BlazePose tracks a person from frame to frame; here it
    corrects a first region that was off-centre, too loose or tilted.
    """
    from contactlab.detect.blazepose import upright_rotation

    x1, y1, x2, y2 = landmark_box(points, 0.0)
    return model.landmarks(image, ((x1 + x2) / 2, (y1 + y2) / 2), 1.25 * max(x2 - x1, y2 - y1),
                           upright_rotation(points))


def find_persons(model: LandmarkModel, image: np.ndarray) -> list[DetectedPerson]:
    """Every person whose face can be found, with a box from its keypoints; best score first."""
    found = []
    for face, _ in model.faces(image):
        person = _person_at_face(model, image, face)
        if person is not None:
            found.append(person)
    return sorted(found, key=lambda p: -p.score)


def _person_at_face(model: LandmarkModel, image: np.ndarray, face: list[float]) -> DetectedPerson | None:
    fx1, fy1, fx2, fy2 = face
    face_height = max(fy2 - fy1, 1.0)
    for side, below in FACE_REGIONS:
        points = model.landmarks(image, ((fx1 + fx2) / 2, fy1 + below * face_height), side * face_height)
        if points is not None and _nose_at(points, face):
            break
    else:
        return None
    refined = _upright_again(model, image, points)
    if refined is not None and _nose_at(refined, face):
        points = refined
    points = _clean(points, image.shape[1], image.shape[0])
    return DetectedPerson(landmark_box(points, visible=EXTENT), points, _score(points))


def _nose_at(points: np.ndarray, face: list[float]) -> bool:
    """True when the landmarks' nose lies at ``face`` (else they are another person's)."""
    fx1, fy1, fx2, fy2 = face
    pad = NOSE_AT_FACE * max(fx2 - fx1, fy2 - fy1)
    x, y = points[0, :2]
    return fx1 - pad <= x <= fx2 + pad and fy1 - pad <= y <= fy2 + pad
