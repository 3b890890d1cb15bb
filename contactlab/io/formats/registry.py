"""The one list of import and export formats: ``contactlab import``/``export``, the dialogs and docs read it.

Each format is one module of :mod:`contactlab.io.formats` that calls
:func:`register` with an :class:`ImportFormat` or an :class:`ExportFormat`
(name, a one-line description, what SOURCE is or what it writes, the
command-line options it reads, and the function doing the work). Adding a
format is adding such a module: :func:`import_formats` and
:func:`export_formats` import every module of the package once.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
import pkgutil
from pathlib import Path
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:
    from contactlab.io.store import ImportBatch, Snapshot

Progress = Callable[[str, int], Callable[[int], None]]  # (label, total) -> advance(n)


@dataclasses.dataclass(frozen=True)
class ImportRequest:
    """What an importer is given: the source, the ``--images`` folder, the project's body model, and
    (for keypoint formats) a function returning (id, box, keypoints) of the persons the project
    has, per image name."""

    source: Path
    images: Path | None
    body_model: str
    existing_persons: Callable[[], dict[str, list[tuple[int, list[float] | None, list | None]]]] = dict


@dataclasses.dataclass(frozen=True)
class ExportOptions:
    """The options of ``contactlab export`` a writer may read."""

    mesh_format: str = "ply"
    model_path: str | None = None
    videos: str = "copy"  # chi3d: "copy" the videos into the export, or "link" them (symbolic links)


@dataclasses.dataclass(frozen=True)
class ImportFormat:
    """An import format: ``read`` validates a source into an import batch (nothing written)."""

    name: str
    description: str
    source: str
    read: Callable[[ImportRequest], "ImportBatch"]
    options: tuple[str, ...] = ()
    order: int = 50


@dataclasses.dataclass(frozen=True)
class ExportFormat:
    """An export format: ``write`` writes its files (atomically each) into OUT and returns them."""

    name: str
    description: str
    writes: str
    write: Callable[["Snapshot", Path, Progress, ExportOptions], list[Path]]
    options: tuple[str, ...] = ()
    order: int = 50


_IMPORTS: dict[str, ImportFormat] = {}
_EXPORTS: dict[str, ExportFormat] = {}
_loaded = False


def register(fmt: ImportFormat | ExportFormat) -> ImportFormat | ExportFormat:
    """Add a format (called once by its module); a second format of the same name is refused."""
    table = _IMPORTS if isinstance(fmt, ImportFormat) else _EXPORTS
    if fmt.name in table and table[fmt.name] is not fmt:
        raise ValueError(f"two {type(fmt).__name__}s named {fmt.name!r}")
    table[fmt.name] = fmt
    return fmt


def _load_all() -> None:
    global _loaded
    if _loaded:
        return
    package = Path(__file__).parent
    for info in pkgutil.iter_modules([os.fspath(package)]):
        importlib.import_module(f"{__package__}.{info.name}")
    _loaded = True


def import_formats() -> dict[str, ImportFormat]:
    """Every import format by name, in the order the command line and the dialog list them."""
    _load_all()
    return dict(sorted(_IMPORTS.items(), key=lambda kv: (kv[1].order, kv[0])))


def export_formats() -> dict[str, ExportFormat]:
    """Every export format by name, in the order the command line and the dialog list them."""
    _load_all()
    return dict(sorted(_EXPORTS.items(), key=lambda kv: (kv[1].order, kv[0])))


def formats_markdown(kind: str) -> str:
    """The ``"import"`` or ``"export"`` table of docs/store.md (a test keeps the docs equal to it)."""
    if kind == "import":
        lines = ["| `--format` | SOURCE | what it adds |", "| --- | --- | --- |"]
        lines += [f"| `{f.name}` | {f.source} | {f.description} |" for f in import_formats().values()]
    else:
        lines = ["| `--format` | writes |", "| --- | --- |"]
        lines += [f"| `{f.name}` | {f.writes} |" for f in export_formats().values()]
    return "\n".join(lines) + "\n"
