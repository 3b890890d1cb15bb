"""Export a project in the formats the field uses; every file is written atomically.

:func:`export_project` writes, into one output folder, any of:

- ``flickrci3d``: ``interaction_contact_signature.json`` (pairs in contact, a
  block per topology: the project's from its correspondences, others kept);
- ``classification``: ``interaction_contact_classification.json``;
- ``contact-maps``: ``contact_maps.npz`` with ``maps`` (N, 75, 75) bool,
  ``samples`` (``<image>_<index>``), ``person_ids`` (N, 2), ``contact_class``
  (pairs whose class is unset are left out, here and in ``classification``);
- ``descriptions``: ``descriptions.jsonl``, each described pair twice (as is,
  and with A and B swapped, the text's roles too);
- ``fits``: ``fits/<image>/pair_<a>_<b>.npz`` (BodyParams of a then b) and
  ``fits/fits.jsonl`` (which fit, accepted, metrics);
- ``meshes``: ``meshes/<image>/pair_<a>_<b>/person_<id>.ply`` (or .obj/.glb),
  posed by the body model, in its face order;
- ``summary``: ``summary.csv``, one row per pair (or per item without pairs).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from contactlab.annotate.signature import NUM_REGIONS, UNSET_CLASS, swap_roles
from contactlab.errors import ContactLabError
from contactlab.io.atomic import atomic_path, write_json_atomic, write_text_atomic
from contactlab.io.formats.common import paused_gc
from contactlab.io.formats.flickrci3d import CLASSIFICATION_FILE, SIGNATURE_FILE, classification_json, signature_json
from contactlab.io.store import Fit, Pair, Project, Snapshot, current_fit

EXPORT_FORMATS = ("flickrci3d", "classification", "contact-maps", "descriptions", "fits", "meshes", "summary")
MESH_FORMATS = ("ply", "obj", "glb")

Progress = Callable[[str, int], Callable[[int], None]]  # (label, total) -> advance(n)


def parse_formats(text: str) -> list[str]:
    """``"flickrci3d,summary"`` to a list, refusing unknown names."""
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in EXPORT_FORMATS]
    if unknown or not names:
        raise ContactLabError(f"unknown export format {', '.join(unknown) or text!r}; "
                              f"choose from {', '.join(EXPORT_FORMATS)}", field="--format")
    return names


def export_project(project: Project, out: str | Path, formats: Iterable[str], *, progress: Progress | None = None,
                   mesh_format: str = "ply", model_path: str | None = None) -> list[Path]:
    """Write the chosen ``formats`` of ``project`` into ``out``; returns the files written."""
    out = Path(out)
    snapshot = project.snapshot()
    progress = progress or (lambda label, total: (lambda n: None))
    written: list[Path] = []
    with paused_gc():
        for name in formats:
            written += _export_one(snapshot, out, name, progress, mesh_format, model_path)
    return written


def _export_one(snapshot: Snapshot, out: Path, name: str, progress: Progress, mesh_format: str,
                model_path: str | None) -> list[Path]:
    writer = _WRITERS.get(name)
    if writer is None:
        raise ContactLabError(f"unknown export format {name!r}", field="--format")
    if name == "meshes":
        return export_meshes(snapshot, out, progress, mesh_format=mesh_format, model_path=model_path)
    return writer(snapshot, out, progress)


def sample_names(snapshot: Snapshot) -> Iterable[tuple[str, Any, Pair]]:
    """(``<image>_<index>``, item, pair) for every pair, index counting the image's pairs."""
    for item in snapshot.items:
        for index, pair in enumerate(snapshot.pairs.get(item.id, [])):
            yield f"{item.name}_{index}", item, pair


def export_signatures(snapshot: Snapshot, out: Path, progress: Progress) -> list[Path]:
    path = out / SIGNATURE_FILE
    write_json_atomic(path, signature_json(snapshot, progress("flickrci3d", len(snapshot.items))))
    return [path]


def export_classification(snapshot: Snapshot, out: Path, progress: Progress) -> list[Path]:
    path = out / CLASSIFICATION_FILE
    write_json_atomic(path, classification_json(snapshot, progress("classification", len(snapshot.items))))
    return [path]


def export_contact_maps(snapshot: Snapshot, out: Path, progress: Progress) -> list[Path]:
    rows = [row for row in sample_names(snapshot) if row[2].annotation.contact_class != UNSET_CLASS]
    advance = progress("contact-maps", len(rows))
    maps = np.zeros((len(rows), NUM_REGIONS, NUM_REGIONS), dtype=bool)
    for k, (_, _, pair) in enumerate(rows):
        maps[k] = pair.annotation.contact_map()
        advance(1)
    path = out / "contact_maps.npz"
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(
                fh,
                maps=maps,
                samples=np.array([name for name, _, _ in rows], dtype=str),
                person_ids=np.array([[p.annotation.person_a, p.annotation.person_b] for _, _, p in rows],
                                    dtype=np.int64).reshape(-1, 2),
                contact_class=np.array([p.annotation.contact_class for _, _, p in rows], dtype=np.int64),
                body_model=np.array(snapshot.body_model),
            )
    return [path]


