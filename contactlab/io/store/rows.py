"""Table rows to records and back: the SQL every other store module shares.

Readers take a cursor (inside a transaction the caller opened) and return
:mod:`.records`; :func:`store_pair` writes a pair with its correspondences.
"""

from __future__ import annotations

import sqlite3
import time

from contactlab.annotate.signature import Correspondence, PairAnnotation
from contactlab.errors import ContactLabError
from contactlab.io.store.records import Fit, Item, LazyJSON, Pair, Person, dumps, loads

ITEM_COLUMNS = "id, name, image, width, height, status, extra"
PERSON_COLUMNS = "id, item_id, idx, box, keypoints, layout, source, extra"


def item_record(row: tuple) -> Item:
    return Item(row[0], row[1], row[2], row[3], row[4], row[5], loads(row[6]))


def person_record(row: tuple) -> Person:
    return Person(row[0], row[1], row[2], loads(row[3]), loads(row[4]), row[5], row[6], loads(row[7]))


def fit_record(row: sqlite3.Row | tuple) -> Fit:
    (fit_id, pair_id, kind, body_model, params, metrics, accepted, created, updated) = row
    return Fit(fit_id, pair_id, kind, body_model, loads(params), loads(metrics), bool(accepted), created, updated)


PAIR_COLUMNS = "id, item_id, ord, person_a, person_b, contact_class, description, comment, annotator, review_status, extra"


def read_pairs(cur: sqlite3.Cursor, item_id: int | None, pair_id: int | None = None, *,
               lazy_extra: bool = False) -> list[Pair]:
    """Pairs with their correspondences; ``lazy_extra`` leaves each ``extra`` as text (:class:`LazyJSON`)."""
    if pair_id is not None:
        pair_where, corr_where, args = " WHERE id = ?", " WHERE pair_id = ?", (pair_id,)
    elif item_id is not None:
        pair_where, args = " WHERE item_id = ?", (item_id,)
        corr_where = " WHERE pair_id IN (SELECT id FROM pairs WHERE item_id = ?)"
    else:
        pair_where, corr_where, args = "", "", ()
    rows = cur.execute(f"SELECT {PAIR_COLUMNS} FROM pairs{pair_where} ORDER BY item_id, ord, id", args).fetchall()
    corrs: dict[int, list[Correspondence]] = {}
    region_level: dict[tuple[int, int], Correspondence] = {}  # immutable values: one object per region pair
    for row in cur.execute(
        f"SELECT pair_id, region_a, region_b, face_a, face_b, vertex_a, vertex_b FROM correspondences{corr_where}"
        " ORDER BY pair_id, ord", args
    ):
        if row[3] is None and row[4] is None and row[5] is None and row[6] is None:
            corr = region_level.get(row[1:3])
            if corr is None:
                corr = region_level[row[1:3]] = Correspondence.trusted(*row[1:])
        else:
            corr = Correspondence.trusted(*row[1:])
        corrs.setdefault(row[0], []).append(corr)
    return [pair_record(row, corrs.pop(row[0], []), lazy_extra) for row in rows]


def pair_record(row: tuple, corrs: list[Correspondence], lazy_extra: bool = False) -> Pair:
    (pair_id, item_id, ord_, a, b, cls_, description, comment, annotator, review_status, extra) = row
    annotation = PairAnnotation(a, b, cls_, description, comment, tuple(corrs), annotator)
    return Pair(pair_id, item_id, ord_, annotation, review_status, LazyJSON(extra) if lazy_extra else loads(extra))


def store_pair(cur: sqlite3.Cursor, pair_id: int | None, item_id: int, ord_: int, annotation: PairAnnotation,
                extra: dict, review_status: str = "unreviewed") -> int:
    now = time.time()
    a = annotation
    try:
        cur.execute(
            "INSERT INTO pairs (id, item_id, ord, person_a, person_b, contact_class, description, comment, annotator,"
            " review_status, extra, created, updated) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)"
            " ON CONFLICT (id) DO UPDATE SET item_id=excluded.item_id, ord=excluded.ord, person_a=excluded.person_a,"
            " person_b=excluded.person_b, contact_class=excluded.contact_class, description=excluded.description,"
            " comment=excluded.comment, annotator=excluded.annotator, review_status=excluded.review_status,"
            " extra=excluded.extra, updated=excluded.updated",
            (pair_id, item_id, ord_, a.person_a, a.person_b, a.contact_class, a.description, a.comment, a.annotator,
             review_status, dumps(extra), now, now),
        )
    except sqlite3.IntegrityError as exc:
        raise ContactLabError(f"cannot store pair {a.person_a}-{a.person_b} of item {item_id} ({exc})") from None
    pair_id = pair_id if pair_id is not None else cur.lastrowid
    cur.execute("DELETE FROM correspondences WHERE pair_id = ?", (pair_id,))
    cur.executemany(
        "INSERT INTO correspondences (pair_id, ord, region_a, region_b, face_a, face_b, vertex_a, vertex_b)"
        " VALUES (?,?,?,?,?,?,?,?)",
        [(pair_id, k, c.region_a, c.region_b, c.face_a, c.face_b, c.vertex_a, c.vertex_b)
         for k, c in enumerate(a.correspondences)],
    )
    return pair_id
