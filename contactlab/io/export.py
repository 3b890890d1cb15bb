"""Export a project in the formats of the registry; every file is written atomically.

:func:`export_project` writes, into one output folder, any of the export
formats of :mod:`contactlab.io.formats.registry` (``contactlab export
--help`` and docs/store.md list them), reading the project once.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

from contactlab.errors import ContactLabError
from contactlab.io.formats.common import paused_gc
from contactlab.io.formats.registry import ExportOptions, Progress, export_formats
from contactlab.io.store import Project


def parse_formats(text: str) -> list[str]:
    """``"flickrci3d,summary"`` to a list, refusing unknown names."""
    known = export_formats()
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in known]
    if unknown or not names:
        raise ContactLabError(f"unknown export format {', '.join(unknown) or text!r}; "
                              f"choose from {', '.join(known)}", field="--format")
    return names


def export_project(project: Project, out: str | Path, formats: Iterable[str], *, progress: Progress | None = None,
                   mesh_format: str = "ply", model_path: str | None = None, videos: str = "copy") -> list[Path]:
    """Write the chosen ``formats`` of ``project`` into ``out``; returns the files written. ``videos``:
    "copy" or "link" (symbolic links) the videos a format writes back (chi3d)."""
    known = export_formats()
    formats = list(formats)
    for name in formats:
        if name not in known:
            raise ContactLabError(f"unknown export format {name!r}", field="--format")
    out = Path(out)
    options = ExportOptions(mesh_format=mesh_format, model_path=model_path, videos=videos)
    snapshot = project.snapshot()
    progress = progress or (lambda label, total: (lambda n: None))
    written: list[Path] = []
    with paused_gc():
        for name in formats:
            written += known[name].write(snapshot, out, progress, options)
    return written
