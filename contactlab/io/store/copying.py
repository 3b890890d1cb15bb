"""Copying a whole project between back ends (``contactlab migrate SRC DST``), every row with its id.

:func:`copy_project` writes every table of an open project (meta, items,
persons, pairs, correspondences, fits and their measures, reviews and the whole history) into
a new project at a folder or a ``postgresql://`` URL (assignments and
annotators' versions too), in one write
transaction: the copy is complete or absent. Ids are kept, so history rows
still name their entities and undo works in the copy.

Images are the one thing rewritten: a path relative to a source folder is
made absolute (a server project has no folder), then relative to the
target folder when the target is one. :func:`table_rows` reads a project
the way the round-trip test compares two of them.
"""

from __future__ import annotations

import os
from typing import Any

from contactlab.errors import ContactLabError
from contactlab.io.store.project import Project
from contactlab.io.store.records import loads

# Foreign keys point up this list.
TABLES = ("meta", "items", "persons", "pairs", "correspondences", "fits", "fit_measures", "reviews", "assignments",
          "pair_versions", "history")
ORDER = {"meta": "key", "correspondences": "pair_id, ord", "assignments": "item_id, annotator",
         "fit_measures": "fit_id, role"}
JSON_COLUMNS = {
    "items": ("extra",), "persons": ("box", "keypoints", "extra"), "pairs": ("extra",),
    "fits": ("params", "metrics"), "fit_measures": ("measures",), "history": ("before", "after"), "pair_versions": ("annotation",),
}


def _columns(project: Project, table: str) -> list[str]:
    return project._db.columns(table)


def _rows(cur: Any, table: str, columns: list[str]) -> list[tuple]:
    return cur.execute(f"SELECT {', '.join(columns)} FROM {table} ORDER BY {ORDER.get(table, 'id')}").fetchall()


def _rebased_image(source: Project, target: Project, image: str | None) -> str | None:
    if image is None or os.path.isabs(image) or source.is_server:
        return image
    return target.relative_path(os.path.normpath(source.folder / image))


def copy_project(source: Project, target: Project, progress: Any = None) -> dict[str, int]:
    """Copy ``source`` into ``target``, a project just made (:meth:`Project.create`); returns the rows per table.

    One write transaction on ``target``: on any error it is left as created (empty).
    """
    if target.counts()["items"] or len(target.history()):
        raise ContactLabError("the target project is not empty", file=target.location)
    if target.body_model != source.body_model:
        raise ContactLabError(f"the target uses {target.body_model}, the source {source.body_model}",
                              file=target.location)
    counts: dict[str, int] = {}
    with source._tx(write=False) as src, target._tx(write=True) as dst:
        dst.execute("DELETE FROM meta")
        for table in TABLES:
            columns = _columns(source, table)
            if columns != _columns(target, table):
                raise ContactLabError(f"the {table} tables of the two projects differ", entry=table)
            rows = _rows(src, table, columns)
            if table == "items":
                image = columns.index("image")
                rows = [row[:image] + (_rebased_image(source, target, row[image]),) + row[image + 1:]
                        for row in rows]
            marks = ", ".join("?" for _ in columns)
            dst.executemany(f"INSERT INTO {table} ({', '.join(columns)}) VALUES ({marks})", rows)
            counts[table] = len(rows)
            if progress:
                progress(1)
        target._db.reset_ids(dst)
    return counts


def table_rows(project: Project) -> dict[str, list[tuple]]:
    """Every row of every table, JSON parsed and images resolved to absolute paths: two equal projects give equal values."""
    result: dict[str, list[tuple]] = {}
    with project._tx(write=False) as cur:
        for table in TABLES:
            columns = _columns(project, table)
            parsed = {columns.index(name) for name in JSON_COLUMNS.get(table, ())}
            rows = []
            for row in _rows(cur, table, columns):
                values = [loads(v) if k in parsed else v for k, v in enumerate(row)]
                if table == "items" and values[columns.index("image")] is not None:
                    k = columns.index("image")
                    values[k] = os.path.normpath(project.folder / values[k])
                rows.append(tuple(values))
            result[table] = rows
    return result
