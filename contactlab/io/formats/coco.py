"""COCO keypoint files: ``images`` (``id``, ``file_name``, size) and ``annotations``
(``image_id``, ``keypoints`` 17 x 3 with visibility 0/1/2, ``bbox`` [x, y, w, h]).

Keypoints are stored as read, in the ``coco17`` layout (the fitter converts
with :func:`contactlab.body.keypoints.coco17_to_body25`). Images without
annotations become items without persons.
"""

from __future__ import annotations

import os
from pathlib import Path

from contactlab.body.keypoints import COCO17
from contactlab.io.formats.common import MAX_IMAGE_SIDE, Checker, find_image, image_in
from contactlab.io.formats.jsonfile import load_json
from contactlab.io.formats.matching import ExistingPerson, match_existing
from contactlab.io.formats.registry import ImportFormat, ImportRequest, register
from contactlab.io.store import ImportBatch, ItemIn, PersonIn

ANNOTATION_KEYS = ("image_id", "keypoints", "bbox")


def read_coco(source: str | os.PathLike, images: str | os.PathLike | None = None,
              existing: dict[str, list[ExistingPerson]] | None = None) -> ImportBatch:
    """Validate a COCO keypoints file into an import (images looked up in ``images``)."""
    source = Path(source)
    check = Checker(source)
    data = check.obj(load_json(source))
    for key in ("images", "annotations"):
        if key not in data:
            check.fail("missing field", field=key)
    items: dict[int, ItemIn] = {}
    stems: dict[str, str] = {}
    batch = ImportBatch(source=str(source), format="coco")
    for k, image in enumerate(check.list(data["images"], field="images")):
        entry = f"images[{k}]"
        image = check.obj(image, entry)
        image_id = check.int(image.get("id"), entry, "id")
        file_name = check.name(image.get("file_name"), entry, "file_name")
        if image_id in items:
            check.fail(f"image id {image_id} appears twice", entry, "id")
        width = check.int(image["width"], entry, "width", 1, MAX_IMAGE_SIDE) if "width" in image else None
        height = check.int(image["height"], entry, "height", 1, MAX_IMAGE_SIDE) if "height" in image else None
        item = ItemIn(name=Path(file_name).stem, width=width, height=height)
        if item.name in stems:
            check.fail(f"two images are named {item.name!r} ({stems[item.name]} and {entry}); an item name "
                       "must be unique", entry, "file_name")
        stems[item.name] = entry
        folder = Path(images) if images else None
        path = image_in(check, folder, file_name, entry, "file_name")
        if path is None and folder is not None:
            path = find_image(folder, item.name)
        if path is None:
            batch.missing_images.append(item.name)
        else:
            item.image = str(path.resolve())
        items[image_id] = item
    for k, annotation in enumerate(check.list(data["annotations"], field="annotations")):
        _read_annotation(check, f"annotations[{k}]", annotation, items)
    for item in items.values():
        match_existing(item.persons, (existing or {}).get(item.name, []))
    batch.items = list(items.values())
    return batch


def _read_annotation(check: Checker, entry: str, annotation: object, items: dict[int, ItemIn]) -> None:
    annotation = check.obj(annotation, entry)
    image_id = check.int(annotation.get("image_id"), entry, "image_id")
    if image_id not in items:
        check.fail(f"image id {image_id} is not in 'images'", entry, "image_id")
    flat = annotation.get("keypoints") or []
    points = check.keypoints(flat, len(COCO17), entry, "keypoints") if flat else None
    box = None
    if annotation.get("bbox") is not None:
        x, y, w, h = check.numbers(annotation["bbox"], entry, "bbox", 4)
        if w < 0 or h < 0:
            check.fail(f"negative box size {w} x {h}", entry, "bbox")
        box = [x, y, x + w, y + h]
    extra = {key: value for key, value in annotation.items() if key not in ANNOTATION_KEYS}
    items[image_id].persons.append(PersonIn(
        idx=len(items[image_id].persons), box=box, keypoints=points, layout="coco17" if points else None,
        source="coco", extra={"coco": extra} if extra else {},
    ))


def _read(request: ImportRequest) -> ImportBatch:
    return read_coco(request.source, request.images, request.existing_persons())


register(ImportFormat(
    name="coco", order=20, read=_read, options=("--images",),
    source="a COCO keypoints file",
    description="one item per `images` entry, one person per annotation (box, COCO-17 keypoints as read)",
))
