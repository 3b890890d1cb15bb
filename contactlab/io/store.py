"""The project store: one folder, one SQLite database (WAL), the images it names.

A project folder holds ``contactlab.db`` and, when images were copied in,
``images/``. The database keeps items (images), persons (box, keypoints),
pairs (a :class:`~contactlab.annotate.signature.PairAnnotation` each, with
its correspondences on the project's body model topology), fits, reviews
and an append-only history of edits.

Every edit method is one ``BEGIN IMMEDIATE`` transaction that also appends a
history row holding the entity's state before and after, so that

- a process killed at any moment leaves every completed edit on disk;
- two processes writing the same project serialise and lose nothing
  (read-modify-write edits such as :meth:`Project.add_correspondence` read
  inside the write transaction);
- an undo stack can be rebuilt after a restart (:meth:`Project.undo_stack`),
  and :meth:`Project.revert` / :meth:`Project.apply` undo and redo an entry.

Importers build an :class:`ImportBatch` first (validating everything) and
write it with :meth:`Project.import_batch` in a single transaction: a bad
file never leaves a half-imported project.
"""

from __future__ import annotations

import contextlib
import dataclasses
import getpass
import json
import os
import sqlite3
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterator

from contactlab.annotate.signature import Correspondence, PairAnnotation, topology_size
from contactlab.errors import ContactLabError
from contactlab.io.formats.common import paused_gc

DB_NAME = "contactlab.db"
SCHEMA_VERSION = 2
ITEM_STATUSES = ("todo", "in_progress", "annotated", "reviewed", "rejected", "skipped")
REVIEW_STATUSES = ("unreviewed", "accepted", "needs_changes", "rejected")
FIT_KINDS = ("fit", "reference")

# Each migration takes a database of version N-1 to version N.
MIGRATIONS: dict[int, list[str]] = {
    1: [
        "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
        """CREATE TABLE items (
            id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE, image TEXT,
            width INTEGER, height INTEGER, status TEXT NOT NULL DEFAULT 'todo',
            extra TEXT NOT NULL DEFAULT '{}', created REAL NOT NULL, updated REAL NOT NULL)""",
        """CREATE TABLE persons (
            id INTEGER PRIMARY KEY, item_id INTEGER NOT NULL REFERENCES items(id) ON DELETE CASCADE,
            idx INTEGER NOT NULL, box TEXT, keypoints TEXT, layout TEXT, source TEXT,
            extra TEXT NOT NULL DEFAULT '{}', UNIQUE (item_id, idx))""",
        """CREATE TABLE pairs (
            id INTEGER PRIMARY KEY, item_id INTEGER NOT NULL REFERENCES items(id) ON DELETE CASCADE,
            person_a INTEGER NOT NULL, person_b INTEGER NOT NULL, ord INTEGER NOT NULL DEFAULT 0,
            contact_class INTEGER NOT NULL DEFAULT 2, description TEXT NOT NULL DEFAULT '',
            comment TEXT NOT NULL DEFAULT '', annotator TEXT NOT NULL DEFAULT '',
            extra TEXT NOT NULL DEFAULT '{}', created REAL NOT NULL, updated REAL NOT NULL,
            UNIQUE (item_id, person_a, person_b))""",
        """CREATE TABLE correspondences (
            pair_id INTEGER NOT NULL REFERENCES pairs(id) ON DELETE CASCADE, ord INTEGER NOT NULL,
            region_a INTEGER NOT NULL, region_b INTEGER NOT NULL, face_a INTEGER, face_b INTEGER,
            vertex_a INTEGER, vertex_b INTEGER, PRIMARY KEY (pair_id, ord))""",
        """CREATE TABLE history (
            id INTEGER PRIMARY KEY AUTOINCREMENT, time REAL NOT NULL, actor TEXT NOT NULL,
            action TEXT NOT NULL, entity TEXT NOT NULL, entity_id INTEGER,
            before TEXT, after TEXT, ref INTEGER)""",
        "CREATE INDEX persons_item ON persons(item_id)",
        "CREATE INDEX pairs_item ON pairs(item_id)",
        "CREATE INDEX history_entity ON history(entity, entity_id)",
    ],
    2: [
        "ALTER TABLE pairs ADD COLUMN review_status TEXT NOT NULL DEFAULT 'unreviewed'",
        """CREATE TABLE reviews (
            id INTEGER PRIMARY KEY, pair_id INTEGER NOT NULL REFERENCES pairs(id) ON DELETE CASCADE,
            status TEXT NOT NULL, comment TEXT NOT NULL DEFAULT '', reviewer TEXT NOT NULL,
            time REAL NOT NULL)""",
        """CREATE TABLE fits (
            id INTEGER PRIMARY KEY, pair_id INTEGER NOT NULL REFERENCES pairs(id) ON DELETE CASCADE,
            kind TEXT NOT NULL DEFAULT 'fit', body_model TEXT NOT NULL, params TEXT NOT NULL,
            metrics TEXT NOT NULL DEFAULT '{}', accepted INTEGER NOT NULL DEFAULT 0,
            created REAL NOT NULL, updated REAL NOT NULL)""",
        "CREATE INDEX reviews_pair ON reviews(pair_id)",
        "CREATE INDEX fits_pair ON fits(pair_id)",
    ],
}


def _dumps(value: Any) -> str | None:
    return None if value is None else json.dumps(value, separators=(",", ":"), allow_nan=False)


def _loads(text: str | None) -> Any:
    return None if text is None else json.loads(text)


