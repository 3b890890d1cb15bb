"""The database connection of an open project and its transactions, in one place.

:class:`Database` is the small interface every store module talks to: it
guards one connection with a lock so that threads can share it,
:meth:`Database.transaction` is the only place a transaction begins,
commits or rolls back, and the few things SQL dialects disagree on (the
schema version, DDL, new ids, notifications) are its methods. This module
is the SQLite back end (:func:`connect`, :class:`Database`);
:mod:`.postgres` is the PostgreSQL one (:class:`~.postgres.PostgresDatabase`).
"""

from __future__ import annotations

import contextlib
import sqlite3
import threading
from pathlib import Path
from typing import Any, Iterator

from contactlab.errors import ContactLabError

BUSY_TIMEOUT_S = 60


class Rows(list):
    """Fetched rows with the cursor methods the readers use."""

    def fetchall(self) -> "Rows":
        return self

    def fetchone(self) -> tuple | None:
        return self[0] if self else None


def connect(path: Path) -> sqlite3.Connection:
    """Open ``path`` in WAL mode with full fsync and a 60 s wait for the write lock."""
    connection = sqlite3.connect(path, isolation_level=None, check_same_thread=False, timeout=BUSY_TIMEOUT_S)
    connection.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_S * 1000}")
    mode = connection.execute("PRAGMA journal_mode = WAL").fetchone()[0]
    if mode.lower() != "wal":
        raise ContactLabError(f"the database cannot use WAL mode (got {mode})", file=path)
    connection.execute("PRAGMA synchronous = FULL")
    connection.execute("PRAGMA foreign_keys = ON")
    return connection


class Database:
    """One SQLite connection, shared by threads; nested transactions join the outer one."""

    dialect = "sqlite"
    integrity_errors: tuple[type[BaseException], ...] = (sqlite3.IntegrityError,)
    database_errors: tuple[type[BaseException], ...] = (sqlite3.DatabaseError,)

    def __init__(self, connection: Any) -> None:
        self.connection = connection
        self._lock = threading.RLock()
        self._depth = 0

    def close(self) -> None:
        self.connection.close()

    def __enter__(self) -> "Database":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- transactions

    def _begin(self, write: bool) -> None:
        self.connection.execute("BEGIN IMMEDIATE" if write else "BEGIN")

    def _end(self, commit: bool) -> None:
        self.connection.execute("COMMIT" if commit else "ROLLBACK")

    def cursor(self) -> Any:
        return self.connection.cursor()

    @contextlib.contextmanager
    def transaction(self, write: bool) -> Iterator[Any]:
        """One transaction (writes take the project's write lock first, so writers queue instead of failing)."""
        with self._lock:
            if self._depth:
                self._depth += 1
                try:
                    yield self.cursor()
                finally:
                    self._depth -= 1
                return
            self._begin(write)
            self._depth = 1
            try:
                yield self.cursor()
            except BaseException:
                self._end(commit=False)
                raise
            else:
                self._end(commit=True)
            finally:
                self._depth = 0

    def run(self, sql: str, args: tuple | list = ()) -> Rows:
        """One read statement under the connection lock (safe from several threads)."""
        with self._lock:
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
