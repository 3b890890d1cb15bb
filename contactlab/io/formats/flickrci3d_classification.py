"""FlickrCI3D classification files: ``ci_classif`` lists every pair with a chosen ``contact_type`` (0, 1, 2).

Items, boxes and licences are read and written as in signature files
(:mod:`.flickrci3d`); a classification import sets only the pairs' contact class.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterator

from contactlab.annotate.signature import UNSET_CLASS, PairAnnotation
from contactlab.atomic import write_json_entries_atomic
from contactlab.io.formats.common import Checker, file_in
from contactlab.io.formats.flickrci3d import CLASSIFICATION_FILE, item_head, person_ids, read_file
from contactlab.io.formats.registry import ExportFormat, ExportOptions, ImportFormat, ImportRequest, Progress, register
from contactlab.io.store import ImportBatch, PairIn, Snapshot


def read_classification(path: str | os.PathLike, body_model: str,
                        images: str | os.PathLike | None = None) -> ImportBatch:
    """Validate a classification file (``ci_classif`` with ``contact_type``) into an import."""
    return read_file(Path(path), body_model, images, "ci_classif", "flickrci3d-classification",
                     _read_classification_pair)


def _read_classification_pair(check: Checker, where: str, pair: Any, index: int, num_persons: int,
                              body_model: str) -> PairIn:
    pair = check.obj(pair, where)
    a, b = person_ids(check, where, pair, num_persons)
    if "contact_type" not in pair:
        check.fail("missing field", where, "contact_type")
    contact_type = check.int(pair["contact_type"], where, "contact_type", 0, 2)
    keys = {k: v for k, v in pair.items() if k not in ("person_ids", "contact_type")}
    extra = {"classif_keys": keys} if keys else {}
    return PairIn(PairAnnotation(a, b, contact_class=contact_type), ord=index, extra=extra, fields=("contact_class",))


def classification_json(snapshot: Snapshot, progress: Any = None) -> dict[str, Any]:
    """The whole file's content as one dict (:func:`classification_entries` streams it)."""
    return dict(classification_entries(snapshot, progress))


def classification_entries(snapshot: Snapshot, progress: Any = None) -> Iterator[tuple[str, dict]]:
    """The ``interaction_contact_classification.json`` entries, one image at a time: every pair with a chosen ``contact_type``."""
    for item in snapshot.items:
        pairs = [p for p in snapshot.pairs.get(item.id, []) if p.annotation.contact_class != UNSET_CLASS]
        if progress:
            progress(1)
        if not pairs:
            continue
        entry = item_head(snapshot, item)
        entry["ci_classif"] = [
            {"person_ids": [p.annotation.person_a, p.annotation.person_b],
             "contact_type": p.annotation.contact_class, **p.extra.get("classif_keys", {})}
            for p in pairs
        ]
        entry.update(item.extra.get("keys", {}))
        yield item.name, entry


def _import(request: ImportRequest) -> ImportBatch:
    return read_classification(file_in(request.source, CLASSIFICATION_FILE), request.body_model, request.images)


def export_classification(snapshot: Snapshot, out: Path, progress: Progress, options: ExportOptions) -> list[Path]:
    path = out / CLASSIFICATION_FILE
    write_json_entries_atomic(path, classification_entries(snapshot, progress("classification", len(snapshot.items))))
    return [path]


register(ImportFormat(
    name="flickrci3d-classification", order=31, read=_import, options=("--images",),
    source="`interaction_contact_classification.json`",
    description="boxes, pairs with their `contact_type` (0/1/2)",
))
register(ExportFormat(
    name="classification", order=1, write=export_classification,
    description="the FlickrCI3D classification file: every pair with its contact class",
    writes="`OUT/interaction_contact_classification.json`",
))