def _same(a: Any, b: Any) -> bool:
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


# Keys a history state keeps even when an edit left them unchanged.
HISTORY_KEEP = {"annotation"}


def _trim(before: Any, after: Any) -> tuple[Any, Any]:
    """Drop the keys an edit did not change (big ``extra`` or ``params``) from both states."""
    if not (isinstance(before, dict) and isinstance(after, dict)):
        return before, after
    same = {k for k in before.keys() & after.keys() if k not in HISTORY_KEEP and _same(before[k], after[k])}
    return ({k: v for k, v in before.items() if k not in same}, {k: v for k, v in after.items() if k not in same})


def _matches(current: Any, expected: Any) -> bool:
    """True when ``current`` agrees with every key of a (possibly trimmed) history state."""
    if isinstance(current, dict) and isinstance(expected, dict):
        return all(k in current and _same(current[k], v) for k, v in expected.items())
    return _same(current, expected)


@dataclasses.dataclass(frozen=True)
class Item:
    """One image of the project (``image`` is relative to the project folder, or absolute)."""

    id: int
    name: str
    image: str | None
    width: int | None
    height: int | None
    status: str
    extra: dict


@dataclasses.dataclass(frozen=True)
class Person:
    """One person of an image: ``idx`` is its id inside the image (FlickrCI3D box index).

    ``box`` is ``[x1, y1, x2, y2]`` in pixels or None; ``keypoints`` a list of
    ``[x, y, confidence]`` in ``layout`` (``body25``, ``coco17``) or None.
    """

    id: int
    item_id: int
    idx: int
    box: list[float] | None
    keypoints: list[list[float]] | None
    layout: str | None
    source: str | None
    extra: dict


@dataclasses.dataclass(frozen=True)
class Pair:
    """A stored pair: its database id, image, order in the image, and annotation.

    ``extra`` keeps what the store does not model (other topologies' blocks,
    unknown keys of the imported entry), written back unchanged on export.
    """

    id: int
    item_id: int
    ord: int
    annotation: PairAnnotation
    review_status: str
    extra: dict


@dataclasses.dataclass(frozen=True)
class Fit:
    """Fitted (``kind="fit"``) or ground-truth (``kind="reference"``) bodies of a pair.

    ``params`` maps a person id (inside the image) to ``BodyParams.to_dict()``
    of one person. The fitter must never read ``reference`` fits.
    """

    id: int
    pair_id: int
    kind: str
    body_model: str
    params: dict[str, dict]
    metrics: dict
    accepted: bool
    created: float
    updated: float


def current_fit(fits: list[Fit]) -> Fit | None:
    """The one rule for a pair's current fit, given its fits oldest first.

    The newest fit an annotator kept (``accepted``), else the newest own fit;
    reference bodies never count (see :meth:`Project.reference_fit`). Every
    reader (window, review, export, ``fit`` warm start, ``evaluate``) asks this.
    """
    own = [fit for fit in fits if fit.kind == "fit"]
    kept = [fit for fit in own if fit.accepted]
    return (kept or own or [None])[-1]


@dataclasses.dataclass(frozen=True)
class Review:
    """One review event of a pair (the store keeps them all)."""

    id: int
    pair_id: int
    status: str
    comment: str
    reviewer: str
    time: float


@dataclasses.dataclass(frozen=True)
class HistoryEntry:
    """One row of the append-only history: an entity's state before and after an edit.

    States hold the keys the edit changed (a pair's ``annotation`` always); a
    creation's ``after`` and a deletion's ``before`` hold the whole entity.

    ``action`` is e.g. ``pair.add_correspondence``; undo and redo rows are
    ``undo`` / ``redo`` with ``ref`` the id of the entry they revert or re-apply.
    """

    id: int
    time: float
    actor: str
    action: str
    entity: str
    entity_id: int | None
    before: Any
    after: Any
    ref: int | None


@dataclasses.dataclass
class PersonIn:
    """A person to import; None fields leave an existing person's value alone."""

    idx: int
    box: list[float] | None = None
    keypoints: list[list[float]] | None = None
    layout: str | None = None
    source: str | None = None
    extra: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class PairIn:
    """A pair to import. On an existing pair only the annotation ``fields`` are set."""

    annotation: PairAnnotation
    ord: int = 0
    extra: dict = dataclasses.field(default_factory=dict)
    fields: tuple[str, ...] = ("contact_class", "description", "comment", "correspondences", "annotator")


@dataclasses.dataclass
class ItemIn:
    """An image to import, with its persons and pairs; merges with an item of the same name."""

    name: str
    image: str | None = None
    width: int | None = None
    height: int | None = None
    status: str | None = None
    extra: dict = dataclasses.field(default_factory=dict)
    persons: list[PersonIn] = dataclasses.field(default_factory=list)
    pairs: list[PairIn] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class ImportBatch:
    """Everything one import adds, validated before a single transaction writes it."""

    source: str
    format: str
    items: list[ItemIn] = dataclasses.field(default_factory=list)
    missing_images: list[str] = dataclasses.field(default_factory=list)

    @property
    def num_pairs(self) -> int:
        return sum(len(item.pairs) for item in self.items)


@dataclasses.dataclass
class Snapshot:
    """A consistent read of a whole project, for exporters.

    ``persons`` and ``pairs`` are keyed by item id; ``fits`` (kind "fit" only)
    by pair id.
    """

    body_model: str
    folder: Path
    items: list[Item]
    persons: dict[int, list[Person]]
    pairs: dict[int, list[Pair]]
    fits: dict[int, list[Fit]]


