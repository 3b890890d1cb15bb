"""The database connection of an open project and its transactions, in one place.

:class:`Database` is the small interface every store module talks to: it
guards one connection with a lock so that threads can share it,
:meth:`Database.transaction` is the only place a transaction begins,
commits or rolls back, and the few things SQL dialects disagree on (the
schema version, DDL, new ids, notifications) are its methods. This module
is the SQLite back end: :func:`connect` opens the database file with the
settings every write relies on (WAL, ``synchronous=FULL``, a long busy
timeout, foreign keys), or read-only when the folder or file cannot be
written. Every SQLite error leaves here as one
:class:`~contactlab.errors.ContactLabError` naming the database file and
the cause (a full disk, a damaged page, a read-only file). The integrity
checks (:func:`quick_check`, :func:`full_check`) and the online backup
(:func:`backup`) live here too. :mod:`.postgres` is the PostgreSQL back end
(:class:`~.postgres.PostgresDatabase`).
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
import threading
import time
import urllib.parse
from pathlib import Path
from typing import Any, Iterator

from contactlab.errors import ContactLabError

BUSY_TIMEOUT_S = 60
QUICK_CHECK_BUDGET_S = 0.15  # the open-time check stops here on a huge database (``contactlab check`` does it all)


class Rows(list):
    """Fetched rows with the cursor methods the readers use."""

    def fetchall(self) -> "Rows":
        return self

    def fetchone(self) -> tuple | None:
        return self[0] if self else None


def connect(path: Path, *, read_only: bool = False) -> sqlite3.Connection:
    """Open ``path`` in WAL mode with full fsync and a 60 s wait for the write lock (or read-only)."""
    if read_only:
        return _connect_read_only(path)
    connection = sqlite3.connect(path, isolation_level=None, check_same_thread=False, timeout=BUSY_TIMEOUT_S)
    connection.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_S * 1000}")
    mode = connection.execute("PRAGMA journal_mode = WAL").fetchone()[0]
    if mode.lower() != "wal":
        raise ContactLabError(f"the database cannot use WAL mode (got {mode})", file=path)
    connection.execute("PRAGMA synchronous = FULL")
    connection.execute("PRAGMA foreign_keys = ON")
    return connection


def _connect_read_only(path: Path) -> sqlite3.Connection:
    """A read-only connection; in a folder nobody can write, the database is opened as immutable."""
    uri = "file:" + urllib.parse.quote(os.path.abspath(path))
    for query in ("?mode=ro", "?immutable=1"):
        connection = sqlite3.connect(uri + query, uri=True, isolation_level=None, check_same_thread=False,
                                     timeout=BUSY_TIMEOUT_S)
        try:
            connection.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()
            return connection
        except sqlite3.OperationalError:
            connection.close()
    raise ContactLabError("the project database cannot be opened, not even read-only", file=path)


def writable(path: Path) -> bool:
    """True when the database file and its folder (for the -wal and -shm files) can be written."""
    return os.access(path, os.W_OK) and os.access(path.parent, os.W_OK | os.X_OK)


def quick_check(connection: sqlite3.Connection, path: Path, budget_s: float | None = QUICK_CHECK_BUDGET_S) -> None:
    """SQLite's ``quick_check`` (page and b-tree structure), stopped after ``budget_s`` if given.

    Raises ContactLabError naming the file when it finds damage.
    """
    deadline = None if budget_s is None else time.perf_counter() + budget_s
    if deadline is not None:
        connection.set_progress_handler(lambda: int(time.perf_counter() > deadline), 10_000)
    try:
        rows = connection.execute("PRAGMA quick_check(20)").fetchall()
    except sqlite3.OperationalError as exc:
        if "interrupt" in str(exc):
            return  # out of time: what was read so far is sound
        raise _damaged(path, str(exc)) from None
    except sqlite3.DatabaseError as exc:
        raise _damaged(path, str(exc)) from None
    finally:
        connection.set_progress_handler(None, 0)
    problems = [row[0] for row in rows if row[0] != "ok"]
    if problems:
        raise _damaged(path, "; ".join(problems[:3]) + (" ..." if len(problems) > 3 else ""))


def full_check(connection: sqlite3.Connection) -> list[str]:
    """Every problem ``integrity_check`` and ``foreign_key_check`` find (empty when sound)."""
    try:
        problems = [row[0] for row in connection.execute("PRAGMA integrity_check(100)") if row[0] != "ok"]
        problems += [f"table {row[0]} row {row[1]} points to a missing {row[2]} row"
                     for row in connection.execute("PRAGMA foreign_key_check")]
    except sqlite3.DatabaseError as exc:
        problems = [str(exc)]
    return problems


def backup(connection: sqlite3.Connection, target: Path) -> None:
    """Copy the database into ``target`` with SQLite's online backup (safe while others write)."""
    destination = sqlite3.connect(target)
    try:
        connection.backup(destination, pages=1024)
        destination.execute("PRAGMA journal_mode = DELETE")
    finally:
        destination.close()


