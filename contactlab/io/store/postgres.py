"""The PostgreSQL back end of the project store: a project that is a URL, ``postgresql://host/db``.

A team shares one project on a PostgreSQL server. The URL names the server
and the database (any libpq form: ``postgresql://host/db``,
``postgresql://host:5433/db``, ``postgresql:///db?host=/run/sock``); the
user name and password come from libpq's environment variables
(``PGUSER``, ``PGPASSWORD``, ...) or its password file (``~/.pgpass``), so
a URL holding a password is refused: nothing secret is ever stored in a
project, the app's settings or the shell history.

:class:`PostgresDatabase` is the same :class:`~.connection.Database` the
SQLite back end is, so that every store module runs unchanged SQL:

- ``?`` placeholders become ``%s``; an ``INSERT`` into a table with an
  ``id`` gets ``RETURNING id`` so ``cursor.lastrowid`` works; constraint
  violations raise :class:`sqlite3.IntegrityError` (the one exception the
  store modules catch on both back ends);
- the DDL of :data:`~.schema.MIGRATIONS` is translated (``REAL`` is
  ``DOUBLE PRECISION``, ids are ``BIGINT`` filled from a sequence by a
  trigger when inserted as NULL, as SQLite does), and two helper functions
  (``contactlab_fill_id``, ``json_patch``) are created with the first step;
- the schema version lives in the table ``contactlab_schema``;
- a write transaction takes the project's transaction-level advisory lock
  first, so writers queue exactly like SQLite's ``BEGIN IMMEDIATE`` and a
  read-modify-write edit never loses a concurrent one; a read transaction
  is ``REPEATABLE READ READ ONLY`` (one consistent snapshot);
- an edit of one entity (``transaction(write, entity=(kind, id))``: one
  pair, version, item, person or fit, as ``Project._edit`` does) takes that
  lock *shared* and a lock of its entity, so edits of different pairs run
  side by side while any other writer still runs alone (so history ids
  of such edits may commit out of order: :mod:`.watch` looks for a skipped
  id again);
- every history row is announced with ``NOTIFY contactlab, '<id>'``, sent
  with the commit (:class:`Listener` waits for them).
"""

from __future__ import annotations

import functools
import re
import sqlite3
from typing import Any, Iterator

from contactlab.errors import ContactLabError
from contactlab.io.store.connection import Database, Rows

URL_SCHEMES = ("postgresql://", "postgres://")
NOTIFY_CHANNEL = "contactlab"
CONNECT_TIMEOUT_S = 10
# pg_advisory_xact_lock key of a project's write lock ("CLab"), and the base of the keys of its entities'
# locks (the kind's number above bit 40, the id below).
WRITE_LOCK_KEY = 0x434C6162
ENTITY_LOCK_BASE = 0x434C << 48
ENTITY_KINDS = ("item", "person", "pair", "fit", "version")
ID_TABLES = ("items", "persons", "pairs", "history", "reviews", "fits", "pair_versions")
PROJECT_TABLES = ("fit_measures", "pair_versions", "assignments", "correspondences", "reviews", "fits", "pairs", "persons", "items",
                  "history", "meta", "contactlab_schema")

_FUNCTIONS = [
    """CREATE OR REPLACE FUNCTION contactlab_fill_id() RETURNS trigger LANGUAGE plpgsql AS $$
    BEGIN
        IF NEW.id IS NULL THEN NEW.id := nextval(TG_TABLE_NAME || '_id_seq'); END IF;
        RETURN NEW;
    END $$""",
    # SQLite's json_patch (RFC 7396 merge patch) on JSON text, as batches.py uses it.
    """CREATE OR REPLACE FUNCTION json_patch(target text, patch text) RETURNS text LANGUAGE plpgsql
    IMMUTABLE AS $$
    DECLARE
        result jsonb := COALESCE(target, 'null')::jsonb;
        change jsonb := COALESCE(patch, 'null')::jsonb;
        k text;
        v jsonb;
    BEGIN
        IF jsonb_typeof(change) IS DISTINCT FROM 'object' THEN RETURN change::text; END IF;
        IF jsonb_typeof(result) IS DISTINCT FROM 'object' THEN result := '{}'::jsonb; END IF;
        FOR k, v IN SELECT * FROM jsonb_each(change) LOOP
            IF jsonb_typeof(v) = 'null' THEN
                result := result - k;
            ELSE
                result := jsonb_set(result, ARRAY[k], json_patch((result -> k)::text, v::text)::jsonb);
            END IF;
        END LOOP;
        RETURN result::text;
    END $$""",
]