class Project:
    """An open project. Use :meth:`create` or :meth:`open`; close it (or use ``with``)."""

    def __init__(self, folder: Path, connection: sqlite3.Connection, actor: str) -> None:
        self.folder = folder
        self.actor = actor
        self._db = connection
        self._lock = threading.RLock()
        self._depth = 0
        self.body_model = self._meta("body_model")

    # ------------------------------------------------------------ opening

    @classmethod
    def create(cls, folder: str | os.PathLike, body_model: str = "anny", *, actor: str | None = None) -> "Project":
        """Make a new project in ``folder`` (created if needed) for ``body_model``."""
        folder = Path(folder)
        if (folder / DB_NAME).exists():
            raise ContactLabError("a project already exists here", file=folder)
        if topology_size(body_model) is None:
            raise ContactLabError(f"unknown body model {body_model!r}", field="body_model")
        folder.mkdir(parents=True, exist_ok=True)
        connection = _connect(folder / DB_NAME)
        _migrate(connection, folder, initial_meta={"body_model": body_model, "created": str(time.time())})
        return cls(folder, connection, actor or _default_actor())

    @classmethod
    def open(cls, folder: str | os.PathLike, *, actor: str | None = None) -> "Project":
        """Open an existing project, upgrading an older schema; refuse a newer one."""
        folder = Path(folder)
        path = folder / DB_NAME
        if not path.is_file():
            raise ContactLabError(f"not a ContactLab project (no {DB_NAME})", file=folder)
        try:
            connection = _connect(path)
            _migrate(connection, folder)
        except sqlite3.DatabaseError as exc:
            raise ContactLabError(f"the project database cannot be read ({exc})", file=path) from None
        return cls(folder, connection, actor or _default_actor())

    @classmethod
    def open_or_create(cls, folder: str | os.PathLike, body_model: str = "anny", **kwargs: Any) -> "Project":
        folder = Path(folder)
        if (folder / DB_NAME).exists():
            return cls.open(folder, **kwargs)
        return cls.create(folder, body_model, **kwargs)

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> "Project":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    @property
    def schema_version(self) -> int:
        return int(self._run("PRAGMA user_version").fetchone()[0])

    @property
    def db_path(self) -> Path:
        return self.folder / DB_NAME

    def topology_size(self) -> tuple[int, int]:
        """(faces, vertices) of the project's body model topology."""
        return topology_size(self.body_model)  # type: ignore[return-value]

    # ------------------------------------------------------------ transactions

    @contextlib.contextmanager
    def _tx(self, write: bool) -> Iterator[sqlite3.Cursor]:
        """One transaction (IMMEDIATE for writes, so writers queue instead of failing)."""
        with self._lock:
            if self._depth:
                self._depth += 1
                try:
                    yield self._db.cursor()
                finally:
                    self._depth -= 1
                return
            self._db.execute("BEGIN IMMEDIATE" if write else "BEGIN")
            self._depth = 1
            try:
                yield self._db.cursor()
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            else:
                self._db.execute("COMMIT")
            finally:
                self._depth = 0

    def _run(self, sql: str, args: tuple | list = ()) -> "_Rows":
        """One read statement under the connection lock (safe from several threads)."""
        with self._lock:
            return _Rows(self._db.execute(sql, args).fetchall())

    def _meta(self, key: str) -> str | None:
        row = self._run("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else row[0]

    def _log(self, cur: sqlite3.Cursor, action: str, entity: str, entity_id: int | None,
             before: Any, after: Any, ref: int | None = None) -> HistoryEntry:
        now = time.time()
        cur.execute(
            "INSERT INTO history (time, actor, action, entity, entity_id, before, after, ref) VALUES (?,?,?,?,?,?,?,?)",
            (now, self.actor, action, entity, entity_id, _dumps(before), _dumps(after), ref),
        )
        return HistoryEntry(cur.lastrowid, now, self.actor, action, entity, entity_id, before, after, ref)

    def _edit(self, action: str, entity: str, entity_id: int | None,
              change: Callable[[Any], Any], ref: int | None = None) -> HistoryEntry:
        """Read an entity's state, change it, write it and log it, in one transaction."""
        reader, writer = _STATE[entity]
        with self._tx(write=True) as cur:
            before = None if entity_id is None else reader(self, cur, entity_id)
            after = change(before)
            entity_id = writer(self, cur, entity_id, after)
            return self._log(cur, action, entity, entity_id, *_trim(before, after), ref=ref)

    # ------------------------------------------------------------ reading

    def items(self, status: str | None = None) -> list[Item]:
        """All items in import order (or those with ``status``)."""
        sql = "SELECT id, name, image, width, height, status, extra FROM items"
        rows = self._run(sql + (" WHERE status = ?" if status else "") + " ORDER BY id",
                                (status,) if status else ()).fetchall()
        return [_item(row) for row in rows]

    def item(self, item_id: int) -> Item:
        row = self._run(
            "SELECT id, name, image, width, height, status, extra FROM items WHERE id = ?", (item_id,)
        ).fetchone()
        if row is None:
            raise ContactLabError(f"no item {item_id}", file=self.folder)
        return _item(row)

    def item_by_name(self, name: str) -> Item | None:
        row = self._run(
            "SELECT id, name, image, width, height, status, extra FROM items WHERE name = ?", (name,)
        ).fetchone()
        return None if row is None else _item(row)

    def image_path(self, item: Item) -> Path | None:
        """The item's image as an absolute path (None when it has none)."""
        return None if item.image is None else (self.folder / item.image)

    def relative_path(self, path: str | os.PathLike) -> str:
        """``path`` relative to the project folder (absolute when on another drive)."""
        try:
            return os.path.relpath(os.path.abspath(path), os.path.abspath(self.folder))
        except ValueError:
            return os.path.abspath(path)

    def missing_images(self) -> list[Item]:
        """Items whose image file is not on disk."""
        return [item for item in self.items() if item.image is None or not self.image_path(item).is_file()]

    def persons(self, item_id: int) -> list[Person]:
        rows = self._run(
            "SELECT id, item_id, idx, box, keypoints, layout, source, extra FROM persons WHERE item_id = ? ORDER BY idx",
            (item_id,),
        ).fetchall()
        return [_person(row) for row in rows]

    def pairs(self, item_id: int | None = None) -> list[Pair]:
        """The pairs of one item (or of all), in image then file order."""
        with self._tx(write=False) as cur:
            return _read_pairs(cur, item_id)

    def pair(self, pair_id: int) -> Pair:
        with self._tx(write=False) as cur:
            found = _read_pairs(cur, None, pair_id=pair_id)
        if not found:
            raise ContactLabError(f"no pair {pair_id}", file=self.folder)
        return found[0]

    def annotation(self, pair_id: int) -> PairAnnotation:
        return self.pair(pair_id).annotation

    def snapshot(self) -> Snapshot:
        """Everything but history and references, read in one transaction."""
        with paused_gc(), self._tx(write=False) as cur:
            items = [_item(r) for r in cur.execute(
                "SELECT id, name, image, width, height, status, extra FROM items ORDER BY id")]
            persons: dict[int, list[Person]] = {}
            for row in cur.execute(
                "SELECT id, item_id, idx, box, keypoints, layout, source, extra FROM persons ORDER BY item_id, idx"
            ):
                persons.setdefault(row[1], []).append(_person(row))
            pairs: dict[int, list[Pair]] = {}
            for pair in _read_pairs(cur, None):
                pairs.setdefault(pair.item_id, []).append(pair)
            fits: dict[int, list[Fit]] = {}
            for row in cur.execute("SELECT * FROM fits WHERE kind = 'fit' ORDER BY id"):
                fit = _fit(row)
                fits.setdefault(fit.pair_id, []).append(fit)
        return Snapshot(self.body_model, self.folder, items, persons, pairs, fits)

    def fits(self, pair_id: int, kind: str | None = None) -> list[Fit]:
        """The pair's fits, oldest first; ``kind`` "fit" or "reference" filters."""
        sql = "SELECT * FROM fits WHERE pair_id = ?" + (" AND kind = ?" if kind else "") + " ORDER BY id"
        rows = self._run(sql, (pair_id, kind) if kind else (pair_id,)).fetchall()
        return [_fit(row) for row in rows]

    def current_fit(self, pair_id: int) -> Fit | None:
        """The pair's current fit (:func:`current_fit`), or None before its first fit."""
        return current_fit(self.fits(pair_id, "fit"))

    def reference_fit(self, pair_id: int) -> Fit | None:
        """The pair's newest reference bodies (synthetic ground truth, imported bodies), if any."""
        references = self.fits(pair_id, "reference")
        return references[-1] if references else None

    def all_fits(self, kind: str = "fit") -> list[Fit]:
        rows = self._run("SELECT * FROM fits WHERE kind = ? ORDER BY id", (kind,)).fetchall()
        return [_fit(row) for row in rows]

    def reviews(self, pair_id: int) -> list[Review]:
        rows = self._run(
            "SELECT id, pair_id, status, comment, reviewer, time FROM reviews WHERE pair_id = ? ORDER BY id", (pair_id,)
        ).fetchall()
        return [Review(*row) for row in rows]

    def counts(self) -> dict[str, Any]:
        """Counts for ``contactlab status``: items by status, pairs by review status, totals."""
        return {
            "items": self._run("SELECT COUNT(*) FROM items").fetchone()[0],
            "persons": self._run("SELECT COUNT(*) FROM persons").fetchone()[0],
            "pairs": self._run("SELECT COUNT(*) FROM pairs").fetchone()[0],
            "correspondences": self._run("SELECT COUNT(*) FROM correspondences").fetchone()[0],
            "fits": self._run("SELECT COUNT(*) FROM fits WHERE kind = 'fit'").fetchone()[0],
            "items_by_status": dict(self._run("SELECT status, COUNT(*) FROM items GROUP BY status ORDER BY status")),
            "pairs_by_review": dict(
                self._run("SELECT review_status, COUNT(*) FROM pairs GROUP BY review_status ORDER BY review_status")
            ),
            "pairs_by_class": dict(
                self._run("SELECT contact_class, COUNT(*) FROM pairs GROUP BY contact_class ORDER BY contact_class")
            ),
        }

    def history(self, pair_id: int | None = None, *, entity: str | None = None,
                entity_id: int | None = None, after_id: int = 0) -> list[HistoryEntry]:
        """History rows, oldest first: of one pair, of an entity, or all after ``after_id``."""
        if pair_id is not None:
            entity, entity_id = "pair", pair_id
        sql, args = "SELECT id, time, actor, action, entity, entity_id, before, after, ref FROM history WHERE id > ?", [after_id]
        if entity is not None:
            sql, args = sql + " AND entity = ?", args + [entity]
        if entity_id is not None:
            sql, args = sql + " AND entity_id = ?", args + [entity_id]
        rows = self._run(sql + " ORDER BY id", args).fetchall()
        return [HistoryEntry(r[0], r[1], r[2], r[3], r[4], r[5], _loads(r[6]), _loads(r[7]), r[8]) for r in rows]

    def undo_stack(self, pair_id: int) -> tuple[list[HistoryEntry], list[HistoryEntry]]:
        """(done, undone) edits of a pair, rebuilt from history: what undo and redo would act on.

        ``done[-1]`` is the next edit to :meth:`revert`, ``undone[-1]`` the next to :meth:`apply`.
        """
        entries = self.history(pair_id)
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

    # ------------------------------------------------------------ undo / redo

    def revert(self, entry: HistoryEntry, *, force: bool = False) -> HistoryEntry:
        """Undo ``entry``: put its entity back to ``entry.before`` (one transaction, logged).

        Refuses when the entity changed since (another edit or another process),
        unless ``force``.
        """
        return self._restore(entry, entry.after, entry.before, "undo", force)

    def apply(self, entry: HistoryEntry, *, force: bool = False) -> HistoryEntry:
        """Redo ``entry``: put its entity to ``entry.after`` (one transaction, logged)."""
        return self._restore(entry, entry.before, entry.after, "redo", force)

    def _restore(self, entry: HistoryEntry, expected: Any, target: Any, action: str, force: bool) -> HistoryEntry:
        if entry.entity not in _STATE:
            raise ContactLabError(f"a {entry.action!r} entry cannot be undone or redone", entry=entry.id)

        def change(current: Any) -> Any:
            if not force and not _matches(current, expected):
                raise ContactLabError(
                    f"{entry.entity} {entry.entity_id} changed since this edit; undo the later edits first",
                    entry=entry.id,
                )
            if isinstance(current, dict) and isinstance(target, dict):
                return current | target  # history rows hold only the keys an edit changed
            return target

        return self._edit(action, entry.entity, entry.entity_id, change, ref=entry.id)

    # ------------------------------------------------------------ edits

    def add_item(self, name: str, image: str | None = None, width: int | None = None,
                 height: int | None = None, status: str = "todo", extra: dict | None = None) -> int:
        """Add one image; returns its item id."""
        _check_status(status, ITEM_STATUSES, "status")
        state = {"name": name, "image": image, "width": width, "height": height, "status": status,
                 "extra": extra or {}}
        return self._edit("item.add", "item", None, lambda _: state).entity_id

    def set_item_status(self, item_id: int, status: str) -> HistoryEntry:
        _check_status(status, ITEM_STATUSES, "status")
        return self._edit("item.status", "item", item_id, lambda s: _require(s, "item", item_id) | {"status": status})

    def add_person(self, item_id: int, box: list[float] | None = None, keypoints: list | None = None,
                   layout: str | None = None, source: str | None = None, idx: int | None = None) -> Person:
        """Add a person to an image (``idx`` defaults to the next free id)."""
        with self._tx(write=True) as cur:
            if idx is None:
                idx = cur.execute("SELECT COALESCE(MAX(idx) + 1, 0) FROM persons WHERE item_id = ?",
                                  (item_id,)).fetchone()[0]
            state = {"item_id": item_id, "idx": idx, "box": box, "keypoints": keypoints, "layout": layout,
                     "source": source, "extra": {}}
            person_id = self._edit("person.add", "person", None, lambda _: state).entity_id
            return _person(cur.execute("SELECT id, item_id, idx, box, keypoints, layout, source, extra "
                                       "FROM persons WHERE id = ?", (person_id,)).fetchone())

    def update_person(self, person_id: int, **changes: Any) -> HistoryEntry:
        """Change a person's ``box``, ``keypoints``, ``layout`` or ``source``."""
        unknown = set(changes) - {"box", "keypoints", "layout", "source"}
        if unknown:
            raise ContactLabError(f"cannot change {sorted(unknown)} of a person")
        return self._edit("person.update", "person", person_id,
                          lambda s: _require(s, "person", person_id) | changes)

    def add_pair(self, item_id: int, annotation: PairAnnotation, extra: dict | None = None) -> int:
        """Add a pair of persons of ``item_id``; returns the pair id."""
        self._check_annotation(annotation)
        with self._tx(write=True) as cur:
            ord_ = cur.execute("SELECT COALESCE(MAX(ord) + 1, 0) FROM pairs WHERE item_id = ?", (item_id,)).fetchone()[0]
            state = {"item_id": item_id, "ord": ord_, "review_status": "unreviewed",
                     "annotation": annotation.to_dict(), "extra": extra or {}}
            return self._edit("pair.add", "pair", None, lambda _: state).entity_id

    def delete_pair(self, pair_id: int) -> HistoryEntry:
        def delete(state: Any) -> None:
            _require(state, "pair", pair_id)

        return self._edit("pair.delete", "pair", pair_id, delete)

    def update_annotation(self, pair_id: int, change: Callable[[PairAnnotation], PairAnnotation],
                          action: str = "pair.update") -> HistoryEntry:
        """Read the pair's annotation, apply ``change`` and store it, in one transaction.

        Reading inside the write transaction makes concurrent edits of one pair
        from two processes compose instead of overwriting each other.
        """

        def edit(state: Any) -> dict:
            state = _require(state, "pair", pair_id)
            new = change(PairAnnotation.from_dict(state["annotation"]))
            self._check_annotation(new)
            return state | {"annotation": new.to_dict()}

        return self._edit(action, "pair", pair_id, edit)

    def save_annotation(self, pair_id: int, annotation: PairAnnotation) -> HistoryEntry:
        """Replace the pair's whole annotation."""
        return self.update_annotation(pair_id, lambda _: annotation, "pair.save")

    def add_correspondence(self, pair_id: int, correspondence: Correspondence) -> HistoryEntry:
        return self.update_annotation(pair_id, lambda a: a.with_correspondence(correspondence),
                                      "pair.add_correspondence")

    def remove_correspondence(self, pair_id: int, index: int) -> HistoryEntry:
        return self.update_annotation(pair_id, lambda a: a.without_correspondence(index),
                                      "pair.remove_correspondence")

    def set_contact_class(self, pair_id: int, contact_class: int) -> HistoryEntry:
        return self.update_annotation(pair_id, lambda a: a.replace(contact_class=contact_class),
                                      "pair.contact_class")

    def set_description(self, pair_id: int, description: str) -> HistoryEntry:
        return self.update_annotation(pair_id, lambda a: a.replace(description=description), "pair.description")

    def set_comment(self, pair_id: int, comment: str) -> HistoryEntry:
        return self.update_annotation(pair_id, lambda a: a.replace(comment=comment), "pair.comment")

    def set_pair_extra(self, pair_id: int, key: str, value: Any) -> HistoryEntry:
        """Set one key of the pair's ``extra`` (None removes it), e.g. the fit hint; undoable."""
        def edit(state: Any) -> dict:
            state = _require(state, "pair", pair_id)
            extra = {k: v for k, v in state["extra"].items() if k != key}
            return state | {"extra": extra if value is None else extra | {key: value}}

        return self._edit("pair.extra", "pair", pair_id, edit)

    def review(self, pair_id: int, status: str, comment: str = "", reviewer: str | None = None) -> HistoryEntry:
        """Set the pair's review status and keep the review (status, comment, reviewer)."""
        _check_status(status, REVIEW_STATUSES, "review_status")
        reviewer = reviewer or self.actor
        with self._tx(write=True) as cur:
            entry = self._edit("pair.review", "pair", pair_id,
                               lambda s: _require(s, "pair", pair_id) | {"review_status": status})
            cur.execute("INSERT INTO reviews (pair_id, status, comment, reviewer, time) VALUES (?,?,?,?,?)",
                        (pair_id, status, comment, reviewer, time.time()))
            return entry

    def add_fit(self, pair_id: int, params: dict[int, Any], metrics: dict | None = None, *,
                kind: str = "fit", accepted: bool = False, body_model: str | None = None) -> int:
        """Store fitted bodies of a pair: ``params`` maps person id to ``BodyParams`` (or its dict)."""
        _check_status(kind, FIT_KINDS, "kind")
        dicts = {str(k): (v.to_dict() if hasattr(v, "to_dict") else v) for k, v in params.items()}
        _check_params(dicts)
        state = {"pair_id": pair_id, "kind": kind, "body_model": body_model or self.body_model,
                 "params": dicts, "metrics": metrics or {}, "accepted": bool(accepted)}
        _dumps(state["metrics"])  # refuses NaN before the transaction
        return self._edit("fit.add", "fit", None, lambda _: state).entity_id

    def set_fit_accepted(self, fit_id: int, accepted: bool = True) -> HistoryEntry:
        return self._edit("fit.accept", "fit", fit_id,
                          lambda s: _require(s, "fit", fit_id) | {"accepted": bool(accepted)})

    def _check_annotation(self, annotation: PairAnnotation) -> None:
        faces, vertices = self.topology_size()
        annotation.validate_topology(faces, vertices)

    # ------------------------------------------------------------ import

    def import_batch(self, batch: ImportBatch, progress: Callable[[int], None] | None = None) -> dict[str, int]:
        """Write a validated import in one transaction (all or nothing), with one history row."""
        faces, vertices = self.topology_size()
        for item in batch.items:
            for pair in item.pairs:
                try:
                    pair.annotation.validate_topology(faces, vertices)
                except ContactLabError as exc:
                    raise ContactLabError(exc.message, file=batch.source, entry=f"{item.name} pair {pair.ord}",
                                          field=exc.field) from None
        for item in batch.items:
            if item.image is not None and os.path.isabs(item.image):
                item.image = self.relative_path(item.image)
        stats = {"items": 0, "persons": 0, "pairs": 0}
        with paused_gc(), self._tx(write=True) as cur:
            for item in batch.items:
                _merge_item(cur, item, stats)
                if progress:
                    progress(1)
            self._log(cur, "import", "project", None, None,
                      {"source": batch.source, "format": batch.format, **stats,
                       "missing_images": len(batch.missing_images)})
        return stats


# ---------------------------------------------------------------- helpers


class _Rows(list):
    """Fetched rows with the cursor methods the readers use."""

    def fetchall(self) -> "_Rows":
        return self

    def fetchone(self) -> tuple | None:
        return self[0] if self else None



def _default_actor() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):
        return "unknown"