def export_descriptions(snapshot: Snapshot, out: Path, progress: Progress) -> list[Path]:
    rows = list(sample_names(snapshot))
    advance = progress("descriptions", len(rows))
    lines = []
    for name, item, pair in rows:
        advance(1)
        a = pair.annotation
        if not a.description:
            continue
        base = {"sample": name, "image": item.name, "contact_class": a.contact_class}
        lines.append({**base, "person_ids": [a.person_a, a.person_b], "description": a.description, "swapped": False})
        lines.append({**base, "person_ids": [a.person_b, a.person_a], "description": swap_roles(a.description),
                      "swapped": True})
    path = out / "descriptions.jsonl"
    write_text_atomic(path, "".join(json.dumps(line, ensure_ascii=False) + "\n" for line in lines))
    return [path]


def _fit_params(fit: Fit, pair: Pair):
    from contactlab.body.posing import stored_params

    return stored_params(fit.params, (pair.annotation.person_a, pair.annotation.person_b), source=f"fit {fit.id}")


def export_fits(snapshot: Snapshot, out: Path, progress: Progress) -> list[Path]:
    rows = list(sample_names(snapshot))
    advance = progress("fits", len(rows))
    written, index = [], []
    for name, item, pair in rows:
        advance(1)
        fit = current_fit(snapshot.fits.get(pair.id, []))
        if fit is None:
            continue
        a, b = pair.annotation.person_a, pair.annotation.person_b
        path = out / "fits" / item.name / f"pair_{a}_{b}.npz"
        _fit_params(fit, pair).save_npz(path)
        written.append(path)
        index.append({"sample": name, "image": item.name, "person_ids": [a, b], "fit_id": fit.id,
                      "body_model": fit.body_model, "accepted": fit.accepted, "metrics": fit.metrics,
                      "file": str(path.relative_to(out))})
    listing = out / "fits" / "fits.jsonl"
    write_text_atomic(listing, "".join(json.dumps(row) + "\n" for row in index))
    return written + [listing]


def export_meshes(snapshot: Snapshot, out: Path, progress: Progress, *, mesh_format: str = "ply",
                  model_path: str | None = None) -> list[Path]:
    """Posed meshes of each pair's chosen fit, one file per person, in the model's face order."""
    if mesh_format not in MESH_FORMATS:
        raise ContactLabError(f"unknown mesh format {mesh_format!r}; choose from {', '.join(MESH_FORMATS)}",
                              field="--mesh-format")
    import trimesh

    from contactlab.body import load_body_model
    from contactlab.body.posing import posed_vertices

    rows = [(name, item, pair, current_fit(snapshot.fits.get(pair.id, [])))
            for name, item, pair in sample_names(snapshot)]
    rows = [row for row in rows if row[3] is not None]
    advance = progress("meshes", len(rows))
    written = []
    for _, item, pair, fit in rows:
        model = load_body_model(fit.body_model, model_path=model_path)
        vertices = posed_vertices(model, _fit_params(fit, pair)).cpu().numpy()
        folder = out / "meshes" / item.name / f"pair_{pair.annotation.person_a}_{pair.annotation.person_b}"
        for k, person in enumerate((pair.annotation.person_a, pair.annotation.person_b)):
            path = folder / f"person_{person}.{mesh_format}"
            mesh = trimesh.Trimesh(vertices[k], model.faces, process=False)
            with atomic_path(path) as tmp:
                mesh.export(tmp, file_type=mesh_format)
            written.append(path)
        advance(1)
    return written


SUMMARY_COLUMNS = ["item", "image", "image_found", "item_status", "persons", "pair", "person_a", "person_b",
                   "contact_class", "correspondences", "facet_level", "review_status", "described", "fit_id",
                   "fit_accepted", "metrics"]


def export_summary(snapshot: Snapshot, out: Path, progress: Progress) -> list[Path]:
    advance = progress("summary", len(snapshot.items))
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(SUMMARY_COLUMNS)
    for item in snapshot.items:
        advance(1)
        found = item.image is not None and (snapshot.folder / item.image).is_file()
        head = [item.name, item.image or "", int(found), item.status, len(snapshot.persons.get(item.id, []))]
        pairs = snapshot.pairs.get(item.id, [])
        if not pairs:
            writer.writerow(head + [""] * (len(SUMMARY_COLUMNS) - len(head)))
        for index, pair in enumerate(pairs):
            a = pair.annotation
            fit = current_fit(snapshot.fits.get(pair.id, []))
            writer.writerow(head + [
                index, a.person_a, a.person_b, a.contact_class, len(a.correspondences),
                sum(c.facet_level for c in a.correspondences), pair.review_status, int(bool(a.description)),
                "" if fit is None else fit.id, "" if fit is None else int(fit.accepted),
                "" if fit is None else json.dumps(fit.metrics, sort_keys=True),
            ])
    path = out / "summary.csv"
    write_text_atomic(path, buffer.getvalue())
    return [path]


_WRITERS = {
    "flickrci3d": export_signatures,
    "classification": export_classification,
    "contact-maps": export_contact_maps,
    "descriptions": export_descriptions,
    "fits": export_fits,
    "meshes": export_meshes,
    "summary": export_summary,
}
