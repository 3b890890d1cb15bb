"""The project store: one folder with one SQLite database (WAL), or one PostgreSQL database; the images it names.

A project folder holds ``contactlab.db`` and, when images were copied in,
``images/``. A team's project is a URL ``postgresql://host/db`` instead
(:mod:`.postgres`): the same schema, history and guarantees, its images
kept as absolute paths. The database keeps items (images), persons (box, keypoints),
pairs (a :class:`~contactlab.annotate.signature.PairAnnotation` each, with
its correspondences on the project's body model topology), fits, reviews
and an append-only history of edits.

Every edit method is one write transaction (SQLite's ``BEGIN IMMEDIATE``,
PostgreSQL's advisory write lock) that also appends a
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

This module is the :class:`Project` class (opening, reading, editing); the
schema, the connection, the records, the history and the import merge each
have their own module in this package.
"""

from __future__ import annotations

import contextlib
import contextvars
import getpass
import os
import sqlite3
import time
from pathlib import Path
from typing import Any, Callable, Iterator

from contactlab.annotate.signature import Correspondence, PairAnnotation, topology_size
from contactlab.errors import ContactLabError
from contactlab.io.formats.common import paused_gc
from contactlab.io.store import history, postgres
from contactlab.io.store.batches import merge_item
from contactlab.atomic import os_errors
from contactlab.io.store.connection import (
    Database, Rows, backup, connect, database_error, full_check, quick_check, writable,
)
from contactlab.io.store.records import (
    FIT_KINDS, ITEM_STATUSES, REVIEW_STATUSES, Fit, HistoryEntry, ImportBatch, Item, Pair, Person, Review,
    Snapshot, current_fit, current_frame_fits, dumps, fit_frame, loads,
)
from contactlab.io.store.rows import (
    ITEM_COLUMNS, PERSON_COLUMNS, fit_record, item_record, person_record, read_pairs,
)
from contactlab.io.store.schema import DB_NAME, check_version, migrate