def _connect(path: Path) -> sqlite3.Connection:
    connection = sqlite3.connect(path, isolation_level=None, check_same_thread=False, timeout=60)
    connection.execute("PRAGMA busy_timeout = 60000")
    mode = connection.execute("PRAGMA journal_mode = WAL").fetchone()[0]
    if mode.lower() != "wal":
        raise ContactLabError(f"the database cannot use WAL mode (got {mode})", file=path)
    connection.execute("PRAGMA synchronous = FULL")
    connection.execute("PRAGMA foreign_keys = ON")
    return connection


def _migrate(connection: sqlite3.Connection, folder: Path, initial_meta: dict | None = None,
             target: int = SCHEMA_VERSION) -> None:
    """Bring the schema up to ``target`` (each step in its own transaction)."""
    version = int(connection.execute("PRAGMA user_version").fetchone()[0])
    if version > SCHEMA_VERSION:
        raise ContactLabError(
            f"the project was written by a newer ContactLab (schema {version}, this one reads up to "
            f"{SCHEMA_VERSION}); upgrade ContactLab to open it",
            file=folder,
        )
    if version == 0 and initial_meta is None:
        raise ContactLabError("the database is not a ContactLab project", file=folder)
    for step in range(version + 1, target + 1):
        connection.execute("BEGIN IMMEDIATE")
        try:
            if int(connection.execute("PRAGMA user_version").fetchone()[0]) >= step:
                connection.execute("ROLLBACK")  # another process migrated meanwhile
                continue
            for sql in MIGRATIONS[step]:
                connection.execute(sql)
            if step == 1:
                connection.executemany("INSERT INTO meta (key, value) VALUES (?, ?)", sorted(initial_meta.items()))
            connection.execute(f"PRAGMA user_version = {step}")
            connection.execute("COMMIT")
        except BaseException:
            connection.execute("ROLLBACK")
            raise


