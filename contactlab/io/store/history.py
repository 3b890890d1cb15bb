"""Undo and redo over the store's append-only history.

Every edit logs the state of one entity (item, person, pair or fit) before
and after it, trimmed to the keys it changed. This module reads and writes
those entity states (:data:`STATES`), rebuilds a pair's undo stack from
its history rows, and decides what a revert or a re-apply writes:
:meth:`Project.revert` and :meth:`Project.apply` call :func:`restoring`.
"""

from __future__ import annotations

import json
import sqlite3
import time
from typing import Any, Callable

from contactlab.annotate.signature import PairAnnotation
from contactlab.errors import ContactLabError
from contactlab.io.store.records import HistoryEntry, dumps, loads
from contactlab.io.store.rows import fit_record, read_pairs, store_pair

HISTORY_COLUMNS = "id, time, actor, action, entity, entity_id, before, after, ref"


def _same(a: Any, b: Any) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


# Keys a history state keeps even when an edit left them unchanged.
HISTORY_KEEP = {"annotation"}


def trim(before: Any, after: Any) -> tuple[Any, Any]:
    """Drop the keys an edit did not change (big ``extra`` or ``params``) from both states."""
    if not (isinstance(before, dict) and isinstance(after, dict)):
        return before, after
    same = {k for k in before.keys() & after.keys() if k not in HISTORY_KEEP and _same(before[k], after[k])}
    return ({k: v for k, v in before.items() if k not in same}, {k: v for k, v in after.items() if k not in same})


def matches(current: Any, expected: Any) -> bool:
    """True when ``current`` agrees with every key of a (possibly trimmed) history state."""
    if isinstance(current, dict) and isinstance(expected, dict):
        return all(k in current and _same(current[k], v) for k, v in expected.items())
    return _same(current, expected)


def history_entry(row: tuple) -> HistoryEntry:
    return HistoryEntry(row[0], row[1], row[2], row[3], row[4], row[5], loads(row[6]), loads(row[7]), row[8])


def log(cur: sqlite3.Cursor, actor: str, action: str, entity: str, entity_id: int | None,
        before: Any, after: Any, ref: int | None = None) -> HistoryEntry:
    """Append one history row."""
    now = time.time()
    cur.execute(
        "INSERT INTO history (time, actor, action, entity, entity_id, before, after, ref) VALUES (?,?,?,?,?,?,?,?)",
        (now, actor, action, entity, entity_id, dumps(before), dumps(after), ref),
    )
    return HistoryEntry(cur.lastrowid, now, actor, action, entity, entity_id, before, after, ref)


def undo_stack(entries: list[HistoryEntry]) -> tuple[list[HistoryEntry], list[HistoryEntry]]:
    """(done, undone) from one entity's history rows, oldest first."""
    by_id = {e.id: e for e in entries}
    done: list[HistoryEntry] = []
    undone: list[HistoryEntry] = []
    for entry in entries:
        if entry.action == "undo" and by_id.get(entry.ref) in done:
            done.remove(by_id[entry.ref])
            undone.append(by_id[entry.ref])
        elif entry.action == "redo" and by_id.get(entry.ref) in undone:
            undone.remove(by_id[entry.ref])
            done.append(by_id[entry.ref])
        elif entry.action not in ("undo", "redo"):
            done.append(entry)
            undone.clear()
    return done, undone


def restoring(entry: HistoryEntry, expected: Any, target: Any, force: bool) -> Callable[[Any], Any]:
    """The change that puts ``entry``'s entity from ``expected`` to ``target`` (refusing if it moved on)."""
    if entry.entity not in STATES:
        raise ContactLabError(f"a {entry.action!r} entry cannot be undone or redone", entry=entry.id)

    def change(current: Any) -> Any:
        if not force and not matches(current, expected):
            raise ContactLabError(
                f"{entry.entity} {entry.entity_id} changed since this edit; undo the later edits first",
                entry=entry.id,
            )
        if isinstance(current, dict) and isinstance(target, dict):
            return current | target  # history rows hold only the keys an edit changed
        return target

    return change


# ---- entity states: what history rows hold, and how to read and write them


def _read_item(cur: sqlite3.Cursor, item_id: int) -> dict | None:
    row = cur.execute("SELECT name, image, width, height, status, extra FROM items WHERE id = ?", (item_id,)).fetchone()
    if row is None:
        return None
    return {"name": row[0], "image": row[1], "width": row[2], "height": row[3], "status": row[4],
            "extra": loads(row[5])}


def _write_item(cur: sqlite3.Cursor, item_id: int | None, state: dict | None) -> int | None:
    if state is None:
        cur.execute("DELETE FROM items WHERE id = ?", (item_id,))
        return item_id
    now = time.time()
    values = (state["name"], state["image"], state["width"], state["height"], state["status"], dumps(state["extra"]))
    try:
        cur.execute(
            "INSERT INTO items (id, name, image, width, height, status, extra, created, updated) VALUES (?,?,?,?,?,?,?,?,?)"
            " ON CONFLICT (id) DO UPDATE SET name=excluded.name, image=excluded.image, width=excluded.width,"
            " height=excluded.height, status=excluded.status, extra=excluded.extra, updated=excluded.updated",
            (item_id, *values, now, now),
        )
    except sqlite3.IntegrityError:
        raise ContactLabError(f"an item named {state['name']!r} already exists", field="name") from None
    return item_id if item_id is not None else cur.lastrowid


