"""The database schema: its version, the migrations that build it, and the one function that runs them.

A project database carries its schema version (SQLite: ``PRAGMA
user_version``; PostgreSQL: the table ``contactlab_schema``).
``MIGRATIONS[n]`` takes a database of version ``n - 1`` to ``n``; opening an
older project upgrades it step by step, a newer one is refused. The
statements are written in SQLite's dialect; each back end's
:meth:`~.connection.Database.schema_sql` says how it runs them.
"""

from __future__ import annotations

from typing import Any

from contactlab.errors import ContactLabError

DB_NAME = "contactlab.db"
SCHEMA_VERSION = 4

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
    # Teams: who annotates which item; the second annotator's own version of a double-annotated pair.
    3: [
        """CREATE TABLE assignments (
            item_id INTEGER NOT NULL REFERENCES items(id) ON DELETE CASCADE, annotator TEXT NOT NULL,
            role TEXT NOT NULL DEFAULT 'primary', created REAL NOT NULL, PRIMARY KEY (item_id, annotator))""",
        """CREATE TABLE pair_versions (
            id INTEGER PRIMARY KEY, pair_id INTEGER NOT NULL REFERENCES pairs(id) ON DELETE CASCADE,
            annotator TEXT NOT NULL, annotation TEXT NOT NULL, created REAL NOT NULL, updated REAL NOT NULL,
            UNIQUE (pair_id, annotator))""",
        "CREATE INDEX assignments_annotator ON assignments(annotator)",
    ],
    # A fit's review measures (contactlab.fit.measures), made with the fit: derived data, no history.
    4: [
        """CREATE TABLE fit_measures (
            fit_id INTEGER NOT NULL REFERENCES fits(id) ON DELETE CASCADE, role TEXT NOT NULL,
            state TEXT NOT NULL, measures TEXT NOT NULL, created REAL NOT NULL, PRIMARY KEY (fit_id, role))""",
    ],
}


def check_version(db: Any, location: Any) -> None:
    """For a read-only project: refuse a schema this ContactLab does not read as it is."""
    version = db.schema_version()
    if version != SCHEMA_VERSION:
        raise ContactLabError(f"the read-only project has schema {version}; this ContactLab reads schema "
                              f"{SCHEMA_VERSION} and cannot upgrade a project it may not write", file=location)


def migrate(db: Any, location: Any, initial_meta: dict | None = None, target: int = SCHEMA_VERSION) -> None:
    """Bring the schema of ``db`` (a :class:`~.connection.Database`) up to ``target``, each step in its own transaction."""
    version = db.schema_version()
    if version < 0:
        raise ContactLabError(f"the database has schema version {version}, which no ContactLab writes; "
                              "it is damaged or not a ContactLab project", file=location)
    if version > SCHEMA_VERSION:
        raise ContactLabError(
            f"the project was written by a newer ContactLab (schema {version}, this one reads up to "
            f"{SCHEMA_VERSION}); upgrade ContactLab to open it",
            file=location,
        )
    if version == 0 and initial_meta is None:
        raise ContactLabError("the database is not a ContactLab project", file=location)
    if version == 0 and not db.is_empty():
        raise ContactLabError("the database holds tables of another program, not a ContactLab project; "
                              "use an empty database", file=location)
    for step in range(version + 1, target + 1):
        with db.transaction(write=True) as cur:
            if db.schema_version() >= step:
                continue  # another process migrated meanwhile
            for sql in MIGRATIONS[step]:
                for statement in db.schema_sql(sql):
                    cur.execute(statement)
            if step == 1:
                cur.executemany("INSERT INTO meta (key, value) VALUES (?, ?)", sorted(initial_meta.items()))
            db.set_schema_version(cur, step)