def is_url(location: Any) -> bool:
    """True when ``location`` names a PostgreSQL project rather than a folder."""
    return isinstance(location, str) and location.startswith(URL_SCHEMES)


def _psycopg():
    try:
        import psycopg
    except ImportError:
        raise ContactLabError("PostgreSQL projects need psycopg 3: pip install 'psycopg[binary]'") from None
    return psycopg


def check_url(url: str) -> None:
    """Refuse a URL that carries a password (it belongs in PGPASSWORD or ~/.pgpass)."""
    from psycopg.conninfo import conninfo_to_dict

    try:
        params = conninfo_to_dict(url)
    except _psycopg().ProgrammingError as exc:
        raise ContactLabError(f"not a PostgreSQL URL ({_one_line(exc)})", file=url) from None
    if params.get("password"):
        raise ContactLabError("the URL holds a password; put it in PGPASSWORD or ~/.pgpass instead "
                              "(a project never stores credentials)", file=redacted(url))
    if not params.get("dbname"):
        raise ContactLabError("the URL names no database (postgresql://host/DATABASE)", file=url)


def redacted(url: str) -> str:
    """``url`` without a password, for messages."""
    return re.sub(r"^(postgres(?:ql)?://[^:/@]*):[^@]*@", r"\1:***@", url)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _connection_error(url: str, exc: BaseException) -> ContactLabError:
    """One clear line for a failed connection: unreachable server, refused login, missing database."""
    text = _one_line(exc)
    user = re.search(r'for user "([^"]+)"', text)
    if "password authentication failed" in text:
        message = (f"the PostgreSQL server refused the password of user {user.group(1) if user else '?'}; "
                   "set PGPASSWORD or add the server to ~/.pgpass")
    elif "no password supplied" in text:
        message = "the PostgreSQL server asks for a password; set PGPASSWORD or add the server to ~/.pgpass"
    elif re.search(r'database "[^"]+" does not exist', text):
        message = "the database does not exist on the PostgreSQL server (an administrator creates it: createdb NAME)"
    elif "authentication failed" in text or "no pg_hba.conf entry" in text:
        message = f"the PostgreSQL server refused the login ({text.split('FATAL:')[-1].strip()})"
    else:
        reason = text.split("failed:")[-1].split(" Is the server")[0].strip()
        message = f"cannot reach the PostgreSQL server ({reason})"
    return ContactLabError(message, file=redacted(url))


def connect(url: str) -> Any:
    """A psycopg connection to ``url`` in autocommit mode (transactions are begun explicitly)."""
    psycopg = _psycopg()
    check_url(url)
    try:
        return psycopg.connect(url, autocommit=True, connect_timeout=CONNECT_TIMEOUT_S,
                               application_name="contactlab")
    except psycopg.OperationalError as exc:
        raise _connection_error(url, exc) from None


@functools.lru_cache(maxsize=512)
def _translate(sql: str) -> tuple[str, bool]:
    """SQLite-style SQL to psycopg's: placeholders, and whether ``RETURNING id`` was added."""
    text = sql.replace("%", "%%").replace("?", "%s")
    returning = bool(re.match(rf"\s*INSERT INTO ({'|'.join(ID_TABLES)})\b", text)) and "RETURNING" not in text
    return (text + " RETURNING id" if returning else text), returning


