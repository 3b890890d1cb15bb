"""Import any supported source into a project: read and validate, then one transaction.

``import_source(project, source, fmt)`` is what ``contactlab import`` runs.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Callable

from contactlab.errors import ContactLabError
from contactlab.io.atomic import atomic_path
from contactlab.io.formats import IMPORT_FORMATS
from contactlab.io.formats.common import paused_gc
from contactlab.io.pairing import add_auto_pairs
from contactlab.io.store import ImportBatch, Project


def existing_boxes(project: Project) -> dict[str, list[tuple[int, list[float] | None]]]:
    """Per image name, (person id, box) of persons without keypoints (for keypoint matching)."""
    out: dict[str, list[tuple[int, list[float] | None]]] = {}
    snapshot = project.snapshot()
    for item in snapshot.items:
        persons = snapshot.persons.get(item.id, [])
        if persons:
            out[item.name] = [(p.idx, p.box if p.keypoints is None else None) for p in persons]
    return out


def read_source(project: Project, source: str | os.PathLike, fmt: str,
                images: str | os.PathLike | None = None) -> ImportBatch:
    """Validate ``source`` in format ``fmt`` into an import batch (nothing written yet).

    An image that will have exactly two persons and no pair gets its pair (class unset).
    """
    with paused_gc():
        batch = _read_source(project, source, fmt, images)
    add_auto_pairs(project, batch)
    return batch


def _read_source(project: Project, source: str | os.PathLike, fmt: str,
                 images: str | os.PathLike | None) -> ImportBatch:
    if fmt not in IMPORT_FORMATS:
        raise ContactLabError(f"unknown import format {fmt!r}; choose from {', '.join(IMPORT_FORMATS)}",
                              field="--format")
    if not Path(source).exists():
        raise ContactLabError("not found", file=source)
    if fmt == "images":
        from contactlab.io.formats.images import read_images

        return read_images(source)
    if fmt == "openpose":
        from contactlab.io.formats.openpose import read_openpose

        return read_openpose(source, images, existing_boxes(project))
    if fmt == "coco":
        from contactlab.io.formats.coco import read_coco

        return read_coco(source, images, existing_boxes(project))
    if fmt == "chi3d":
        from contactlab.io.formats.chi3d import read_chi3d

        return read_chi3d(source, project.body_model)
    from contactlab.io.formats import flickrci3d

    if fmt == "flickrci3d":
        return flickrci3d.read_signatures(_file_in(source, flickrci3d.SIGNATURE_FILE), project.body_model, images)
    return flickrci3d.read_classification(_file_in(source, flickrci3d.CLASSIFICATION_FILE), project.body_model, images)


def _file_in(source: str | os.PathLike, name: str) -> Path:
    """``source`` itself, or ``source/name`` when ``source`` is a folder."""
    source = Path(source)
    return source / name if source.is_dir() else source


def copy_images(project: Project, batch: ImportBatch, progress: Callable[[int], None] | None = None) -> int:
    """Copy the batch's images into ``<project>/images/`` (atomically each) and point the items there."""
    target_dir = project.folder / "images"
    copied = 0
    for item in batch.items:
        if item.image is None or not Path(item.image).is_file():
            continue
        source = Path(item.image)
        target = target_dir / f"{item.name}{source.suffix.lower()}"
        if source.resolve() != target.resolve():
            with atomic_path(target) as tmp:
                shutil.copyfile(source, tmp)
            copied += 1
        item.image = str(target.resolve())
        if progress:
            progress(1)
    return copied


def import_source(project: Project, source: str | os.PathLike, fmt: str, *, images: str | os.PathLike | None = None,
                  copy: bool = False, progress: Callable[[int], None] | None = None) -> tuple[ImportBatch, dict]:
    """Read, validate and write ``source``; returns the batch (with ``missing_images``) and counts."""
    batch = read_source(project, source, fmt, images)
    if copy:
        copy_images(project, batch)
    stats = project.import_batch(batch, progress)
    return batch, stats
