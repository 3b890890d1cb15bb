"""``contactlab import``, ``export``, ``status``, ``check`` and ``backup``: projects on the command line."""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path
from typing import Callable

from contactlab.cli.model_files import add_trust_option, trust_model_files
from contactlab.cli.common import PROJECT_HELP, open_project, project_location
from contactlab.errors import ContactLabError
from contactlab.io.formats.meshes import MESH_FORMATS
from contactlab.io.formats.registry import export_formats, import_formats
from contactlab.io.store import DB_NAME
from contactlab.io.store.postgres import is_url

MAX_LISTED = 10


def _format_list(formats: dict, what: str) -> str:
    """The epilog listing each format of the registry with what SOURCE is (import) or what it writes."""
    return "formats:\n" + "\n".join(f"  {name:<26} {getattr(f, what)}" for name, f in formats.items())


def register(subparsers: argparse._SubParsersAction) -> None:
    imports, exports = import_formats(), export_formats()
    imp = subparsers.add_parser("import", help="import images, keypoints or contact annotations into a project",
                                epilog=_format_list(imports, "source"),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    imp.add_argument("project", metavar="PROJECT", help=PROJECT_HELP + " (created when it does not exist)")
    imp.add_argument("source", metavar="SOURCE", help="file or folder to import")
    imp.add_argument("--format", required=True, choices=list(imports), help="format of SOURCE (listed below)")
    imp.add_argument("--images", metavar="DIR", help="folder of the images (keypoint and annotation formats)")
    imp.add_argument("--copy-images", action="store_true", help="copy the images into PROJECT/images/")
    imp.add_argument("--body-model", default="anny", help="body model of a new project (default anny)")
    imp.set_defaults(func=run_import)

    exp = subparsers.add_parser("export", help="write a project's annotations, fits and meshes",
                                epilog=_format_list(exports, "description"),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    exp.add_argument("project", metavar="PROJECT", help=PROJECT_HELP)
    exp.add_argument("out", metavar="OUT", help="output folder")
    exp.add_argument("--format", required=True, metavar="F[,F...]",
                     help=f"one or more of {', '.join(exports)}, comma-separated (listed below)")
    exp.add_argument("--mesh-format", default="ply", choices=MESH_FORMATS, help="file type of meshes (default ply)")
    exp.add_argument("--model-path", help="folder of the SMPL-X model files (for smplx fits)")
    exp.add_argument("--link-videos", action="store_true",
                     help="chi3d: symbolic links to the imported videos instead of copies")
    add_trust_option(exp)
    exp.set_defaults(func=run_export)

    status = subparsers.add_parser("status", help="count a project's items by status")
    status.add_argument("project", metavar="PROJECT", help=PROJECT_HELP)
    status.set_defaults(func=run_status)

    check = subparsers.add_parser("check", help="check a project's database in full (pages, links, every value)")
    check.add_argument("project", metavar="PROJECT", help=PROJECT_HELP)
    check.set_defaults(func=run_check)

    backup = subparsers.add_parser("backup", help="copy a project's database with SQLite's online backup "
                                                  "(safe while the app is open)")
    backup.add_argument("project", metavar="PROJECT", help="project folder")
    backup.add_argument("out", metavar="OUT", help="the backup file to write (must not exist)")
    backup.set_defaults(func=run_backup)


class _Bars:
    """tqdm progress bars on stderr, made on demand by the store and exporters, closed at the end."""

    def __init__(self) -> None:
        self.bars: list = []

    def __call__(self, label: str, total: int) -> Callable[[int], None]:
        from tqdm import tqdm

        bar = tqdm(total=total, desc=label, unit="item", file=sys.stderr, leave=False, disable=None)  # off unless a TTY
        self.bars.append(bar)
        return bar.update

    def close(self) -> None:
        for bar in self.bars:
            bar.close()


def run_import(args: argparse.Namespace) -> int:
    from contactlab.annotate.signature import topology_size
    from contactlab.io.importer import copy_images, read_source, still_missing
    from contactlab.io.store import Project

    bars = _Bars()
    location = project_location(args.project)
    if Project.exists(location):
        project, made = open_project(location), None
        batch = _closing_on_error(project, lambda: read_source(project, args.source, args.format, args.images))
    else:  # validate first: a bad source never leaves a new project behind
        if topology_size(args.body_model) is None:
            raise ContactLabError(f"unknown body model {args.body_model!r}", field="--body-model")
        batch = read_source(None, args.source, args.format, args.images, body_model=args.body_model)
        made = [] if is_url(location) else _missing_parents(Path(location))
        project = open_project(location, create=True, body_model=args.body_model)
        if project.history():  # another process created it meanwhile: it is not ours to remove
            made = None
    copied: list[Path] = []
    try:
        if args.copy_images and project.is_server:
            raise ContactLabError("--copy-images needs a project folder; a server project keeps the absolute "
                                  "paths of the images (put them where every annotator sees the same path)",
                                  field="--copy-images")
        if args.copy_images:
            copy_images(project, batch, bars("copy images", len(batch.items)), created=copied)
        stats = project.import_batch(batch, bars("import", len(batch.items)))
        missing = still_missing(project, batch)
    except BaseException:
        bars.close()
        _roll_back(project, copied, made)
        raise
    bars.close()
    project.close()
    print(f"imported {args.source} ({args.format}) into {args.project}: {stats['items']} new items, "
          f"{stats['persons']} persons, {stats['pairs']} pairs")
    _report_missing(missing)
    return 0


def _closing_on_error(project, read: Callable):
    try:
        return read()
    except BaseException:
        project.close()
        raise


def _missing_parents(folder: Path) -> list[Path]:
    """``folder`` and its parents that do not exist yet (what creating the project will make)."""
    made = []
    for path in (folder, *folder.parents):
        if path.exists():
            break
        made.append(path)
    return made


def _roll_back(project, copied: list[Path], made: list[Path] | None) -> None:
    """Undo what a failed import made: the images it copied, and a project it created, but only if
    nothing else has written there since (no history row, no other process connected)."""
    for path in copied:
        path.unlink(missing_ok=True)
    if not project.is_server:
        with contextlib.suppress(OSError):
            (project.folder / "images").rmdir()  # only when empty
    if made is None:
        project.close()
        return
    try:
        untouched = not project.history()
    except ContactLabError:
        untouched = False
    project.close()
    if not untouched:
        return
    if project.is_server:
        remove_new_project(project.location)
        return
    if not (project.folder / f"{DB_NAME}-wal").exists():  # SQLite removes it when the last connection closes
        remove_new_project(str(project.folder))
        for path in made:
            with contextlib.suppress(OSError):
                path.rmdir()  # only when empty: it was made for this project


def remove_new_project(location: str) -> None:
    """Undo the creation of a project (only the files or tables it made): a failed first import or migrate."""
    if is_url(location):
        from contactlab.io.store.postgres import drop_project

        drop_project(location)
        return
    for name in (DB_NAME, f"{DB_NAME}-wal", f"{DB_NAME}-shm"):
        (Path(location) / name).unlink(missing_ok=True)


def _report_missing(missing: list[str]) -> None:
    if not missing:
        return
    listed = ", ".join(missing[:MAX_LISTED]) + (" ..." if len(missing) > MAX_LISTED else "")
    print(f"warning: {len(missing)} image(s) missing: {listed}", file=sys.stderr)


def run_export(args: argparse.Namespace) -> int:
    from contactlab.io.export import export_project, parse_formats

    formats = parse_formats(args.format)
    trust_model_files(args)
    bars = _Bars()
    with open_project(args.project) as project:
        written = export_project(project, args.out, formats, progress=bars,
                                 mesh_format=args.mesh_format, model_path=args.model_path,
                                 videos="link" if args.link_videos else "copy")
    bars.close()
    print(f"exported {', '.join(formats)} of {args.project} to {args.out}: {len(written)} file(s)")
    return 0


def run_status(args: argparse.Namespace) -> int:
    from contactlab.annotate.review import review_state

    with open_project(args.project) as project:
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


def run_check(args: argparse.Namespace) -> int:
    import time

    from contactlab.io.store import Project

    start = time.perf_counter()
    with Project.open(project_location(args.project), check=False) as project:
        problems = project.check()
        if problems:
            listed = "; ".join(problems[:MAX_LISTED]) + (" ..." if len(problems) > MAX_LISTED else "")
            raise ContactLabError(f"the project database is damaged: {listed}. Restore a backup "
                                  "(`contactlab backup` makes one)", file=project.location)
        counts = project.counts()
        missing = len(project.missing_images())
    print(f"{args.project}: ok ({counts['items']} items, {counts['pairs']} pairs, {counts['fits']} fits; "
          f"{missing} without image file; checked in {time.perf_counter() - start:.2f} s)")
    return 0


def run_backup(args: argparse.Namespace) -> int:
    with open_project(args.project) as project:
        project.backup(args.out)
    size = Path(args.out).stat().st_size
    print(f"backed up {args.project} to {args.out} ({size / 1e6:.1f} MB, checked); to restore it, copy it to "
          f"PROJECT/{DB_NAME} while no one has the project open")
    return 0
