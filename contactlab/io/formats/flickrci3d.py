"""FlickrCI3D signature and classification files (``formats.md``), read and written losslessly.

A signature file maps an image name to ``bbxes`` (one box per person),
``license`` and ``ci_sign`` (the pairs in contact). Each pair holds one
block per body-model topology with ``face_id``, ``vertex_id`` and
``region_id`` lists of ``[on person a, on person b]``.

On import, the block of the project's topology becomes facet-level
correspondences (-1 meaning "unknown"); when the file has no such block the
regions of another block (``smplx`` first, then ``ghum``) become
region-level correspondences. Every block is kept in the pair's ``extra``
(``blocks``, in file order) together with unknown keys (``keys``), and the
item keeps ``license`` and its unknown keys, so that export writes them back
unchanged; the project's own block is always written from its current
correspondences.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

from contactlab.annotate.signature import NUM_REGIONS, Correspondence, PairAnnotation, topology_size
from contactlab.atomic import write_json_entries_atomic
from contactlab.io.formats.common import Checker, file_in, find_named_image, image_size
from contactlab.io.formats.jsonfile import iter_json_object
from contactlab.io.formats.registry import ExportFormat, ExportOptions, ImportFormat, ImportRequest, Progress, register
from contactlab.io.store import ImportBatch, ItemIn, Pair, PairIn, PersonIn, Snapshot
from contactlab.io.store.records import EncodedJSON

BLOCK_LISTS = ("face_id", "vertex_id", "region_id")
REGION_SOURCES = ("smplx", "ghum")  # preferred blocks for region-level import into another topology
SIGNATURE_FILE = "interaction_contact_signature.json"
CLASSIFICATION_FILE = "interaction_contact_classification.json"
ITEM_KEYS = ("bbxes", "license", "ci_sign", "ci_classif")
PairReader = Callable[[Checker, str, Any, int, int, str], PairIn]


def read_signatures(path: str | os.PathLike, body_model: str, images: str | os.PathLike | None = None) -> ImportBatch:
    """Validate a signature file into an import for a project of ``body_model``.

    Images are looked up in ``images`` (default: ``images/`` beside the file);
    the missing ones are listed in ``ImportBatch.missing_images``.
    """
    return read_file(Path(path), body_model, images, "ci_sign", "flickrci3d", _read_signature_pair)


def read_file(path: Path, body_model: str, images: str | os.PathLike | None, list_key: str, fmt: str,
              read_pair: PairReader) -> ImportBatch:
    """A FlickrCI3D file whose items list their pairs under ``list_key``, each read by ``read_pair``."""
    check = Checker(path)
    image_dir = Path(images) if images else path.parent / "images"
    batch = ImportBatch(source=str(path), format=fmt)
    for name, entry in iter_json_object(path):  # one image at a time: the file is never in memory whole
        check.name(name, name)
        item = _read_item(check, name, entry, list_key, body_model, read_pair)
        image = find_named_image(check, image_dir, name, name, None)
        if image is None:
            batch.missing_images.append(name)
            item.image = os.path.abspath(image_dir / f"{name}.png")
        else:
            item.image = os.path.abspath(image)
            item.width, item.height = image_size(image)
        batch.items.append(item)
    return batch


def _read_item(check: Checker, name: str, entry: Any, list_key: str, body_model: str,
               read_pair: PairReader) -> ItemIn:
    entry = check.obj(entry, name)
    if "bbxes" not in entry:
        check.fail("missing field", name, "bbxes")
    boxes = check.list(entry["bbxes"], name, "bbxes")
    persons = [PersonIn(idx=k, box=check.box(box, name, f"bbxes[{k}]"), source="flickrci3d")
               for k, box in enumerate(boxes)]
    extra: dict[str, Any] = {}
    if "license" in entry:
        extra["license"] = check.obj(entry["license"], name, "license")
    unknown = {k: v for k, v in entry.items() if k not in ITEM_KEYS}
    if unknown:
        extra["keys"] = unknown
    if list_key not in entry:
        check.fail("missing field", name, list_key)
    pairs: list[PairIn] = []
    listed: dict[frozenset, int] = {}
    for k, pair in enumerate(check.list(entry[list_key], name, list_key)):
        where = f"{name} {list_key}[{k}]"
        pairs.append(read_pair(check, where, pair, k, len(boxes), body_model))
        persons_of = frozenset((pairs[-1].annotation.person_a, pairs[-1].annotation.person_b))
        if persons_of in listed:
            check.fail(f"persons {sorted(persons_of)} are already a pair in {list_key}[{listed[persons_of]}]; "
                       "list each pair once", where, "person_ids")
        listed[persons_of] = k
    status = "annotated" if list_key == "ci_sign" and pairs else None
    return ItemIn(name=name, status=status, extra=extra, persons=persons, pairs=pairs)


def person_ids(check: Checker, where: str, pair: dict, num_persons: int) -> tuple[int, int]:
    if "person_ids" not in pair:
        check.fail("missing field", where, "person_ids")
    ids = check.list(pair["person_ids"], where, "person_ids", 2)
    a, b = (check.int(v, where, "person_ids", 0, num_persons - 1) for v in ids)
    if a == b:
        check.fail(f"the two person ids are both {a}", where, "person_ids")
    return a, b


def _read_signature_pair(check: Checker, where: str, pair: Any, index: int, num_persons: int,
                         body_model: str) -> PairIn:
    pair = check.obj(pair, where)
    a, b = person_ids(check, where, pair, num_persons)
    blocks: dict[str, dict] = {}
    keys: dict[str, Any] = {}
    for key, value in pair.items():
        if key == "person_ids":
            continue
        if isinstance(value, dict) and any(name in value for name in BLOCK_LISTS):
            blocks[key] = check_block(check, where, key, value)
        else:
            keys[key] = value
    correspondences = _correspondences(check, where, blocks, body_model)
    extra: dict[str, Any] = {"blocks": {k: v for k, v in blocks.items() if k != body_model},
                             "block_order": list(blocks)}
    if keys:
        extra["keys"] = keys
    annotation = PairAnnotation(a, b, contact_class=2, correspondences=correspondences)
    return PairIn(annotation, ord=index, extra=EncodedJSON(extra), fields=("contact_class", "correspondences"))


def check_block(check: Checker, where: str, topology: str, block: dict) -> dict:
    """Types, equal lengths, regions in 0..74, facets and vertices in range of known topologies."""
    size = topology_size(topology)
    lengths = set()
    for name in BLOCK_LISTS:
        field = f"{topology}.{name}"
        if name not in block:
            check.fail("missing field", where, field)
        rows = check.list(block[name], where, field)
        lengths.add(len(rows))
        high = {"region_id": NUM_REGIONS - 1, "face_id": size and size[0] - 1, "vertex_id": size and size[1] - 1}[name]
        low = 0 if name == "region_id" else -1
        if not _rows_fit(rows, low, high):
            for k, row in enumerate(rows):  # the slow way, to name the faulty element
                for value in check.list(row, where, f"{field}[{k}]", 2):
                    check.int(value, where, f"{field}[{k}]", low, high)
    if len(lengths) > 1:
        check.fail(f"face_id, vertex_id and region_id have different lengths {sorted(lengths)}", where, topology)
    return block


def _rows_fit(rows: list, low: int, high: int | None) -> bool:
    """True when ``rows`` is a list of integer pairs within [low, high] (fast check)."""
    if not rows:
        return True
    if not all(type(row) is list and len(row) == 2 and type(row[0]) is int and type(row[1]) is int for row in rows):
        return False
    flat = [value for row in rows for value in row]
    return min(flat) >= low and (high is None or max(flat) <= high)


def _correspondences(check: Checker, where: str, blocks: dict[str, dict], body_model: str) -> tuple:
    if body_model in blocks:
        return _block_correspondences(blocks[body_model], facets=True)
    for name in REGION_SOURCES + tuple(blocks):
        if name in blocks:
            return _block_correspondences(blocks[name], facets=False)
    return ()


def _block_correspondences(block: dict, *, facets: bool) -> tuple[Correspondence, ...]:
    def known(value: int) -> int | None:
        return None if value == -1 else value

    out = []
    for k, (ra, rb) in enumerate(block["region_id"]):
        if facets:
            (fa, fb), (va, vb) = block["face_id"][k], block["vertex_id"][k]
            out.append(Correspondence(ra, rb, known(fa), known(fb), known(va), known(vb)))
        else:
            out.append(_region_level(ra, rb))
    return tuple(out)


@functools.lru_cache(maxsize=None)
def _region_level(region_a: int, region_b: int) -> Correspondence:
    """One immutable object per region pair (a big import holds millions of them)."""
    return Correspondence(region_a, region_b)


# ---------------------------------------------------------------- export


def signature_json(snapshot: Snapshot, progress: Any = None) -> dict[str, Any]:
    """The whole file's content as one dict (:func:`signature_entries` streams it)."""
    return dict(signature_entries(snapshot, progress))