class Cursor:
    """A psycopg cursor that takes the store's SQLite-style statements."""

    def __init__(self, cursor: Any, location: str = "") -> None:
        self._cursor = cursor
        self._location = location
        self.lastrowid: int | None = None

    def execute(self, sql: str, args: tuple | list = ()) -> "Cursor":
        statement, returning = _translate(sql)
        psycopg = _psycopg()
        try:
            self._cursor.execute(statement, tuple(args))
        except psycopg.IntegrityError as exc:
            raise sqlite3.IntegrityError(_one_line(exc)) from exc
        except psycopg.OperationalError as exc:
            if not self._cursor.connection.broken:
                raise
            raise ContactLabError(f"lost the connection to the PostgreSQL server ({_one_line(exc)})",
                                  file=self._location) from None
        if returning:
            row = self._cursor.fetchone()
            self.lastrowid = None if row is None else row[0]
        return self

    def executemany(self, sql: str, rows: Any) -> None:
        rows = [tuple(row) for row in rows]
        if not rows:
            return
        try:
            self._cursor.executemany(_translate(sql)[0].removesuffix(" RETURNING id"), rows)
        except _psycopg().IntegrityError as exc:
            raise sqlite3.IntegrityError(_one_line(exc)) from exc

    def fetchone(self) -> tuple | None:
        return self._cursor.fetchone()

    def fetchall(self) -> list[tuple]:
        return self._cursor.fetchall()

    def __iter__(self) -> Iterator[tuple]:
        return iter(self._cursor)