def _check_status(value: str, allowed: tuple[str, ...], field: str) -> None:
    if value not in allowed:
        raise ContactLabError(f"{value!r} is not one of {', '.join(allowed)}", field=field)


def _check_params(params: dict[str, dict]) -> None:
    from contactlab.body.params import BodyParams

    for person, data in params.items():
        BodyParams.from_dict(data, source=f"person {person}")


def _require(state: Any, entity: str, entity_id: int) -> Any:
    if state is None:
        raise ContactLabError(f"no {entity} {entity_id}")
    return state


def _item(row: tuple) -> Item:
    return Item(row[0], row[1], row[2], row[3], row[4], row[5], _loads(row[6]))


def _person(row: tuple) -> Person:
    return Person(row[0], row[1], row[2], _loads(row[3]), _loads(row[4]), row[5], row[6], _loads(row[7]))


def _fit(row: sqlite3.Row | tuple) -> Fit:
    (fit_id, pair_id, kind, body_model, params, metrics, accepted, created, updated) = row
    return Fit(fit_id, pair_id, kind, body_model, _loads(params), _loads(metrics), bool(accepted), created, updated)


PAIR_COLUMNS = "id, item_id, ord, person_a, person_b, contact_class, description, comment, annotator, review_status, extra"


def _read_pairs(cur: sqlite3.Cursor, item_id: int | None, pair_id: int | None = None) -> list[Pair]:
    if pair_id is not None:
        pair_where, corr_where, args = " WHERE id = ?", " WHERE pair_id = ?", (pair_id,)
    elif item_id is not None:
        pair_where, args = " WHERE item_id = ?", (item_id,)
        corr_where = " WHERE pair_id IN (SELECT id FROM pairs WHERE item_id = ?)"
    else:
        pair_where, corr_where, args = "", "", ()
    rows = cur.execute(f"SELECT {PAIR_COLUMNS} FROM pairs{pair_where} ORDER BY item_id, ord, id", args).fetchall()
    corrs: dict[int, list[Correspondence]] = {}
    for row in cur.execute(
        f"SELECT pair_id, region_a, region_b, face_a, face_b, vertex_a, vertex_b FROM correspondences{corr_where}"
        " ORDER BY pair_id, ord", args
    ):
        corrs.setdefault(row[0], []).append(Correspondence.trusted(*row[1:]))
    return [_pair(row, corrs.get(row[0], [])) for row in rows]


