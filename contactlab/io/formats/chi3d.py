"""CHI3D signature files: ``interaction_contact_signature.json`` of one subject.

Keyed by action name (``Hug 1``); each value has ``fr_id``, ``start_fr``,
``end_fr`` and ``smplx_signature`` with ``region_id`` (and possibly
``face_id`` / ``vertex_id``). Each action becomes an item
``<subject>_<action>`` (the subject is the file's folder name) with persons
0 (the subject who wore markers) and 1 and one pair in contact. Facets are
imported when the project's body model is ``smplx``; the frame numbers and
the signature block are kept in ``extra``.
"""

from __future__ import annotations

import os
from pathlib import Path

from contactlab.annotate.signature import Correspondence, PairAnnotation
from contactlab.io.formats.common import Checker
from contactlab.io.formats.jsonfile import load_json
from contactlab.io.formats.flickrci3d import check_block
from contactlab.io.formats.registry import ImportFormat, ImportRequest, register
from contactlab.io.store import ImportBatch, ItemIn, PairIn, PersonIn

FRAME_KEYS = ("fr_id", "start_fr", "end_fr")


def read_chi3d(source: str | os.PathLike, body_model: str) -> ImportBatch:
    """Validate one subject's signature file (or a folder of subject folders) into an import."""
    source = Path(source)
    files = sorted(source.glob("*/interaction_contact_signature.json")) if source.is_dir() else [source]
    if not files:
        Checker(source).fail("no <subject>/interaction_contact_signature.json in this folder")
    batch = ImportBatch(source=str(source), format="chi3d")
    for path in files:
        batch.items += _read_subject(path, body_model)
    batch.missing_images += [item.name for item in batch.items]
    return batch


def _read_subject(path: Path, body_model: str) -> list[ItemIn]:
    check = Checker(path)
    subject = path.resolve().parent.name
    items = []
    for action, entry in check.obj(load_json(path)).items():
        check.name(f"{subject}_{action}", action)
        entry = check.obj(entry, action)
        frames = {}
        for key in FRAME_KEYS:
            if key not in entry:
                check.fail("missing field", action, key)
            frames[key] = check.int(entry[key], action, key, 0)
        if "smplx_signature" not in entry:
            check.fail("missing field", action, "smplx_signature")
        block = check.obj(entry["smplx_signature"], action, "smplx_signature")
        corrs = _correspondences(check, action, block, facets=body_model == "smplx")
        keep = {k: v for k, v in entry.items() if k not in FRAME_KEYS + ("smplx_signature",)}
        annotation = PairAnnotation(0, 1, contact_class=2, correspondences=corrs)
        extra = {"blocks": {"smplx_signature": block}} if body_model != "smplx" else {}
        items.append(ItemIn(
            name=f"{subject}_{action}", status="annotated",
            extra={"chi3d": {"subject": subject, "action": action, **frames, "keys": keep}},
            persons=[PersonIn(idx=0, source="chi3d"), PersonIn(idx=1, source="chi3d")],
            pairs=[PairIn(annotation, ord=0, extra=extra)],
        ))
    return items


def _correspondences(check: Checker, action: str, block: dict, *, facets: bool) -> tuple[Correspondence, ...]:
    if "region_id" not in block:
        check.fail("missing field", action, "smplx_signature.region_id")
    full = all(key in block for key in ("face_id", "vertex_id"))
    if full:
        check_block(check, action, "smplx", block)
    regions = check.list(block["region_id"], action, "smplx_signature.region_id")
    out = []
    for k, row in enumerate(regions):
        field = f"smplx_signature.region_id[{k}]"
        ra, rb = (check.int(v, action, field, 0, 74) for v in check.list(row, action, field, 2))
        if facets and full:
            (fa, fb), (va, vb) = block["face_id"][k], block["vertex_id"][k]
            out.append(Correspondence(ra, rb, *(None if v == -1 else v for v in (fa, fb, va, vb))))
        else:
            out.append(Correspondence(ra, rb))
    return tuple(out)


def _read(request: ImportRequest) -> ImportBatch:
    return read_chi3d(request.source, request.body_model)


register(ImportFormat(
    name="chi3d", order=40, read=_read,
    source="a subject's `interaction_contact_signature.json`, or a folder of `<subject>/` folders",
    description="one item per action, persons 0 and 1, region pairs, frame numbers",
))
