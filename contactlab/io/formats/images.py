"""A plain folder of images: one item per image, no persons yet."""

from __future__ import annotations

import os
from pathlib import Path

from contactlab.io.formats.common import Checker, image_size, is_inside, list_images
from contactlab.io.formats.registry import ImportFormat, ImportRequest, register
from contactlab.io.store import ImportBatch, ItemIn


def read_images(folder: str | os.PathLike) -> ImportBatch:
    """One item per image file in ``folder`` (named by its stem), with its size."""
    folder = Path(folder)
    batch = ImportBatch(source=str(folder), format="images")
    seen: dict[str, Path] = {}
    check = Checker(folder)
    for path in list_images(folder):
        if path.stem in seen:
            check.fail(f"{seen[path.stem].name} and {path.name} would both be item {path.stem!r}; rename one",
                       path.name)
        if not is_inside(path, folder):
            check.fail(f"{path.name} is a link to a file outside the folder", path.name)
        check.name(path.stem, path.name)
        seen[path.stem] = path
        width, height = image_size(path)
        batch.items.append(ItemIn(name=path.stem, image=str(path.resolve()), width=width, height=height))
    return batch


def add_image_folder(batch: ImportBatch, folder: str | os.PathLike | None) -> None:
    """Attach the images of ``folder`` to the batch's items (by stem), adding items for the others.

    Items whose image is not there are listed in ``batch.missing_images``.
    """
    if folder is None:
        batch.missing_images += [item.name for item in batch.items if item.image is None]
        return
    images = {item.name: item for item in read_images(folder).items}
    for item in batch.items:
        found = images.pop(item.name, None)
        if found is None:
            batch.missing_images.append(item.name)
        else:
            item.image, item.width, item.height = found.image, found.width, found.height
    batch.items += images.values()


def _read(request: ImportRequest) -> ImportBatch:
    return read_images(request.source)


register(ImportFormat(
    name="images", order=0, read=_read,
    source="a folder of images",
    description="one item per image (named by its stem), with its size",
))
