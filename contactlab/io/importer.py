"""Import any source of the format registry into a project: read and validate, then one transaction.

``import_source(project, source, fmt)`` is what ``contactlab import`` runs.
"""

from __future__ import annotations

import filecmp
import os
import shutil
from pathlib import Path
from typing import Callable

from contactlab.atomic import atomic_path
from contactlab.errors import ContactLabError
from contactlab.io.formats.common import inside, paused_gc, safe_file_name
from contactlab.io.formats.registry import ImportRequest, import_formats
from contactlab.io.formats.matching import ExistingPerson
from contactlab.io.pairing import add_auto_pairs
from contactlab.io.store import ImportBatch, Project


def existing_persons(project: Project) -> dict[str, list[ExistingPerson]]:
    """Per image name, (person id, box, keypoints) of its persons (for keypoint matching)."""
    out: dict[str, list[ExistingPerson]] = {}
    snapshot = project.snapshot()
    for item in snapshot.items:
        persons = snapshot.persons.get(item.id, [])
        if persons:
            out[item.name] = [(p.idx, p.box, p.keypoints) for p in persons]
    return out


def read_source(project: Project | None, source: str | os.PathLike, fmt: str,
                images: str | os.PathLike | None = None, *, body_model: str | None = None) -> ImportBatch:
    """Validate ``source`` in format ``fmt`` into an import batch (nothing written yet).

    ``project`` None reads for a project not made yet, of ``body_model``: a
    first import is validated before its project is created. An image that
    will have exactly two persons and no pair gets its pair (class unset).
    """
    formats = import_formats()
    if fmt not in formats:
        raise ContactLabError(f"unknown import format {fmt!r}; choose from {', '.join(formats)}", field="--format")
    if not Path(source).exists():
        raise ContactLabError("not found", file=source)
    if images is not None and not Path(images).is_dir():
        raise ContactLabError("image folder not found", file=images, field="--images")
    model = project.body_model if project is not None else body_model or "anny"
    request = ImportRequest(Path(source), None if images is None else Path(images), model,
                            (lambda: existing_persons(project)) if project is not None else dict)
    with paused_gc():
        try:
            batch = formats[fmt].read(request)
        except RecursionError:
            raise ContactLabError("nested too deeply to read", file=source) from None
    add_auto_pairs(project, batch)
    return batch


def copy_images(project: Project, batch: ImportBatch, progress: Callable[[int], None] | None = None,
                created: list[Path] | None = None) -> int:
    """Copy the batch's images into ``<project>/images/`` (atomically each) and point the items there.

    Each copy is named from its item by :func:`safe_file_name` and checked to
    stay in ``images/``; an image already there with the same bytes is reused,
    a different one is never replaced (the copy takes the next free name).
    The files this call made are appended to ``created`` (for a rollback).
    """
    target_dir = project.folder / "images"
    copied = 0
    for item in batch.items:
        if item.image is None or not Path(item.image).is_file():
            continue
        source = Path(item.image)
        target = _copy_target(target_dir, safe_file_name(item.name), source)
        if not target.exists():
            with atomic_path(inside(target_dir, target)) as tmp:
                shutil.copyfile(source, tmp)
            copied += 1
            if created is not None:
                created.append(target)
        item.image = str(target.resolve())
        if progress:
            progress(1)
    return copied


def _copy_target(folder: Path, stem: str, source: Path) -> Path:
    """``folder/stem.suffix``, or ``stem-2.suffix``... when a different file has that name."""
    suffix = source.suffix.lower()
    for k in range(1, 10_000):
        target = folder / (f"{stem}{suffix}" if k == 1 else f"{stem}-{k}{suffix}")
        if not target.exists() or target.resolve() == source.resolve() or filecmp.cmp(target, source, shallow=False):
            return target
    raise ContactLabError("too many different images of this name in images/", file=folder / stem)


def still_missing(project: Project, batch: ImportBatch) -> list[str]:
    """The batch's items whose image the project still cannot find after the import (an item that
    already had a working image keeps it, so a keypoint import without images reports nothing)."""
    missing = {item.name for item in project.missing_images()}
    return [item.name for item in batch.items if item.name in missing]


def import_source(project: Project, source: str | os.PathLike, fmt: str, *, images: str | os.PathLike | None = None,
                  copy: bool = False, progress: Callable[[int], None] | None = None) -> tuple[ImportBatch, dict]:
    """Read, validate and write ``source``; returns the batch (with ``missing_images``) and counts."""
    batch = read_source(project, source, fmt, images)
    if copy:
        copy_images(project, batch)
    stats = project.import_batch(batch, progress)
    return batch, stats