def _pair(row: tuple, corrs: list[Correspondence]) -> Pair:
    (pair_id, item_id, ord_, a, b, cls_, description, comment, annotator, review_status, extra) = row
    annotation = PairAnnotation(a, b, cls_, description, comment, tuple(corrs), annotator)
    return Pair(pair_id, item_id, ord_, annotation, review_status, _loads(extra))


# ---- entity states: what history rows hold, and how to read and write them


def _read_item(project: Project, cur: sqlite3.Cursor, item_id: int) -> dict | None:
    row = cur.execute("SELECT name, image, width, height, status, extra FROM items WHERE id = ?", (item_id,)).fetchone()
    if row is None:
        return None
    return {"name": row[0], "image": row[1], "width": row[2], "height": row[3], "status": row[4],
            "extra": _loads(row[5])}


def _write_item(project: Project, cur: sqlite3.Cursor, item_id: int | None, state: dict | None) -> int | None:
    if state is None:
        cur.execute("DELETE FROM items WHERE id = ?", (item_id,))
        return item_id
    now = time.time()
    values = (state["name"], state["image"], state["width"], state["height"], state["status"], _dumps(state["extra"]))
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


def _read_person(project: Project, cur: sqlite3.Cursor, person_id: int) -> dict | None:
    row = cur.execute("SELECT item_id, idx, box, keypoints, layout, source, extra FROM persons WHERE id = ?",
                      (person_id,)).fetchone()
    if row is None:
        return None
    return {"item_id": row[0], "idx": row[1], "box": _loads(row[2]), "keypoints": _loads(row[3]),
            "layout": row[4], "source": row[5], "extra": _loads(row[6])}


