"""The SQLite connection of an open project and its transactions, in one place.

:func:`connect` opens the database file with the settings every write
relies on (WAL, ``synchronous=FULL``, a long busy timeout, foreign keys);
:class:`Database` guards the connection with a lock so that threads can
share it, and :meth:`Database.transaction` is the only place a transaction
begins, commits or rolls back.
"""

from __future__ import annotations

import contextlib
import sqlite3
import threading
from pathlib import Path
from typing import Iterator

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
    """One connection, shared by threads; nested transactions join the outer one."""

    def __init__(self, connection: sqlite3.Connection) -> None:
        self.connection = connection
        self._lock = threading.RLock()
        self._depth = 0

    def close(self) -> None:
        self.connection.close()

    @contextlib.contextmanager
    def transaction(self, write: bool) -> Iterator[sqlite3.Cursor]:
        """One transaction (IMMEDIATE for writes, so writers queue instead of failing)."""
        with self._lock:
            if self._depth:
                self._depth += 1
                try:
                    yield self.connection.cursor()
                finally:
                    self._depth -= 1
                return
            self.connection.execute("BEGIN IMMEDIATE" if write else "BEGIN")
            self._depth = 1
            try:
                yield self.connection.cursor()
            except BaseException:
                self.connection.execute("ROLLBACK")
                raise
            else:
                self.connection.execute("COMMIT")
            finally:
                self._depth = 0

    def run(self, sql: str, args: tuple | list = ()) -> Rows:
        """One read statement under the connection lock (safe from several threads)."""
        with self._lock:
            return Rows(self.connection.execute(sql, args).fetchall())
