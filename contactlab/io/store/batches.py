"""Merging an import batch into the database: items by name, persons by id, pairs by their persons.

:meth:`Project.import_batch` validates a whole :class:`ImportBatch` and then
calls :func:`merge_item` for each item inside one write transaction.
"""

from __future__ import annotations

import sqlite3
import time

from contactlab.io.store.records import ItemIn, PairIn, PersonIn, dumps, loads
from contactlab.io.store.rows import PAIR_COLUMNS, read_pairs, store_pair


def merge_item(cur: sqlite3.Cursor, item: ItemIn, stats: dict[str, int]) -> None:
    now = time.time()
    row = cur.execute("SELECT id, extra FROM items WHERE name = ?", (item.name,)).fetchone()
    if row is None:
        cur.execute(
            "INSERT INTO items (name, image, width, height, status, extra, created, updated) VALUES (?,?,?,?,?,?,?,?)",
            (item.name, item.image, item.width, item.height, item.status or "todo", dumps(item.extra), now, now),
        )
        item_id = cur.lastrowid
        stats["items"] += 1
    else:
        item_id = row[0]
        cur.execute(
            "UPDATE items SET image = COALESCE(?, image), width = COALESCE(?, width), height = COALESCE(?, height),"
            " status = CASE WHEN status = 'todo' THEN COALESCE(?, status) ELSE status END, extra = ?, updated = ?"
            " WHERE id = ?",
            (item.image, item.width, item.height, item.status, dumps(loads(row[1]) | item.extra), now, item_id),
        )
    for person in item.persons:
        _merge_person(cur, item_id, person)
        stats["persons"] += 1
    for pair in item.pairs:
        _merge_pair(cur, item_id, pair)
        stats["pairs"] += 1


def _merge_person(cur: sqlite3.Cursor, item_id: int, person: PersonIn) -> None:
    cur.execute(
        "INSERT INTO persons (item_id, idx, box, keypoints, layout, source, extra) VALUES (?,?,?,?,?,?,?)"
        " ON CONFLICT (item_id, idx) DO UPDATE SET box = COALESCE(excluded.box, box),"
        " keypoints = COALESCE(excluded.keypoints, keypoints), layout = COALESCE(excluded.layout, layout),"
        " source = COALESCE(excluded.source, source), extra = json_patch(extra, excluded.extra)",
        (item_id, person.idx, dumps(person.box), dumps(person.keypoints), person.layout, person.source,
         dumps(person.extra)),
    )


def _merge_pair(cur: sqlite3.Cursor, item_id: int, pair: PairIn) -> None:
    a = pair.annotation
    row = cur.execute(
        f"SELECT {PAIR_COLUMNS} FROM pairs WHERE item_id = ? AND ((person_a = ? AND person_b = ?)"
        " OR (person_a = ? AND person_b = ?))",
        (item_id, a.person_a, a.person_b, a.person_b, a.person_a),
    ).fetchone()
    if row is None:
        store_pair(cur, None, item_id, pair.ord, a, pair.extra)
        return
    existing = read_pairs(cur, None, pair_id=row[0])[0]
    old = existing.annotation
    if (old.person_a, old.person_b) != (a.person_a, a.person_b) and "correspondences" not in pair.fields:
        a = a.swapped()
    merged = old.replace(**{name: getattr(a, name) for name in pair.fields})
    if "correspondences" in pair.fields:
        merged = merged.replace(person_a=a.person_a, person_b=a.person_b)
    store_pair(cur, existing.id, item_id, existing.ord, merged, existing.extra | pair.extra, existing.review_status)