def _write_person(project: Project, cur: sqlite3.Cursor, person_id: int | None, state: dict | None) -> int | None:
    if state is None:
        cur.execute("DELETE FROM persons WHERE id = ?", (person_id,))
        return person_id
    values = (state["item_id"], state["idx"], _dumps(state["box"]), _dumps(state["keypoints"]), state["layout"],
              state["source"], _dumps(state["extra"]))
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


def _read_pair(project: Project, cur: sqlite3.Cursor, pair_id: int) -> dict | None:
    found = _read_pairs(cur, None, pair_id=pair_id)
    if not found:
        return None
    pair = found[0]
    return {"item_id": pair.item_id, "ord": pair.ord, "review_status": pair.review_status,
            "annotation": pair.annotation.to_dict(), "extra": pair.extra}


def _write_pair(project: Project, cur: sqlite3.Cursor, pair_id: int | None, state: dict | None) -> int | None:
    if state is None:
        cur.execute("DELETE FROM pairs WHERE id = ?", (pair_id,))
        return pair_id
    annotation = PairAnnotation.from_dict(state["annotation"])
    return _store_pair(cur, pair_id, state["item_id"], state["ord"], annotation, state["extra"],
                       state.get("review_status", "unreviewed"))


def _store_pair(cur: sqlite3.Cursor, pair_id: int | None, item_id: int, ord_: int, annotation: PairAnnotation,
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
             review_status, _dumps(extra), now, now),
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


