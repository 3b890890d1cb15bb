"""The database schema: its version, the migrations that build it, and the one function that runs them.

A project database carries its schema version in ``PRAGMA user_version``.
``MIGRATIONS[n]`` takes a database of version ``n - 1`` to ``n``; opening an
older project upgrades it step by step, a newer one is refused.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

from contactlab.errors import ContactLabError

DB_NAME = "contactlab.db"
SCHEMA_VERSION = 2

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


def schema_version(connection: sqlite3.Connection) -> int:
    return int(connection.execute("PRAGMA user_version").fetchone()[0])


def migrate(connection: sqlite3.Connection, folder: Path, initial_meta: dict | None = None,
            target: int = SCHEMA_VERSION) -> None:
    """Bring the schema up to ``target`` (each step in its own transaction)."""
    version = schema_version(connection)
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
            if schema_version(connection) >= step:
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