def signature_entries(snapshot: Snapshot, progress: Any = None) -> Iterator[tuple[str, dict]]:
    """The ``interaction_contact_signature.json`` entries, one image at a time: pairs of class 2, with every block."""
    for item in snapshot.items:
        pairs = [p for p in snapshot.pairs.get(item.id, []) if p.annotation.contact_class == 2]
        if progress:
            progress(1)
        if not pairs:
            continue
        entry = item_head(snapshot, item)
        entry["ci_sign"] = [_signature_entry(pair, snapshot.body_model) for pair in pairs]
        entry.update(item.extra.get("keys", {}))
        yield item.name, entry


def item_head(snapshot: Snapshot, item: Any) -> dict[str, Any]:
    persons = snapshot.persons.get(item.id, [])
    boxes: list[Any] = [None] * (max((p.idx for p in persons), default=-1) + 1)
    for person in persons:
        boxes[person.idx] = person.box
    head: dict[str, Any] = {"bbxes": boxes}
    if "license" in item.extra:
        head["license"] = item.extra["license"]
    return head


def _signature_entry(pair: Pair, body_model: str) -> dict[str, Any]:
    annotation = pair.annotation
    kept = pair.extra.get("blocks", {})
    order = list(pair.extra.get("block_order", kept))
    if body_model not in order:
        order.append(body_model)
    entry: dict[str, Any] = {"person_ids": [annotation.person_a, annotation.person_b]}
    for name in order:
        entry[name] = project_block(annotation.correspondences) if name == body_model else kept[name]
    entry.update(pair.extra.get("keys", {}))
    return entry