def _read_fit(project: Project, cur: sqlite3.Cursor, fit_id: int) -> dict | None:
    row = cur.execute("SELECT * FROM fits WHERE id = ?", (fit_id,)).fetchone()
    if row is None:
        return None
    fit = _fit(row)
    return {"pair_id": fit.pair_id, "kind": fit.kind, "body_model": fit.body_model, "params": fit.params,
            "metrics": fit.metrics, "accepted": fit.accepted}


def _write_fit(project: Project, cur: sqlite3.Cursor, fit_id: int | None, state: dict | None) -> int | None:
    if state is None:
        cur.execute("DELETE FROM fits WHERE id = ?", (fit_id,))
        return fit_id
    now = time.time()
    cur.execute(
        "INSERT INTO fits (id, pair_id, kind, body_model, params, metrics, accepted, created, updated)"
        " VALUES (?,?,?,?,?,?,?,?,?) ON CONFLICT (id) DO UPDATE SET kind=excluded.kind, params=excluded.params,"
        " metrics=excluded.metrics, accepted=excluded.accepted, updated=excluded.updated",
        (fit_id, state["pair_id"], state["kind"], state["body_model"], _dumps(state["params"]),
         _dumps(state["metrics"]), int(state["accepted"]), now, now),
    )
    return fit_id if fit_id is not None else cur.lastrowid


_STATE = {
    "item": (_read_item, _write_item),
    "person": (_read_person, _write_person),
    "pair": (_read_pair, _write_pair),
    "fit": (_read_fit, _write_fit),
}


# ---- merging an import into the database


def _merge_item(cur: sqlite3.Cursor, item: ItemIn, stats: dict[str, int]) -> None:
    now = time.time()
    row = cur.execute("SELECT id, extra FROM items WHERE name = ?", (item.name,)).fetchone()
    if row is None:
        cur.execute(
            "INSERT INTO items (name, image, width, height, status, extra, created, updated) VALUES (?,?,?,?,?,?,?,?)",
            (item.name, item.image, item.width, item.height, item.status or "todo", _dumps(item.extra), now, now),
        )
        item_id = cur.lastrowid
        stats["items"] += 1
    else:
        item_id = row[0]
        cur.execute(
            "UPDATE items SET image = COALESCE(?, image), width = COALESCE(?, width), height = COALESCE(?, height),"
            " status = CASE WHEN status = 'todo' THEN COALESCE(?, status) ELSE status END, extra = ?, updated = ?"
            " WHERE id = ?",
            (item.image, item.width, item.height, item.status, _dumps(_loads(row[1]) | item.extra), now, item_id),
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
        (item_id, person.idx, _dumps(person.box), _dumps(person.keypoints), person.layout, person.source,
         _dumps(person.extra)),
    )


def _merge_pair(cur: sqlite3.Cursor, item_id: int, pair: PairIn) -> None:
    a = pair.annotation
    row = cur.execute(
        f"SELECT {PAIR_COLUMNS} FROM pairs WHERE item_id = ? AND ((person_a = ? AND person_b = ?)"
        " OR (person_a = ? AND person_b = ?))",
        (item_id, a.person_a, a.person_b, a.person_b, a.person_a),
    ).fetchone()
    if row is None:
        _store_pair(cur, None, item_id, pair.ord, a, pair.extra)
        return
    existing = _read_pairs(cur, None, pair_id=row[0])[0]
    old = existing.annotation
    if (old.person_a, old.person_b) != (a.person_a, a.person_b) and "correspondences" not in pair.fields:
        a = a.swapped()
    merged = old.replace(**{name: getattr(a, name) for name in pair.fields})
    if "correspondences" in pair.fields:
        merged = merged.replace(person_a=a.person_a, person_b=a.person_b)
    _store_pair(cur, existing.id, item_id, existing.ord, merged, existing.extra | pair.extra, existing.review_status)
