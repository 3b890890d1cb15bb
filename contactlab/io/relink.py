"""Point a project's missing images at a folder: ``contactlab relink`` and Item > Relink images...

An item whose image file is not on disk is matched to a file of the folder
with the same file name, else to one named after the item with any image
suffix. All moves are written in one transaction, one ``item.relink``
history row per item (each can be undone).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from contactlab.errors import ContactLabError
from contactlab.io.formats.common import find_image, image_size
from contactlab.io.store import Project


@dataclasses.dataclass(frozen=True)
class RelinkResult:
    """What :func:`relink_images` did: the item names relinked and those still missing."""

    relinked: list[str]
    still_missing: list[str]


def relink_images(project: Project, folder: str | os.PathLike) -> RelinkResult:
    """Point every item whose image is missing at its same-named file in ``folder`` (atomic, in the history)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ContactLabError("image folder not found", file=folder)
    moves: dict[int, tuple[str, Path]] = {}
    still_missing = []
    for item in project.missing_images():
        found = _match(folder, item.image, item.name)
        if found is None:
            still_missing.append(item.name)
        else:
            moves[item.id] = (item.name, found)
    with project.edits():
        for item_id, (_, path) in moves.items():
            width, height = image_size(path)
            changes = {"image": project.relative_path(path)}
            if width is not None:
                changes |= {"width": width, "height": height}
            project.update_item(item_id, "item.relink", **changes)
    return RelinkResult([name for name, _ in moves.values()], still_missing)


def _match(folder: Path, image: str | None, name: str) -> Path | None:
    if image:
        same_name = folder / Path(image.replace("\\", "/")).name
        if same_name.is_file():
            return same_name
    return find_image(folder, name)