class Project:
    """An open project. Use :meth:`create` or :meth:`open`; close it (or use ``with``)."""

    def __init__(self, folder: Path, db: Database, actor: str, location: str | None = None) -> None:
        self.folder = folder
        self.location = location or str(folder)
        self.actor = actor
        self.read_only = db.read_only
        self._db = db
        self._own_history: set[int] = set()
        self.body_model = self._meta("body_model")

    # ------------------------------------------------------------ opening

    @classmethod
    def create(cls, folder: str | os.PathLike, body_model: str = "anny", *, actor: str | None = None) -> "Project":
        """Make a new project in ``folder`` (created if needed; or in an empty PostgreSQL database) for ``body_model``."""
        if topology_size(body_model) is None:
            raise ContactLabError(f"unknown body model {body_model!r}", field="body_model")
        meta = {"body_model": body_model, "created": str(time.time())}
        if postgres.is_url(folder):
            db = postgres.PostgresDatabase(folder)
            if db.schema_version() > 0:
                db.close()
                raise ContactLabError("a project already exists in this database", file=postgres.redacted(folder))
            return cls._opened(folder, db, actor, meta)
        folder = Path(folder)
        path = folder / DB_NAME
        if path.exists():
            raise ContactLabError("a project already exists here", file=folder)
        with os_errors(folder):
            folder.mkdir(parents=True, exist_ok=True)
        try:
            db = Database(connect(path), path)
        except sqlite3.Error as exc:
            raise database_error(path, exc) from None
        try:
            return cls._opened(folder, db, actor, meta)
        except BaseException:
            for name in (DB_NAME, f"{DB_NAME}-wal", f"{DB_NAME}-shm"):  # made just now, by this call
                (folder / name).unlink(missing_ok=True)
            raise

    @classmethod
    def open(cls, folder: str | os.PathLike, *, actor: str | None = None, check: bool = True) -> "Project":
        """Open an existing project (a folder or a ``postgresql://`` URL), upgrading an older schema;
        refuse a newer one or a damaged one.

        A project whose folder or database cannot be written opens read-only
        (reads work, edits raise). ``check`` runs SQLite's quick check within
        a bounded time (:data:`~.connection.QUICK_CHECK_BUDGET_S`); ``contactlab
        check`` opens with ``check=False`` and runs the full one.
        """
        if postgres.is_url(folder):
            return cls._opened(folder, postgres.PostgresDatabase(folder), actor)
        folder = Path(folder)
        path = folder / DB_NAME
        if not path.is_file():
            raise ContactLabError(f"not a ContactLab project (no {DB_NAME})", file=folder)
        read_only = not writable(path)
        try:
            db = Database(connect(path, read_only=read_only), path, read_only=read_only)
        except sqlite3.Error as exc:
            raise ContactLabError(f"the project database cannot be read ({exc})", file=path) from None
        if check:
            try:
                with db.whole() as connection:
                    quick_check(connection, path)
            except BaseException:
                db.close()
                raise
        return cls._opened(folder, db, actor)

    @classmethod
    def _opened(cls, location: str | Path, db: Database, actor: str | None, meta: dict | None = None) -> "Project":
        """Migrate ``db`` (creating the schema when ``meta`` is given; a read-only one must be current)
        and wrap it; closes it on failure."""
        url = postgres.is_url(location)
        shown = postgres.redacted(location) if url else str(location)
        try:
            if db.read_only:
                check_version(db, shown)
            else:
                migrate(db, shown, initial_meta=meta)
            folder = Path.cwd() if url else Path(location)
            return cls(folder, db, actor or default_actor(), shown)
        except db.database_errors as exc:
            db.close()
            raise ContactLabError(f"the project database cannot be read ({' '.join(str(exc).split())})",
                                  file=shown) from None
        except BaseException:
            db.close()
            raise

    @classmethod
    def exists(cls, folder: str | os.PathLike) -> bool:
        """True when ``folder`` (or the database of a URL) already holds a ContactLab project."""
        if postgres.is_url(folder):
            db = postgres.PostgresDatabase(folder)
            try:
                return db.schema_version() > 0
            finally:
                db.close()
        return (Path(folder) / DB_NAME).exists()

    @classmethod
    def open_or_create(cls, folder: str | os.PathLike, body_model: str = "anny", **kwargs: Any) -> "Project":
        if cls.exists(folder):
            return cls.open(folder, **kwargs)
        return cls.create(folder, body_model, **kwargs)

    @property
    def is_server(self) -> bool:
        """True for a project on a PostgreSQL server (images are then kept as absolute paths)."""
        return self._db.dialect == "postgresql"

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> "Project":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    @property
    def schema_version(self) -> int:
        return self._db.schema_version()

    @property
    def db_path(self) -> Path:
        return self.folder / DB_NAME

    def topology_size(self) -> tuple[int, int]:
        """(faces, vertices) of the project's body model topology."""
        return topology_size(self.body_model)  # type: ignore[return-value]

    # ------------------------------------------------------------ transactions

    def _tx(self, write: bool):
        return self._db.transaction(write)

    def _run(self, sql: str, args: tuple | list = ()) -> Rows:
        return self._db.run(sql, args)

    def meta_keys(self) -> list[str]:
        """The keys of the project's ``meta`` table (what a project records about itself)."""
        return [row[0] for row in self._run("SELECT key FROM meta ORDER BY key")]

    def _meta(self, key: str) -> str | None:
        row = self._run("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else row[0]

    def _log(self, cur: Any, action: str, entity: str, entity_id: int | None,
             before: Any, after: Any, ref: int | None = None) -> HistoryEntry:
        entry = history.log(cur, self.actor, action, entity, entity_id, before, after, ref)
        self._db.notify(cur, entry.id)
        self._own_history.add(entry.id)
        return entry

    def _edit(self, action: str, entity: str, entity_id: int | None,
              change: Callable[[Any], Any], ref: int | None = None) -> HistoryEntry:
        """Read an entity's state, change it, write it and log it, in one transaction."""
        reader, writer = history.STATES[entity]
        with self._db.transaction(True, None if entity_id is None else (entity, entity_id)) as cur:
            before = None if entity_id is None else reader(cur, entity_id)
            after = change(before)
            entity_id = writer(cur, entity_id, after)
            return self._log(cur, action, entity, entity_id, *history.trim(before, after), ref=ref)

    # ------------------------------------------------------------ reading

    def items(self, status: str | None = None) -> list[Item]:
        """All items in import order (or those with ``status``)."""
        sql = f"SELECT {ITEM_COLUMNS} FROM items"
        rows = self._run(sql + (" WHERE status = ?" if status else "") + " ORDER BY id",
                                (status,) if status else ()).fetchall()
        return [item_record(row) for row in rows]

    def item_names(self) -> dict[int, str]:
        """item id -> name, for every item (without reading the rest)."""
        return dict(self._run("SELECT id, name FROM items"))

    def item(self, item_id: int) -> Item:
        row = self._run(
            f"SELECT {ITEM_COLUMNS} FROM items WHERE id = ?", (item_id,)
        ).fetchone()
        if row is None:
            raise ContactLabError(f"no item {item_id}", file=self.location)
        return item_record(row)

    def item_by_name(self, name: str) -> Item | None:
        row = self._run(
            f"SELECT {ITEM_COLUMNS} FROM items WHERE name = ?", (name,)
        ).fetchone()
        return None if row is None else item_record(row)

    def image_path(self, item: Item) -> Path | None:
        """The item's image as an absolute path (None when it has none)."""
        return None if item.image is None else (self.folder / item.image)

    def relative_path(self, path: str | os.PathLike) -> str:
        """``path`` relative to the project folder (absolute when on another drive or on a server project)."""
        if self.is_server:
            return os.path.abspath(path)
        try:
            return os.path.relpath(os.path.abspath(path), os.path.abspath(self.folder))
        except ValueError:
            return os.path.abspath(path)

    def missing_images(self) -> list[Item]:
        """Items whose image file is not on disk."""
        return [item for item in self.items() if item.image is None or not self.image_path(item).is_file()]

    def persons(self, item_id: int) -> list[Person]:
        rows = self._run(
            f"SELECT {PERSON_COLUMNS} FROM persons WHERE item_id = ? ORDER BY idx",
            (item_id,),
        ).fetchall()
        return [person_record(row) for row in rows]

    def pairs(self, item_id: int | None = None) -> list[Pair]:
        """The pairs of one item (or of all), in image then file order."""
        with self._tx(write=False) as cur:
            return read_pairs(cur, item_id)

    def pair(self, pair_id: int) -> Pair:
        with self._tx(write=False) as cur:
            found = read_pairs(cur, None, pair_id=pair_id)
        if not found:
            raise ContactLabError(f"no pair {pair_id}", file=self.location)
        return found[0]

    def annotation(self, pair_id: int) -> PairAnnotation:
        return self.pair(pair_id).annotation

    def snapshot(self) -> Snapshot:
        """Everything but history and references, read in one transaction."""
        with paused_gc(), self._tx(write=False) as cur:
            items = [item_record(r) for r in cur.execute(
                f"SELECT {ITEM_COLUMNS} FROM items ORDER BY id")]
            persons: dict[int, list[Person]] = {}
            for row in cur.execute(
                f"SELECT {PERSON_COLUMNS} FROM persons ORDER BY item_id, idx"
            ):
                persons.setdefault(row[1], []).append(person_record(row))
            pairs: dict[int, list[Pair]] = {}
            for pair in read_pairs(cur, None, lazy_extra=True):
                pairs.setdefault(pair.item_id, []).append(pair)
            fits: dict[int, list[Fit]] = {}
            for row in cur.execute("SELECT * FROM fits WHERE kind = 'fit' ORDER BY id"):
                fit = fit_record(row)
                fits.setdefault(fit.pair_id, []).append(fit)
            last_reviewed = dict(cur.execute("SELECT pair_id, MAX(time) FROM reviews GROUP BY pair_id"))
            references: dict[int, list[Fit]] = {}
            for row in cur.execute("SELECT * FROM fits WHERE kind = 'reference' ORDER BY id"):
                fit = fit_record(row)
                references.setdefault(fit.pair_id, []).append(fit)
        return Snapshot(self.body_model, self.folder, items, persons, pairs, fits, last_reviewed, references)

    def fits(self, pair_id: int, kind: str | None = None) -> list[Fit]:
        """The pair's fits, oldest first; ``kind`` "fit" or "reference" filters."""
        sql = "SELECT * FROM fits WHERE pair_id = ?" + (" AND kind = ?" if kind else "") + " ORDER BY id"
        rows = self._run(sql, (pair_id, kind) if kind else (pair_id,)).fetchall()
        return [fit_record(row) for row in rows]

    def current_fit(self, pair_id: int, frame: int | None = None) -> Fit | None:
        """The pair's current fit (:func:`current_fit`) of ``frame`` (a video's frame; None: a still
        image's fit), or None before its first fit."""
        return current_fit(self.fits(pair_id, "fit"), frame)

    def frame_fits(self, pair_id: int) -> dict[int, Fit]:
        """The current fit of each frame of a video's pair that has one (:func:`current_frame_fits`)."""
        return current_frame_fits(self.fits(pair_id, "fit"))

    def reference_fit(self, pair_id: int, frame: int | None = None) -> Fit | None:
        """The pair's newest reference bodies (synthetic ground truth, imported bodies) of ``frame``, if any
        (None: the references of no frame); bodies of another model than the project's (CHI3D's SMPL-X in an
        Anny project) are kept for export but never posed."""
        references = [fit for fit in self.fits(pair_id, "reference")
                      if fit_frame(fit) == frame and fit.body_model == self.body_model]
        return references[-1] if references else None

    def all_fits(self, kind: str = "fit") -> list[Fit]:
        rows = self._run("SELECT * FROM fits WHERE kind = ? ORDER BY id", (kind,)).fetchall()
        return [fit_record(row) for row in rows]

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
        sql, args = f"SELECT {history.HISTORY_COLUMNS} FROM history WHERE id > ?", [after_id]
        if entity is not None:
            sql, args = sql + " AND entity = ?", args + [entity]
        if entity_id is not None:
            sql, args = sql + " AND entity_id = ?", args + [entity_id]
        rows = self._run(sql + " ORDER BY id", args).fetchall()
        return [history.history_entry(row) for row in rows]

    def undo_stack(self, pair_id: int) -> tuple[list[HistoryEntry], list[HistoryEntry]]:
        """(done, undone) edits of a pair, rebuilt from history: what undo and redo would act on.

        ``done[-1]`` is the next edit to :meth:`revert`, ``undone[-1]`` the next to :meth:`apply`.
        """
        return history.undo_stack(self.history(pair_id))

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
        change = history.restoring(entry, expected, target, force)
        return self._edit(action, entry.entity, entry.entity_id, change, ref=entry.id)

    # ------------------------------------------------------------ integrity

    def check(self) -> list[str]:
        """The full check of ``contactlab check``: SQLite's integrity and foreign-key checks, then every
        stored value read back (JSON, annotations, fit parameters). Returns the problems found."""
        if self._db.dialect == "sqlite":  # a server checks its own pages
            with self._db.whole() as connection:
                problems = full_check(connection)
            if problems:
                return problems
        else:
            problems = []
        try:
            snapshot = self.snapshot()
            for pairs in snapshot.pairs.values():
                for pair in pairs:
                    dict(pair.extra)  # a snapshot decodes extras lazily; the check reads every one
            self.history()
            for fits in snapshot.fits.values():
                for fit in fits:
                    _check_params(fit.params)
            self.all_fits("reference")
            for (text,) in self._run("SELECT measures FROM fit_measures"):
                loads(text)
        except ContactLabError as exc:
            problems.append(exc.message)
        return problems

    def backup(self, target: str | os.PathLike) -> None:
        """Write a consistent copy of the database to ``target`` (a new file) with SQLite's online backup."""
        from contactlab.atomic import atomic_path

        if self._db.dialect != "sqlite":
            raise ContactLabError("a server project is backed up by the server (pg_dump), or copied to a folder "
                                  "with `contactlab migrate`", file=self.location)
        target = Path(target)
        if target.exists():
            raise ContactLabError("already exists; choose a new file for the backup", file=target)
        with atomic_path(target) as tmp, self._db.whole() as connection:
            backup(connection, tmp)
            connection = connect(tmp, read_only=True)  # the copy must read back sound before it is renamed
            try:
                quick_check(connection, target, budget_s=None)
            finally:
                connection.close()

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

    def update_item(self, item_id: int, action: str = "item.update", **changes: Any) -> HistoryEntry:
        """Change an item's ``image``, ``width`` or ``height`` (one history row)."""
        unknown = set(changes) - {"image", "width", "height"}
        if unknown:
            raise ContactLabError(f"cannot change {sorted(unknown)} of an item")
        return self._edit(action, "item", item_id, lambda s: _require(s, "item", item_id) | changes)

    @contextlib.contextmanager
    def edits(self) -> Iterator[None]:
        """Group several edits into one transaction (all or nothing); each keeps its own history row."""
        with self._tx(write=True):
            yield

    def add_person(self, item_id: int, box: list[float] | None = None, keypoints: list | None = None,
                   layout: str | None = None, source: str | None = None, idx: int | None = None,
                   action: str = "person.add") -> Person:
        """Add a person to an image (``idx`` defaults to the next free id; ``action`` names the history row)."""
        with self._tx(write=True) as cur:
            if idx is None:
                idx = cur.execute("SELECT COALESCE(MAX(idx) + 1, 0) FROM persons WHERE item_id = ?",
                                  (item_id,)).fetchone()[0]
            state = {"item_id": item_id, "idx": idx, "box": box, "keypoints": keypoints, "layout": layout,
                     "source": source, "extra": {}}
            person_id = self._edit(action, "person", None, lambda _: state).entity_id
            return person_record(cur.execute(f"SELECT {PERSON_COLUMNS} FROM persons WHERE id = ?", (person_id,)).fetchone())

    def update_person(self, person_id: int, action: str = "person.update", **changes: Any) -> HistoryEntry:
        """Change a person's ``box``, ``keypoints``, ``layout`` or ``source``."""
        unknown = set(changes) - {"box", "keypoints", "layout", "source"}
        if unknown:
            raise ContactLabError(f"cannot change {sorted(unknown)} of a person")
        return self._edit(action, "person", person_id,
                          lambda s: _require(s, "person", person_id) | changes)

    def delete_person(self, person_id: int, action: str = "person.delete") -> HistoryEntry:
        """Delete a person (undoable: its history row keeps it); refused while a pair names it."""
        def delete(state: Any) -> None:
            state = _require(state, "person", person_id)
            for pair in self.pairs(state["item_id"]):
                if state["idx"] in (pair.annotation.person_a, pair.annotation.person_b):
                    raise ContactLabError(f"person {state['idx']} is in pair {pair.id}: delete the pair first",
                                          entry=person_id)

        return self._edit(action, "person", person_id, delete)

    def add_pair(self, item_id: int, annotation: PairAnnotation, extra: dict | None = None,
                 action: str = "pair.add") -> int:
        """Add a pair of persons of ``item_id``; returns the pair id (``action`` names the history row)."""
        self._check_annotation(annotation)
        with self._tx(write=True) as cur:
            ord_ = cur.execute("SELECT COALESCE(MAX(ord) + 1, 0) FROM pairs WHERE item_id = ?", (item_id,)).fetchone()[0]
            state = {"item_id": item_id, "ord": ord_, "review_status": "unreviewed",
                     "annotation": annotation.to_dict(), "extra": extra or {}}
            return self._edit(action, "pair", None, lambda _: state).entity_id

    def delete_pair(self, pair_id: int, action: str = "pair.delete") -> HistoryEntry:
        def delete(state: Any) -> None:
            _require(state, "pair", pair_id)

        return self._edit(action, "pair", pair_id, delete)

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

    def set_pair_extra(self, pair_id: int, key: str, value: Any, action: str = "pair.extra") -> HistoryEntry:
        """Set one key of the pair's ``extra`` (None removes it), e.g. the fit hint; undoable
        (``action`` names the history row: the window's own steps start with ``app: ``)."""
        def edit(state: Any) -> dict:
            state = _require(state, "pair", pair_id)
            extra = {k: v for k, v in dict(state["extra"]).items() if k != key}
            return state | {"extra": extra if value is None else extra | {key: value}}

        return self._edit(action, "pair", pair_id, edit)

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
        dumps(state["metrics"])  # refuses NaN before the transaction
        return self._edit("fit.add", "fit", None, lambda _: state).entity_id

    def fit_measures(self, fit_ids: list[int]) -> dict[tuple[int, str], tuple[str, dict]]:
        """The stored review measures of ``fit_ids`` (:mod:`contactlab.fit.measures`): (fit id, role) ->
        (state, measures JSON)."""
        ids = sorted({int(i) for i in fit_ids})
        if not ids:
            return {}
        marks = ", ".join("?" for _ in ids)
        rows = self._run(f"SELECT fit_id, role, state, measures FROM fit_measures WHERE fit_id IN ({marks})",
                         ids).fetchall()
        return {(row[0], row[1]): (row[2], loads(row[3])) for row in rows}

    def store_fit_measures(self, fit_id: int, role: str, state: str, measures: dict) -> None:
        """Keep a fit's review measures (``role`` "fit", or "start": the fitter's start before it) for
        ``state``, replacing older ones. Derived data, not an edit: no history row, nothing to undo
        (undoing the fit removes them with it)."""
        text = dumps(measures)  # refuses NaN before the transaction
        with self._tx(write=True) as cur:
            cur.execute("DELETE FROM fit_measures WHERE fit_id = ? AND role = ?", (fit_id, role))
            cur.execute("INSERT INTO fit_measures (fit_id, role, state, measures, created) SELECT id, ?, ?, ?, ?"
                        " FROM fits WHERE id = ?", (role, state, text, time.time(), fit_id))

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
            for pair in item.pairs:
                for fit in pair.fits:
                    _check_status(fit.kind, FIT_KINDS, "kind")
                    _check_params(fit.params)
        for item in batch.items:
            if item.image is not None and os.path.isabs(item.image):
                item.image = self.relative_path(item.image)
        stats = {"items": 0, "persons": 0, "pairs": 0}
        if self._db.dialect == "sqlite":  # a bulk write goes only into a database that passes the whole quick check
            with self._db.errors():
                quick_check(self._db.connection, self.db_path, budget_s=None)
        with paused_gc(), self._tx(write=True) as cur:
            for item in batch.items:
                try:
                    merge_item(cur, item, stats, self.folder, self.body_model)
                except (OverflowError, RecursionError, ValueError) as exc:
                    raise ContactLabError(f"cannot store this entry ({exc})", file=batch.source,
                                          entry=item.name) from None
                if progress:
                    progress(1)
            self._log(cur, "import", "project", None, None,
                      {"source": batch.source, "format": batch.format, **stats,
                       "missing_images": len(batch.missing_images)})
        return stats


# ---------------------------------------------------------------- helpers


_ACTING_AS: contextvars.ContextVar[str | None] = contextvars.ContextVar("contactlab_actor", default=None)


def default_actor() -> str:
    """Who edits when no ``actor`` is given: ``--user`` (:func:`acting_as`), else ``CONTACTLAB_USER``, else the login name."""
    name = _ACTING_AS.get() or os.environ.get("CONTACTLAB_USER")
    if name:
        return name
    try:
        return getpass.getuser()
    except (KeyError, OSError):
        return "unknown"


@contextlib.contextmanager
def acting_as(user: str | None) -> Iterator[None]:
    """Attribute the edits of projects opened inside the block to ``user`` (None: leave the default)."""
    if user is not None and not user.strip():
        raise ContactLabError("an annotator name cannot be empty", field="--user")
    token = _ACTING_AS.set(user.strip() if user else None)
    try:
        yield
    finally:
        _ACTING_AS.reset(token)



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