def project_block(correspondences: Iterable[Correspondence]) -> dict[str, list]:
    """A topology block from correspondences; unknown facets and vertices are -1."""

    def known(value: int | None) -> int:
        return -1 if value is None else value

    block: dict[str, list] = {"face_id": [], "vertex_id": [], "region_id": []}
    for c in correspondences:
        block["face_id"].append([known(c.face_a), known(c.face_b)])
        block["vertex_id"].append([known(c.vertex_a), known(c.vertex_b)])
        block["region_id"].append([c.region_a, c.region_b])
    return block


def _import(request: ImportRequest) -> ImportBatch:
    return read_signatures(file_in(request.source, SIGNATURE_FILE), request.body_model, request.images)


def export_signatures(snapshot: Snapshot, out: Path, progress: Progress, options: ExportOptions) -> list[Path]:
    path = out / SIGNATURE_FILE
    write_json_entries_atomic(path, signature_entries(snapshot, progress("flickrci3d", len(snapshot.items))))
    return [path]


register(ImportFormat(
    name="flickrci3d", order=30, read=_import, options=("--images",),
    source="`interaction_contact_signature.json` (or its folder)",
    description="boxes, licences, pairs in contact, correspondences",
))
register(ExportFormat(
    name="flickrci3d", order=0, write=export_signatures,
    description="the FlickrCI3D signature file: pairs in contact with every topology block",
    writes="`OUT/interaction_contact_signature.json`",
))
