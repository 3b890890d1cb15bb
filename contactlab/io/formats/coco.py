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
from contactlab.io.formats.common import Checker, find_image, load_json
from contactlab.io.formats.matching import assign_ids
from contactlab.io.formats.registry import ImportFormat, ImportRequest, register
from contactlab.io.store import ImportBatch, ItemIn, PersonIn

ANNOTATION_KEYS = ("image_id", "keypoints", "bbox")


def read_coco(source: str | os.PathLike, images: str | os.PathLike | None = None,
              existing: dict[str, list[tuple[int, list[float] | None]]] | None = None) -> ImportBatch:
    """Validate a COCO keypoints file into an import (images looked up in ``images``)."""
    source = Path(source)
    check = Checker(source)
    data = check.obj(load_json(source))
    for key in ("images", "annotations"):
        if key not in data:
            check.fail("missing field", field=key)
    items: dict[int, ItemIn] = {}
    batch = ImportBatch(source=str(source), format="coco")
    for k, image in enumerate(check.list(data["images"], field="images")):
        entry = f"images[{k}]"
        image = check.obj(image, entry)
        image_id = check.int(image.get("id"), entry, "id")
        file_name = image.get("file_name")
        if not isinstance(file_name, str) or not file_name:
            check.fail("must be a non-empty string", entry, "file_name")
        if image_id in items:
            check.fail(f"image id {image_id} appears twice", entry, "id")
        width = check.int(image["width"], entry, "width", 1) if "width" in image else None
        height = check.int(image["height"], entry, "height", 1) if "height" in image else None
        item = ItemIn(name=Path(file_name).stem, width=width, height=height)
        path = (Path(images) / file_name) if images else None
        if path is None or not path.is_file():
            path = find_image(Path(images), item.name) if images else None
        if path is None:
            batch.missing_images.append(item.name)
        else:
            item.image = str(path.resolve())
        items[image_id] = item
    for k, annotation in enumerate(check.list(data["annotations"], field="annotations")):
        _read_annotation(check, f"annotations[{k}]", annotation, items)
    for item in items.values():
        assign_ids(item.persons, (existing or {}).get(item.name, []))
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
    return read_coco(request.source, request.images, request.existing_boxes())


register(ImportFormat(
    name="coco", order=20, read=_read, options=("--images",),
    source="a COCO keypoints file",
    description="one item per `images` entry, one person per annotation (box, COCO-17 keypoints as read)",
))
