"""What the window shows of one item, read from the project (no Qt).

:func:`load_item` gathers an item's image, persons and pairs;
:func:`posed_bodies` turns a stored fit into vertices per person;
:func:`project_to_image` maps vertices to pixels with the item's camera.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from contactlab.annotate.signature import PairAnnotation
from contactlab.io.store import Fit, Item, Pair, Person, Project

PERSON_COLORS = [(255, 120, 60), (70, 170, 255), (120, 220, 90), (230, 90, 220), (240, 210, 60), (90, 230, 220)]
ROLE_COLORS = {"A": (255, 120, 60), "B": (70, 170, 255)}


@dataclasses.dataclass
class ItemData:
    """One item as shown: its image (H, W, 3 uint8 or None), persons and pairs."""

    item: Item
    image: np.ndarray | None
    persons: list[Person]
    pairs: list[Pair]

    def person(self, idx: int) -> Person | None:
        return next((p for p in self.persons if p.idx == idx), None)

    def pair_of(self, person_a: int, person_b: int) -> Pair | None:
        """The stored pair made of these two persons, in either order."""
        wanted = {person_a, person_b}
        return next((p for p in self.pairs if {p.annotation.person_a, p.annotation.person_b} == wanted), None)


class ProjectPairStore:
    """The controller's :class:`~contactlab.app.controller.PairStore` on a :class:`Project`."""

    def __init__(self, project: Project) -> None:
        self.project = project

    def load_pair(self, pair_key: int) -> PairAnnotation:
        return self.project.annotation(pair_key)

    def save_pair(self, pair_key: int, annotation: PairAnnotation, action: str) -> None:
        self.project.update_annotation(pair_key, lambda _: annotation, f"app: {action}")

    def add_fit(self, pair_key: int, params: dict, metrics: dict):
        """Store an accepted fit; returns the history entry that created it (the undo token)."""
        fit_id = self.project.add_fit(pair_key, params, json_safe(metrics), kind="fit", accepted=True)
        return next(e for e in self.project.history(entity="fit", entity_id=fit_id) if e.action == "fit.add")

    def remove_fit(self, token) -> None:
        self.project.revert(token)

    def restore_fit(self, token) -> None:
        self.project.apply(token)


def json_safe(value: Any) -> Any:
    """``value`` with NaN and infinities as None and numpy scalars as Python ones (the store refuses NaN)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def load_image(path) -> np.ndarray | None:
    from PIL import Image

    if path is None or not path.is_file():
        return None
    with Image.open(path) as image:
        return np.asarray(image.convert("RGB"))


def load_item(project: Project, item_id: int) -> ItemData:
    item = project.item(item_id)
    return ItemData(item, load_image(project.image_path(item)), project.persons(item_id), project.pairs(item_id))


def shown_fit(project: Project, pair_id: int) -> Fit | None:
    """The bodies the window shows for a pair: its current fit, else its reference bodies."""
    return project.current_fit(pair_id) or project.reference_fit(pair_id)


def posed_bodies(model, fit: Fit) -> dict[int, np.ndarray]:
    """Vertices (V, 3) of each person of ``fit``, keyed by person id in the image."""
    from contactlab.body.posing import posed_fit  # imported late: the window shows before torch has loaded

    return posed_fit(model, fit.params, source=f"fit {fit.id}")


def camera_matrix(item: Item, image_shape: tuple[int, ...] | None = None) -> np.ndarray | None:
    """The item's 3x3 intrinsics (:func:`contactlab.fit.camera.item_camera`), None when the size is unknown."""
    from contactlab.errors import ContactLabError
    from contactlab.fit.camera import item_camera

    size = None if image_shape is None else (image_shape[1], image_shape[0])
    try:
        return item_camera(item, size).matrix
    except ContactLabError:
        return None


def project_to_image(intrinsics: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """(V, 2) pixels of camera-frame vertices (OpenCV: x right, y down, z forward)."""
    depth = np.clip(vertices[:, 2:3], 1e-6, None)
    return (vertices @ intrinsics.T)[:, :2] / depth