def _read_person(cur: sqlite3.Cursor, person_id: int) -> dict | None:
    row = cur.execute("SELECT item_id, idx, box, keypoints, layout, source, extra FROM persons WHERE id = ?",
                      (person_id,)).fetchone()
    if row is None:
        return None
    return {"item_id": row[0], "idx": row[1], "box": loads(row[2]), "keypoints": loads(row[3]),
            "layout": row[4], "source": row[5], "extra": loads(row[6])}


def _write_person(cur: sqlite3.Cursor, person_id: int | None, state: dict | None) -> int | None:
    if state is None:
        cur.execute("DELETE FROM persons WHERE id = ?", (person_id,))
        return person_id
    values = (state["item_id"], state["idx"], dumps(state["box"]), dumps(state["keypoints"]), state["layout"],
              state["source"], dumps(state["extra"]))
    try:
        cur.execute(
            "INSERT INTO persons (id, item_id, idx, box, keypoints, layout, source, extra) VALUES (?,?,?,?,?,?,?,?)"
            " ON CONFLICT (id) DO UPDATE SET item_id=excluded.item_id, idx=excluded.idx, box=excluded.box,"
            " keypoints=excluded.keypoints, layout=excluded.layout, source=excluded.source, extra=excluded.extra",
            (person_id, *values),
        )
    except sqlite3.IntegrityError as exc:
        raise ContactLabError(f"cannot store person {state['idx']} of item {state['item_id']} ({exc})") from None
    return person_id if person_id is not None else cur.lastrowid


def _read_pair(cur: sqlite3.Cursor, pair_id: int) -> dict | None:
    found = read_pairs(cur, None, pair_id=pair_id)
    if not found:
        return None
    pair = found[0]
    return {"item_id": pair.item_id, "ord": pair.ord, "review_status": pair.review_status,
            "annotation": pair.annotation.to_dict(), "extra": pair.extra}


def _write_pair(cur: sqlite3.Cursor, pair_id: int | None, state: dict | None) -> int | None:
    if state is None:
        cur.execute("DELETE FROM pairs WHERE id = ?", (pair_id,))
        return pair_id
    annotation = PairAnnotation.from_dict(state["annotation"])
    return store_pair(cur, pair_id, state["item_id"], state["ord"], annotation, state["extra"],
                       state.get("review_status", "unreviewed"))


def _read_fit(cur: sqlite3.Cursor, fit_id: int) -> dict | None:
    row = cur.execute("SELECT * FROM fits WHERE id = ?", (fit_id,)).fetchone()
    if row is None:
        return None
    fit = fit_record(row)
    return {"pair_id": fit.pair_id, "kind": fit.kind, "body_model": fit.body_model, "params": fit.params,
            "metrics": fit.metrics, "accepted": fit.accepted}


def _write_fit(cur: sqlite3.Cursor, fit_id: int | None, state: dict | None) -> int | None:
    if state is None:
        cur.execute("DELETE FROM fits WHERE id = ?", (fit_id,))
        return fit_id
    now = time.time()
    cur.execute(
        "INSERT INTO fits (id, pair_id, kind, body_model, params, metrics, accepted, created, updated)"
        " VALUES (?,?,?,?,?,?,?,?,?) ON CONFLICT (id) DO UPDATE SET kind=excluded.kind, params=excluded.params,"
        " metrics=excluded.metrics, accepted=excluded.accepted, updated=excluded.updated",
        (fit_id, state["pair_id"], state["kind"], state["body_model"], dumps(state["params"]),
         dumps(state["metrics"]), int(state["accepted"]), now, now),
    )
    return fit_id if fit_id is not None else cur.lastrowid


def _read_version(cur: sqlite3.Cursor, version_id: int) -> dict | None:
    row = cur.execute("SELECT pair_id, annotator, annotation FROM pair_versions WHERE id = ?", (version_id,)).fetchone()
    return None if row is None else {"pair_id": row[0], "annotator": row[1], "annotation": loads(row[2])}


def _write_version(cur: sqlite3.Cursor, version_id: int | None, state: dict | None) -> int | None:
    if state is None:
        cur.execute("DELETE FROM pair_versions WHERE id = ?", (version_id,))
        return version_id
    now = time.time()
    try:
        cur.execute(
            "INSERT INTO pair_versions (id, pair_id, annotator, annotation, created, updated) VALUES (?,?,?,?,?,?)"
            " ON CONFLICT (id) DO UPDATE SET annotation=excluded.annotation, updated=excluded.updated",
            (version_id, state["pair_id"], state["annotator"], dumps(state["annotation"]), now, now),
        )
    except sqlite3.IntegrityError as exc:
        raise ContactLabError(f"cannot store {state['annotator']}'s version of pair {state['pair_id']} ({exc})") from None
    return version_id if version_id is not None else cur.lastrowid


STATES = {
    "item": (_read_item, _write_item),
    "person": (_read_person, _write_person),
    "pair": (_read_pair, _write_pair),
    "fit": (_read_fit, _write_fit),
    "version": (_read_version, _write_version),  # an annotator's own version of a double-annotated pair
}
