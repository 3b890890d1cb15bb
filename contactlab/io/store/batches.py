"""Merging an import batch into the database: items by name, persons by id, pairs by their persons.

:meth:`Project.import_batch` validates a whole :class:`ImportBatch` and then
calls :func:`merge_item` for each item inside one write transaction. A pair's
imported bodies (:class:`FitIn`, e.g. CHI3D's per-frame reference fits) are
written with it; a re-import replaces the pair's imported fits of the same
kind, source and frame.
"""

from __future__ import annotations

import sqlite3
import time
from pathlib import Path

from contactlab.io.store.records import FitIn, ItemIn, PairIn, PersonIn, decoded, dumps, loads
from contactlab.io.store.rows import PAIR_COLUMNS, read_pairs, store_pair


def merge_item(cur: sqlite3.Cursor, item: ItemIn, stats: dict[str, int], folder: Path, body_model: str = "anny") -> None:
    """Insert ``item`` or merge it into the item of the same name (an image that is there is kept
    when the import's image is not: a re-import never points an item at a missing file)."""
    now = time.time()
    row = cur.execute("SELECT id, extra, image FROM items WHERE name = ?", (item.name,)).fetchone()
    if row is None:
        cur.execute(
            "INSERT INTO items (name, image, width, height, status, extra, created, updated) VALUES (?,?,?,?,?,?,?,?)",
            (item.name, item.image, item.width, item.height, item.status or "todo", dumps(item.extra), now, now),
        )
        item_id = cur.lastrowid
        stats["items"] += 1
    else:
        item_id = row[0]
        image = item.image if _better_image(folder, row[2], item.image) else row[2]
        cur.execute(
            "UPDATE items SET image = COALESCE(?, image), width = COALESCE(?, width), height = COALESCE(?, height),"
            " status = CASE WHEN status = 'todo' THEN COALESCE(?, status) ELSE status END, extra = ?, updated = ?"
            " WHERE id = ?",
            (image, item.width if image == item.image else None, item.height if image == item.image else None,
             item.status, dumps(loads(row[1]) | item.extra), now, item_id),
        )
    for person in item.persons:
        _merge_person(cur, item_id, person)
        stats["persons"] += 1
    for pair in item.pairs:
        pair_id = _merge_pair(cur, item_id, pair)
        stats["pairs"] += 1
        if pair.fits:
            _merge_fits(cur, pair_id, pair.fits, body_model)
            stats["fits"] = stats.get("fits", 0) + len(pair.fits)


def _better_image(folder: Path, old: str | None, new: str | None) -> bool:
    """Take the import's image unless it is missing while the item's current one is on disk."""
    if new is None:
        return False
    if old is None or old == new:
        return True
    return (folder / new).is_file() or not (folder / old).is_file()


def _merge_person(cur: sqlite3.Cursor, item_id: int, person: PersonIn) -> None:
    cur.execute(
        "INSERT INTO persons (item_id, idx, box, keypoints, layout, source, extra) VALUES (?,?,?,?,?,?,?)"
        " ON CONFLICT (item_id, idx) DO UPDATE SET box = COALESCE(excluded.box, persons.box),"
        " keypoints = COALESCE(excluded.keypoints, persons.keypoints), layout = COALESCE(excluded.layout, persons.layout),"
        " source = COALESCE(excluded.source, persons.source), extra = json_patch(persons.extra, excluded.extra)",
        (item_id, person.idx, dumps(person.box), dumps(person.keypoints), person.layout, person.source,
         dumps(person.extra)),
    )


def _merge_pair(cur: sqlite3.Cursor, item_id: int, pair: PairIn) -> int:
    a = pair.annotation
    row = cur.execute(
        f"SELECT {PAIR_COLUMNS} FROM pairs WHERE item_id = ? AND ((person_a = ? AND person_b = ?)"
        " OR (person_a = ? AND person_b = ?))",
        (item_id, a.person_a, a.person_b, a.person_b, a.person_a),
    ).fetchone()
    if row is None:
        return store_pair(cur, None, item_id, pair.ord, a, pair.extra)
    existing = read_pairs(cur, None, pair_id=row[0])[0]
    old = existing.annotation
    if (old.person_a, old.person_b) != (a.person_a, a.person_b) and "correspondences" not in pair.fields:
        a = a.swapped()
    merged = old.replace(**{name: getattr(a, name) for name in pair.fields})
    if "correspondences" in pair.fields:
        merged = merged.replace(person_a=a.person_a, person_b=a.person_b)
    return store_pair(cur, existing.id, item_id, existing.ord, merged, existing.extra | decoded(pair.extra),
                      existing.review_status)


def _fit_key(kind: str, metrics: dict) -> tuple:
    return kind, metrics.get("source"), metrics.get("frame")


def _merge_fits(cur: sqlite3.Cursor, pair_id: int, fits: list[FitIn], body_model: str) -> None:
    """Add the pair's imported fits, replacing those a previous import of the same source left for the
    same frames (the fitter's own fits are never touched)."""
    now = time.time()
    wanted = {_fit_key(f.kind, f.metrics) for f in fits}
    rows = cur.execute("SELECT id, kind, metrics FROM fits WHERE pair_id = ? AND kind = 'reference'", (pair_id,))
    stale = [fit_id for fit_id, kind, metrics in rows.fetchall()
             if _fit_key(kind, loads(metrics)) in wanted and loads(metrics).get("source") is not None]
    cur.executemany("DELETE FROM fits WHERE id = ?", [(fit_id,) for fit_id in stale])
    cur.executemany(
        "INSERT INTO fits (pair_id, kind, body_model, params, metrics, accepted, created, updated)"
        " VALUES (?,?,?,?,?,?,?,?)",
        [(pair_id, f.kind, f.body_model or body_model, dumps(f.params), dumps(f.metrics), 0, now, now) for f in fits])
