"""``contactlab import``, ``contactlab export`` and ``contactlab status``: projects on the command line."""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path
from typing import Callable

from contactlab.errors import ContactLabError
from contactlab.io.formats.meshes import MESH_FORMATS
from contactlab.io.formats.registry import export_formats, import_formats
from contactlab.io.store import DB_NAME

MAX_LISTED = 10


def _format_list(formats: dict, what: str) -> str:
    """The epilog listing each format of the registry with what SOURCE is (import) or what it writes."""
    return "formats:\n" + "\n".join(f"  {name:<26} {getattr(f, what)}" for name, f in formats.items())


def register(subparsers: argparse._SubParsersAction) -> None:
    imports, exports = import_formats(), export_formats()
    imp = subparsers.add_parser("import", help="import images, keypoints or contact annotations into a project",
                                epilog=_format_list(imports, "source"),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    imp.add_argument("project", metavar="PROJECT", help="project folder (created when it does not exist)")
    imp.add_argument("source", metavar="SOURCE", help="file or folder to import")
    imp.add_argument("--format", required=True, choices=list(imports), help="format of SOURCE (listed below)")
    imp.add_argument("--images", metavar="DIR", help="folder of the images (keypoint and annotation formats)")
    imp.add_argument("--copy-images", action="store_true", help="copy the images into PROJECT/images/")
    imp.add_argument("--body-model", default="anny", help="body model of a new project (default anny)")
    imp.set_defaults(func=run_import)

    exp = subparsers.add_parser("export", help="write a project's annotations, fits and meshes",
                                epilog=_format_list(exports, "description"),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    exp.add_argument("project", metavar="PROJECT", help="project folder")
    exp.add_argument("out", metavar="OUT", help="output folder")
    exp.add_argument("--format", required=True, metavar="F[,F...]",
                     help=f"one or more of {', '.join(exports)}, comma-separated (listed below)")
    exp.add_argument("--mesh-format", default="ply", choices=MESH_FORMATS, help="file type of meshes (default ply)")
    exp.add_argument("--model-path", help="folder of the SMPL-X model files (for smplx fits)")
    exp.set_defaults(func=run_export)

    status = subparsers.add_parser("status", help="count a project's items by status")
    status.add_argument("project", metavar="PROJECT", help="project folder")
    status.set_defaults(func=run_status)


class _Bars:
    """tqdm progress bars on stderr, made on demand by the store and exporters, closed at the end."""

    def __init__(self) -> None:
        self.bars: list = []

    def __call__(self, label: str, total: int) -> Callable[[int], None]:
        from tqdm import tqdm

        bar = tqdm(total=total, desc=label, unit="item", file=sys.stderr, leave=False)
        self.bars.append(bar)
        return bar.update

    def close(self) -> None:
        for bar in self.bars:
            bar.close()


def run_import(args: argparse.Namespace) -> int:
    from contactlab.io.importer import copy_images, read_source
    from contactlab.io.store import Project

    bars = _Bars()
    is_new = not (Path(args.project) / DB_NAME).exists()
    project = Project.open_or_create(args.project, body_model=args.body_model)
    try:
        batch = read_source(project, args.source, args.format, args.images)
        if args.copy_images:
            copy_images(project, batch, bars("copy images", len(batch.items)))
        stats = project.import_batch(batch, bars("import", len(batch.items)))
    except ContactLabError:
        project.close()
        if is_new:
            _remove_new_project(Path(args.project))
        raise
    bars.close()
    project.close()
    print(f"imported {args.source} ({args.format}) into {args.project}: {stats['items']} new items, "
          f"{stats['persons']} persons, {stats['pairs']} pairs")
    _report_missing(batch.missing_images)
    return 0


def _remove_new_project(folder: Path) -> None:
    """Undo the creation of a project whose first import failed (only the files it made)."""
    for name in (DB_NAME, f"{DB_NAME}-wal", f"{DB_NAME}-shm"):
        (folder / name).unlink(missing_ok=True)
    with contextlib.suppress(OSError):
        folder.rmdir()  # only when empty: it was made for this project


def _report_missing(missing: list[str]) -> None:
    if not missing:
        return
    listed = ", ".join(missing[:MAX_LISTED]) + (" ..." if len(missing) > MAX_LISTED else "")
    print(f"warning: {len(missing)} image(s) missing: {listed}", file=sys.stderr)


def run_export(args: argparse.Namespace) -> int:
    from contactlab.io.export import export_project, parse_formats
    from contactlab.io.store import Project

    formats = parse_formats(args.format)
    bars = _Bars()
    with Project.open(args.project) as project:
        written = export_project(project, args.out, formats, progress=bars,
                                 mesh_format=args.mesh_format, model_path=args.model_path)
    bars.close()
    print(f"exported {', '.join(formats)} of {args.project} to {args.out}: {len(written)} file(s)")
    return 0


def run_status(args: argparse.Namespace) -> int:
    from contactlab.annotate.review import review_state
    from contactlab.io.store import Project

    with Project.open(args.project) as project:
        counts = project.counts()
        missing = len(project.missing_images())
        review = review_state(project.snapshot())
        print(f"project {args.project}: body model {project.body_model}, schema {project.schema_version}")
    print(f"items: {counts['items']} ({missing} without image file)")
    for status, count in counts["items_by_status"].items():
        print(f"  {status}: {count}")
    print(f"persons: {counts['persons']}")
    print(f"pairs: {counts['pairs']}, correspondences: {counts['correspondences']}, fits: {counts['fits']}")
    for status, count in counts["pairs_by_review"].items():
        print(f"  review {status}: {count}")
    for contact_class, count in counts["pairs_by_class"].items():
        print(f"  contact class {contact_class}: {count}")
    print("review (per pair): " + ", ".join(f"{n} {s}" for s, n in review.pair_counts().items()))
    print("review (items): " + ", ".join(f"{n} {s}" for s, n in review.item_counts().items()))
    return 0
