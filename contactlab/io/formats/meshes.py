"""``meshes``: posed meshes of each pair's current fit, one file per person, in the model's face order."""

from __future__ import annotations

import json
from pathlib import Path

from contactlab.atomic import atomic_path, write_text_atomic
from contactlab.errors import ContactLabError
from contactlab.io.formats.common import inside, sample_names, unique_file_names
from contactlab.io.formats.fits import fit_params
from contactlab.io.formats.registry import ExportFormat, ExportOptions, Progress, register
from contactlab.io.store import Snapshot, current_fit

MESH_FORMATS = ("ply", "obj", "glb")


def export_meshes(snapshot: Snapshot, out: Path, progress: Progress, options: ExportOptions) -> list[Path]:
    """Posed meshes of each pair's current fit, one file per person, in the model's face order."""
    mesh_format, model_path = options.mesh_format, options.model_path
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
    written, index = [], []
    folders = unique_file_names(item.name for item in snapshot.items)
    for name, item, pair, fit in rows:
        model = load_body_model(fit.body_model, model_path=model_path)
        vertices = posed_vertices(model, fit_params(fit, pair)).cpu().numpy()
        persons = (pair.annotation.person_a, pair.annotation.person_b)
        folder = out / "meshes" / folders[item.name] / f"pair_{persons[0]}_{persons[1]}"
        files = []
        for k, person in enumerate(persons):
            path = inside(out, folder / f"person_{person}.{mesh_format}")
            mesh = trimesh.Trimesh(vertices[k], model.faces, process=False)
            with atomic_path(path) as tmp:
                mesh.export(tmp, file_type=mesh_format)
            written.append(path)
            files.append(str(path.relative_to(out)))
        index.append({"sample": name, "image": item.name, "person_ids": list(persons), "fit_id": fit.id,
                      "files": files})
        advance(1)
    listing = out / "meshes" / "meshes.jsonl"
    write_text_atomic(listing, "".join(json.dumps(row) + "\n" for row in index))
    return written + [listing]


register(ExportFormat(
    name="meshes", order=5, write=export_meshes, options=("--mesh-format", "--model-path"),
    description="posed meshes of each pair's current fit (ply, obj or glb)",
    writes="`OUT/meshes/<image>/pair_<a>_<b>/person_<id>.ply` (or `.obj`/`.glb`), posed, in the body model's face order, and `OUT/meshes/meshes.jsonl` (the image's name as imported, and the `files` written)",
))
