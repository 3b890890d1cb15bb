"""What one fit needs, as a plain snapshot: keypoints, camera, contacts, start.

:class:`FitProblem` is copied out of the app's state (or the store) before a
fit starts, so the fitter never touches live objects. :meth:`FitProblem.checked`
refuses bad input with a :class:`~contactlab.errors.ContactLabError` that
names the field.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from contactlab.body.keypoints import LAYOUTS
from contactlab.body.params import BodyParams
from contactlab.fit.camera import Camera
from contactlab.errors import ContactLabError


@dataclasses.dataclass(frozen=True)
class GroundPlane:
    """Points ``x`` with ``normal . x + offset >= 0`` are above ground (camera frame)."""

    normal: tuple[float, float, float]
    offset: float


@dataclasses.dataclass
class FitProblem:
    """A snapshot of one pair to fit.

    Attributes:
        keypoints: per person a (K, 3) array of pixel x, y and confidence.
        layout: keypoint layout, ``"body25"`` or ``"coco17"`` (one for both,
            or one per person).
        camera: pinhole intrinsics (``Camera.default(W, H)`` if unknown).
        region_pairs: (N, 2) int region ids (A, B) in contact.
        facet_pairs: (M, 2) int face ids (A, B) the annotator clicked.
        init_params: start parameters of both people (B = 2), or None to
            start from the keypoints.
        weights: overrides of term weights, ``{"contact": 5.0}`` for every
            stage or ``{"stage2.penetration": 0.0}`` for one stage.
        seed: seeds the region vertex subsets (the fit is deterministic).
        ground: optional ground plane.
        entry: name of the item/pair, used in error messages.
        region_people, facet_people: (N, 2) / (M, 2) person indices (into
            ``keypoints``) of each region / facet pair; None means (0, 1) for
            all. With them one problem holds every pair of an image, each
            person one body.
        flip_facing: person indices whose facing from the keypoints is turned
            by 180 degrees (the annotator's hint).
        depth_order: (front, back) person indices: the first is nearer the
            camera (the annotator's hint; else the keypoints decide).
        limb_start: start (without ``init_params``) with the seen limbs along
            their keypoints rather than at rest (one of ``fit.fitter``'s starts).
    """

    keypoints: Sequence[np.ndarray]
    camera: Camera
    layout: str | Sequence[str] = "body25"
    region_pairs: np.ndarray | Sequence = ()
    facet_pairs: np.ndarray | Sequence = ()
    init_params: BodyParams | None = None
    weights: dict[str, float] = dataclasses.field(default_factory=dict)
    seed: int = 0
    ground: GroundPlane | None = None
    entry: str | None = None
    region_people: np.ndarray | Sequence | None = None
    facet_people: np.ndarray | Sequence | None = None
    flip_facing: tuple[int, ...] = ()
    depth_order: tuple[tuple[int, int], ...] = ()
    limb_start: bool = False

    @property
    def num_people(self) -> int:
        return len(self.keypoints)

    def person_pairs(self) -> list[tuple[int, int]]:
        """The unordered pairs of persons that have correspondences, as (low, high); always (0, 1) for two people.

        A correspondence stored as (1, 0) names the same pair as (0, 1): both
        directions of a pair are tested once, and its depth order is tried once.
        """
        pairs = {(0, 1)} if self.num_people == 2 else set()
        for people in (self.region_people, self.facet_people):
            if people is not None:
                pairs |= {(min(int(a), int(b)), max(int(a), int(b))) for a, b in np.asarray(people).reshape(-1, 2)}
        return sorted(pairs)

    @property
    def layouts(self) -> list[str]:
        if isinstance(self.layout, str):
            return [self.layout] * len(self.keypoints)
        return list(self.layout)

    def checked(self, num_regions: int, num_faces: int) -> "FitProblem":
        """A copy with arrays normalised; raises ContactLabError on bad input."""
        self.camera.validate()
        if len(self.keypoints) < 2:
            raise self._error(f"needs keypoints of at least 2 people, got {len(self.keypoints)}", "keypoints")
        layouts = self.layouts
        keypoints = [self._checked_keypoints(p, k, lay) for p, (k, lay) in enumerate(zip(self.keypoints, layouts))]
        region_pairs = self._checked_pairs(self.region_pairs, num_regions, "region_pairs", "region id")
        facet_pairs = self._checked_pairs(self.facet_pairs, num_faces, "facet_pairs", "face id")
        people = len(keypoints)
        region_people = self._checked_people(self.region_people, len(region_pairs), people, "region_people")
        facet_people = self._checked_people(self.facet_people, len(facet_pairs), people, "facet_people")
        if self.init_params is not None:
            if self.init_params.batch_size != people:
                raise self._error(f"init_params holds {self.init_params.batch_size} people, expected {people}", "init_params")
            self.init_params.validate(source=None)
        return dataclasses.replace(self, keypoints=keypoints, layout=layouts, region_pairs=region_pairs, facet_pairs=facet_pairs,
                                   region_people=region_people, facet_people=facet_people)

    def _checked_people(self, people, count: int, num_people: int, field: str) -> np.ndarray:
        if people is None:
            return np.tile(np.array([[0, 1]], dtype=np.int64), (count, 1))
        array = np.asarray(people, dtype=np.int64).reshape(-1, 2)
        if len(array) != count:
            raise self._error(f"has {len(array)} rows, expected one per pair ({count})", field)
        if ((array < 0) | (array >= num_people)).any() or (array[:, 0] == array[:, 1]).any():
            raise self._error(f"person indices must be two different values in 0..{num_people - 1}", field)
        return array

    def _error(self, message: str, field: str) -> ContactLabError:
        return ContactLabError(message, entry=self.entry, field=field)

    def _checked_keypoints(self, person: int, keypoints, layout: str) -> np.ndarray:
        field = f"keypoints[{person}]"
        if layout not in LAYOUTS:
            raise self._error(f"unknown keypoint layout {layout!r} (known: {', '.join(LAYOUTS)})", "layout")
        array = np.asarray(keypoints, dtype=np.float64) if keypoints is not None else np.zeros((0, 3))
        want = len(LAYOUTS[layout])
        if array.ndim != 2 or array.shape != (want, 3):
            raise self._error(f"has shape {array.shape}, expected ({want}, 3) for layout {layout}", field)
        if not np.isfinite(array).all():
            raise self._error("contains NaN or infinite values", field)
        if not (array[:, 2] > 0).any():
            raise self._error(f"person {person} has no detected keypoints (all confidences are 0)", field)
        if (array[:, 2] < 0).any():
            raise self._error("confidences must not be negative", field)
        return array

    def _checked_pairs(self, pairs, limit: int, field: str, what: str) -> np.ndarray:
        array = np.asarray(pairs if pairs is not None else (), dtype=np.float64).reshape(-1, 2) if len(pairs) else np.zeros((0, 2))
        if not np.isfinite(array).all() or not (array == np.round(array)).all():
            raise self._error(f"{what}s must be integers", field)
        array = array.astype(np.int64)
        bad = (array < 0) | (array >= limit)
        if bad.any():
            value = int(array[bad][0])
            raise self._error(f"unknown {what} {value} (valid: 0..{limit - 1})", field)
        return array
