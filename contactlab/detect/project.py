"""Detected keypoints into a project: ``contactlab detect`` and Item > Detect keypoints.

:func:`detect_item` runs the detector on one item's photo and writes what it
found in one transaction, each change a history row (undoable):

- a person with a box and no keypoints gets keypoints (``person.detect``);
- where the item has no boxes (or ``find_persons``), persons are looked for
  from their faces and added (``person.add``), skipping any that overlaps a
  person the item has;
- keypoints are stored as BODY_25 (or COCO-17) with source ``"detected"``. Keypoints from
  anywhere else (imported, or an annotator's) are never replaced; detected
  ones only with ``overwrite_detected``, and not once an annotator edited them;
- an item left with exactly two persons and no pair gets its pair
  (:func:`contactlab.io.pairing.auto_pair`).

The detector is read from the photo before the write transaction opens, so
a slow detection never holds the project's write lock.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import Callable

from contactlab.detect.persons import DetectedPerson, find_persons, pose_in_box
from contactlab.errors import ContactLabError
from contactlab.io.formats.common import box_of_keypoints
from contactlab.io.formats.matching import iou
from contactlab.io.pairing import auto_pair
from contactlab.io.store import Item, Person, Project

SOURCE = "detected"
LAYOUTS = ("body25", "coco17")
OVERLAP = 0.3  # a person found from a face that overlaps a known person this much is that person
# History actions that are the detector's own (anything else that set keypoints was an annotator).
DETECTOR_ACTIONS = {"person.add", "person.detect", "undo", "redo"}


@dataclasses.dataclass(frozen=True)
class ItemDetection:
    """What :func:`detect_item` did to one item."""

    item: str
    detected: int = 0  # boxed persons given keypoints
    added: int = 0  # persons found and added
    kept: int = 0  # persons whose keypoints were left alone
    missed: int = 0  # boxed persons in which no one was found
    pair_id: int | None = None  # the pair made because two persons are there
    seconds: float = 0.0
    skipped: str | None = None  # why nothing was done (no image)


@functools.lru_cache(maxsize=1)
def default_model():
    """The detector, loaded once per process (mediapipe's BlazePose and face models)."""
    from contactlab.detect.blazepose import BlazePose

    return BlazePose()


def detect_item(project: Project, item: Item, *, overwrite_detected: bool = False, find: bool | None = None,
                layout: str = "body25", model=None) -> ItemDetection:
    """Detect the persons and keypoints of ``item``'s photo and store them (see the module docstring).

    ``find`` None looks for new persons only when the item has no boxes;
    ``layout`` is ``"body25"`` or ``"coco17"``; ``model`` defaults to :func:`default_model`.
    """
    from contactlab.detect.images import load_rgb

    if layout not in LAYOUTS:
        raise ContactLabError(f"unknown keypoint layout {layout!r}; choose from {', '.join(LAYOUTS)}",
                              field="--layout")

    start = time.perf_counter()
    path = project.image_path(item)
    if path is None or not path.is_file():
        return ItemDetection(item.name, skipped=f"image missing ({path or 'none'})")
    persons = project.persons(item.id)
    targets, kept = _targets(project, persons, overwrite_detected)
    if find is None:
        find = not any(p.box for p in persons)
    if not targets and not find:
        return ItemDetection(item.name, kept=kept, seconds=time.perf_counter() - start)
    model = model or default_model()
    image = load_rgb(path)
    in_boxes = {p.id: pose_in_box(model, image, p.box) for p in targets}
    new = _new_persons(find_persons(model, image), persons) if find else []
    with project.edits():
        for person_id, found in in_boxes.items():
            if found is not None:
                project.update_person(person_id, "person.detect", keypoints=found.in_layout(layout), layout=layout,
                                      source=SOURCE)
        for found in new:
            project.add_person(item.id, box=found.box, keypoints=found.in_layout(layout), layout=layout,
                               source=SOURCE)
        pair_id = auto_pair(project, item.id)
    detected = sum(found is not None for found in in_boxes.values())
    return ItemDetection(item.name, detected, len(new), kept, len(in_boxes) - detected, pair_id,
                         time.perf_counter() - start)


def detect_project(project: Project, items: list[Item] | None = None, *, overwrite_detected: bool = False,
                   find: bool | None = None, layout: str = "body25", model=None,
                   progress: Callable[[ItemDetection], None] | None = None) -> list[ItemDetection]:
    """:func:`detect_item` for each of ``items`` (default all), reporting each result to ``progress``."""
    results = []
    for item in project.items() if items is None else items:
        result = detect_item(project, item, overwrite_detected=overwrite_detected, find=find, layout=layout,
                             model=model)
        results.append(result)
        if progress:
            progress(result)
    return results


def _targets(project: Project, persons: list[Person], overwrite_detected: bool) -> tuple[list[Person], int]:
    """(boxed persons to detect keypoints in, how many persons keep theirs)."""
    targets, kept = [], 0
    for person in persons:
        if person.keypoints is None:
            if person.box:
                targets.append(person)
        elif overwrite_detected and person.box and person.source == SOURCE and not annotator_edited(project, person):
            targets.append(person)
        else:
            kept += 1
    return targets, kept


def annotator_edited(project: Project, person: Person) -> bool:
    """True when someone other than the detector changed the person's keypoints (from its history)."""
    return any(entry.action not in DETECTOR_ACTIONS and isinstance(entry.after, dict) and "keypoints" in entry.after
               for entry in project.history(entity="person", entity_id=person.id))


def _new_persons(found: list[DetectedPerson], persons: list[Person]) -> list[DetectedPerson]:
    """The found persons that are none of the known ones, by box overlap.

    Found persons are not compared with each other: each is at its own face,
    and two people hugging overlap a lot.
    """
    known = [p.box or box_of_keypoints(p.keypoints) for p in persons if p.box or p.keypoints]
    return [person for person in found if all(iou(person.box, box) < OVERLAP for box in known if box)]
