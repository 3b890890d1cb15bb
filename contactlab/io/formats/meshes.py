"""``meshes``: posed meshes of each pair's current fit, one file per person, in the model's face order."""

from __future__ import annotations

from pathlib import Path

from contactlab.atomic import atomic_path
from contactlab.errors import ContactLabError
from contactlab.io.formats.common import sample_names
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
    written = []
    for _, item, pair, fit in rows:
        model = load_body_model(fit.body_model, model_path=model_path)
        vertices = posed_vertices(model, fit_params(fit, pair)).cpu().numpy()
        folder = out / "meshes" / item.name / f"pair_{pair.annotation.person_a}_{pair.annotation.person_b}"
        for k, person in enumerate((pair.annotation.person_a, pair.annotation.person_b)):
            path = folder / f"person_{person}.{mesh_format}"
            mesh = trimesh.Trimesh(vertices[k], model.faces, process=False)
            with atomic_path(path) as tmp:
                mesh.export(tmp, file_type=mesh_format)
            written.append(path)
        advance(1)
    return written


register(ExportFormat(
    name="meshes", order=5, write=export_meshes, options=("--mesh-format", "--model-path"),
    description="posed meshes of each pair's current fit (ply, obj or glb)",
    writes="`OUT/meshes/<image>/pair_<a>_<b>/person_<id>.ply` (or `.obj`/`.glb`), posed, in the body model's face order",
))
