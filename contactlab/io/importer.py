"""Import any source of the format registry into a project: read and validate, then one transaction.

``import_source(project, source, fmt)`` is what ``contactlab import`` runs.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Callable

from contactlab.atomic import atomic_path
from contactlab.errors import ContactLabError
from contactlab.io.formats.common import paused_gc
from contactlab.io.formats.registry import ImportRequest, import_formats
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
    """Validate ``source`` in format ``fmt`` into an import batch (nothing written yet)."""
    formats = import_formats()
    if fmt not in formats:
        raise ContactLabError(f"unknown import format {fmt!r}; choose from {', '.join(formats)}", field="--format")
    if not Path(source).exists():
        raise ContactLabError("not found", file=source)
    request = ImportRequest(Path(source), None if images is None else Path(images), project.body_model,
                            lambda: existing_boxes(project))
    with paused_gc():
        return formats[fmt].read(request)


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