class PostgresDatabase(Database):
    """The store's :class:`~.connection.Database` on a PostgreSQL server."""

    dialect = "postgresql"

    def __init__(self, url: str) -> None:
        super().__init__(connect(url), redacted(url))
        self.url = url
        psycopg = _psycopg()
        self.integrity_errors = (sqlite3.IntegrityError, psycopg.IntegrityError)
        self.database_errors = (psycopg.DatabaseError,)

    def _reconnected(self, action):
        """Run ``action`` (nothing begun yet); when the server dropped the connection, reconnect once and rerun."""
        psycopg = _psycopg()
        try:
            return action()
        except psycopg.OperationalError:
            if not self.connection.broken and not self.connection.closed:
                raise
        self.connection = connect(self.url)
        return action()

    def _begin(self, write: bool, entity: tuple[str, int] | None = None) -> None:
        # Keys are integers made here, so the statements can be sent in one round trip (no parameters).
        self._notifies: list[int] = []
        if not write:
            statement = "BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY"
        elif entity is None or entity[0] not in ENTITY_KINDS:
            statement = f"BEGIN ISOLATION LEVEL READ COMMITTED; SELECT pg_advisory_xact_lock({WRITE_LOCK_KEY})"
        else:
            key = ENTITY_LOCK_BASE + (ENTITY_KINDS.index(entity[0]) << 40) + int(entity[1])
            statement = (f"BEGIN ISOLATION LEVEL READ COMMITTED; "
                         f"SELECT pg_advisory_xact_lock_shared({WRITE_LOCK_KEY}), pg_advisory_xact_lock({key})")
        self._reconnected(lambda: self.connection.execute(statement))

    def _end(self, commit: bool) -> None:
        psycopg = _psycopg()
        notifies, self._notifies = getattr(self, "_notifies", []), []
        announce = "".join(f"SELECT pg_notify('{NOTIFY_CHANNEL}', '{int(i)}'); " for i in notifies)
        try:
            self.connection.execute(announce + "COMMIT" if commit else "ROLLBACK")
        except psycopg.OperationalError as exc:
            if commit:
                raise ContactLabError(f"lost the connection to the PostgreSQL server; the last edit was not saved "
                                      f"({_one_line(exc)})", file=redacted(self.url)) from None
            # a rollback on a dropped connection: the server already discarded the transaction

    def cursor(self) -> Cursor:
        return Cursor(self.connection.cursor(), redacted(self.url))

    def run(self, sql: str, args: tuple | list = ()) -> Rows:
        with self._lock:
            if self._depth:
                return Rows(self.cursor().execute(sql, args).fetchall())
            return self._reconnected(lambda: Rows(self.cursor().execute(sql, args).fetchall()))

    def schema_version(self) -> int:
        if self.run("SELECT to_regclass('contactlab_schema')")[0][0] is None:
            return 0
        row = self.run("SELECT MAX(version) FROM contactlab_schema").fetchone()
        return int(row[0] or 0)

    def set_schema_version(self, cur: Any, version: int) -> None:
        cur.execute("CREATE TABLE IF NOT EXISTS contactlab_schema (version INTEGER NOT NULL)")
        cur.execute("DELETE FROM contactlab_schema")
        cur.execute("INSERT INTO contactlab_schema (version) VALUES (?)", (int(version),))

    def schema_sql(self, sql: str) -> list[str]:
        text = re.sub(r"\bINTEGER PRIMARY KEY( AUTOINCREMENT)?", "BIGINT PRIMARY KEY", sql)
        text = re.sub(r"\bINTEGER\b", "BIGINT", text)
        text = re.sub(r"\bREAL\b", "DOUBLE PRECISION", text)
        statements = list(_FUNCTIONS) if re.match(r"\s*CREATE TABLE meta\b", sql) else []
        statements.append(text)
        table = re.match(r"\s*CREATE TABLE (\w+) \(\s*id BIGINT PRIMARY KEY", text)
        if table:
            name = table.group(1)
            statements += [
                f"CREATE SEQUENCE {name}_id_seq OWNED BY {name}.id",
                f"ALTER TABLE {name} ALTER COLUMN id SET DEFAULT nextval('{name}_id_seq')",
                f"CREATE TRIGGER {name}_fill_id BEFORE INSERT ON {name} FOR EACH ROW EXECUTE FUNCTION contactlab_fill_id()",
            ]
        return statements

    def is_empty(self) -> bool:
        return not self.run("SELECT tablename FROM pg_tables WHERE schemaname = current_schema()")

    def columns(self, table: str) -> list[str]:
        return [row[0] for row in self.run(
            "SELECT column_name FROM information_schema.columns WHERE table_schema = current_schema()"
            " AND table_name = ? ORDER BY ordinal_position", (table,))]

    def notify(self, cur: Any, history_id: int) -> None:
        self._notifies.append(int(history_id))  # sent with the COMMIT (one round trip)

    def reset_ids(self, cur: Any) -> None:
        for table in ID_TABLES:
            top = cur.execute(f"SELECT MAX(id) FROM {table}").fetchone()[0]
            cur.execute("SELECT setval(?, ?, ?)", (f"{table}_id_seq", max(top or 1, 1), top is not None))


def drop_project(url: str) -> None:
    """Remove a ContactLab project's tables and functions from a database (a new project whose import failed)."""
    db = PostgresDatabase(url)
    try:
        with db.transaction(write=True) as cur:
            for table in PROJECT_TABLES:
                cur.execute(f"DROP TABLE IF EXISTS {table} CASCADE")
            cur.execute("DROP FUNCTION IF EXISTS contactlab_fill_id() CASCADE")
            cur.execute("DROP FUNCTION IF EXISTS json_patch(text, text)")
    finally:
        db.close()


class Listener:
    """A connection of its own that LISTENs for the project's history notifications."""

    def __init__(self, url: str) -> None:
        self.connection = connect(url)
        self.connection.execute(f"LISTEN {NOTIFY_CHANNEL}")

    def wait(self, timeout: float) -> list[int]:
        """History ids announced within ``timeout`` seconds (returns at the first one; maybe none)."""
        ids = [int(n.payload) for n in self.connection.notifies(timeout=timeout, stop_after=1)]
        ids += [int(n.payload) for n in self.connection.notifies(timeout=0)]  # the rest already queued
        return ids

    def close(self) -> None:
        self.connection.close()