def _damaged(path: Path, detail: str) -> ContactLabError:
    return ContactLabError(f"the project database is damaged ({detail}); nothing was written. "
                           "Run `contactlab check` on it and restore a backup", file=path)


def database_error(path: Path, exc: sqlite3.Error) -> ContactLabError:
    """The one-line error for an SQLite failure, its cause in plain words."""
    text = str(exc)
    if "malformed" in text or "not a database" in text or "decode" in text:
        return _damaged(path, text)
    if "readonly" in text or "read-only" in text:
        return ContactLabError("the project is read-only (open it where you may write to change it)", file=path)
    if "full" in text:
        return ContactLabError(f"the disk is full ({text}); nothing was written", file=path)
    return ContactLabError(f"the project database failed ({text})", file=path)


class Database:
    """One SQLite connection, shared by threads; nested transactions join the outer one.

    An SQLite error in a transaction or a read becomes a ContactLabError
    naming ``path`` (IntegrityError is left to the callers, who name the entity).
    """

    dialect = "sqlite"
    integrity_errors: tuple[type[BaseException], ...] = (sqlite3.IntegrityError,)
    database_errors: tuple[type[BaseException], ...] = (sqlite3.DatabaseError,)

    def __init__(self, connection: Any, path: Any = None, *, read_only: bool = False) -> None:
        self.connection = connection
        self.path = path
        self.read_only = read_only
        self._lock = threading.RLock()
        self._depth = 0

    def close(self) -> None:
        self.connection.close()

    def __enter__(self) -> "Database":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- transactions

    def _begin(self, write: bool, entity: tuple[str, int] | None = None) -> None:
        """Begin; a write takes the project's write lock (``entity``: a server back end may lock only that one)."""
        self.connection.execute("BEGIN IMMEDIATE" if write else "BEGIN")

    def cursor(self) -> Any:
        return self.connection.cursor()

    @contextlib.contextmanager
    def transaction(self, write: bool, entity: tuple[str, int] | None = None) -> Iterator[Any]:
        """One transaction (writes take the project's write lock first, so writers queue instead of failing).

        ``entity`` (kind, id): the transaction reads and writes only that entity (and logs it), so a back
        end may let edits of other entities run meanwhile (see :mod:`.postgres`)."""
        with self._lock:
            if self._depth:
                self._depth += 1
                try:
                    yield self.cursor()
                finally:
                    self._depth -= 1
                return
            if write and self.read_only:
                raise ContactLabError("the project is read-only (open it where you may write to change it)",
                                      file=self.path)
            with self.errors():
                self._begin(write, entity)
            self._depth = 1
            try:
                with self.errors():
                    yield self.cursor()
                    self._end(commit=True)
            except BaseException:
                self._end(commit=False)
                raise
            finally:
                self._depth = 0

    def _end(self, commit: bool) -> None:
        if commit:
            self.connection.execute("COMMIT")
            return
        # Roll back if a transaction is still open (SQLite may have ended it itself, e.g. on a full disk).
        if self.connection.in_transaction:
            with contextlib.suppress(sqlite3.Error):
                self.connection.execute("ROLLBACK")

    @contextlib.contextmanager
    def errors(self) -> Iterator[None]:
        """SQLite errors (but IntegrityError) as one ContactLabError naming the database."""
        try:
            yield
        except sqlite3.IntegrityError:
            raise
        except sqlite3.Error as exc:
            raise database_error(self.path, exc) from None

    @contextlib.contextmanager
    def whole(self) -> Iterator[sqlite3.Connection]:
        """The connection, locked, for a whole-database operation outside a transaction (check, backup)."""
        with self._lock, self.errors():
            yield self.connection

    def run(self, sql: str, args: tuple | list = ()) -> Rows:
        """One read statement under the connection lock (safe from several threads)."""
        with self._lock, self.errors():
            return Rows(self.connection.execute(sql, args).fetchall())

    # ---- what the dialects disagree on

    def schema_version(self) -> int:
        return int(self.run("PRAGMA user_version")[0][0])

    def set_schema_version(self, cur: Any, version: int) -> None:
        cur.execute(f"PRAGMA user_version = {int(version)}")

    def schema_sql(self, sql: str) -> list[str]:
        """The statements that run one migration statement (written in SQLite's dialect) here."""
        return [sql]

    def is_empty(self) -> bool:
        """True when the database holds no table at all (a new file, an empty server database)."""
        return not self.run("SELECT name FROM sqlite_master WHERE type = 'table'")

    def columns(self, table: str) -> list[str]:
        """The columns of ``table`` in their order."""
        return [row[1] for row in self.run(f"PRAGMA table_info({table})")]

    def notify(self, cur: Any, history_id: int) -> None:
        """Tell other sessions that history row ``history_id`` was written (SQLite: they poll)."""

    def reset_ids(self, cur: Any) -> None:
        """After rows were copied in with their ids, let new rows continue after them (SQLite does so itself)."""
