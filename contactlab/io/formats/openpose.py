"""OpenPose JSON keypoints: one file per image (``<image>.json`` or ``<image>_keypoints.json``).

Each ``people`` entry becomes a person with BODY_25 ``pose_keypoints_2d``
(an empty or absent list gives a person without keypoints). Other keys
(face and hand keypoints, ``person_id``) are kept in the person's ``extra``.
"""

from __future__ import annotations

import os
from pathlib import Path

from contactlab.body.keypoints import BODY25
from contactlab.io.formats.common import Checker, box_of_keypoints
from contactlab.io.formats.jsonfile import load_json
from contactlab.io.formats.images import add_image_folder
from contactlab.io.formats.matching import ExistingPerson, match_existing
from contactlab.io.formats.registry import ImportFormat, ImportRequest, register
from contactlab.io.store import ImportBatch, ItemIn, PersonIn

SUFFIX = "_keypoints"


def image_name(path: Path) -> str:
    """The image a keypoint file belongs to: its stem without OpenPose's ``_keypoints``."""
    stem = path.stem
    return stem[: -len(SUFFIX)] if stem.endswith(SUFFIX) else stem


def read_openpose(source: str | os.PathLike, images: str | os.PathLike | None = None,
                  existing: dict[str, list[ExistingPerson]] | None = None) -> ImportBatch:
    """Validate a folder of OpenPose files (or one file) into an import.

    ``existing`` maps an image name to (person id, box) of persons the project
    already has without keypoints; detections overlapping them take their ids.
    """
    source = Path(source)
    if source.is_dir():
        files = sorted(source.glob("*.json"))
    elif source.is_file():
        files = [source]
    else:
        Checker(source).fail("keypoint folder or file not found")
    batch = ImportBatch(source=str(source), format="openpose")
    seen: dict[str, Path] = {}
    for path in files:
        name = image_name(path)
        if name in seen:
            Checker(path).fail(f"a second keypoint file for image {name!r} (the first is {seen[name].name})")
        seen[name] = path
        persons = read_people(path)
        match_existing(persons, (existing or {}).get(name, []))
        batch.items.append(ItemIn(name=name, persons=persons))
    add_image_folder(batch, images)
    return batch


def read_people(path: Path) -> list[PersonIn]:
    """The persons of one OpenPose file."""
    check = Checker(path)
    data = check.obj(load_json(path))
    if "people" not in data:
        check.fail("missing field", field="people")
    persons = []
    for k, person in enumerate(check.list(data["people"], field="people")):
        entry = f"people[{k}]"
        person = check.obj(person, entry)
        flat = person.get("pose_keypoints_2d") or []
        points = check.keypoints(flat, len(BODY25), entry, "pose_keypoints_2d") if flat else None
        extra = {key: value for key, value in person.items() if key != "pose_keypoints_2d"}
        persons.append(PersonIn(idx=k, box=box_of_keypoints(points) if points else None, keypoints=points,
                                layout="body25" if points else None, source="openpose",
                                extra={"openpose": extra} if extra else {}))
    return persons


def _read(request: ImportRequest) -> ImportBatch:
    return read_openpose(request.source, request.images, request.existing_persons())


register(ImportFormat(
    name="openpose", order=10, read=_read, options=("--images",),
    source="a folder of OpenPose JSON files (`<image>.json` or `<image>_keypoints.json`), or one file",
    description="one person per `people` entry, BODY_25 keypoints; `--images DIR` attaches the images",
))
