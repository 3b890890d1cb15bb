"""A project on a PostgreSQL server: bad servers and databases give one clear line and write nothing."""

from __future__ import annotations

import subprocess
import sys

import pytest

from contactlab.errors import ContactLabError
from contactlab.io.store import Project
from contactlab.io.store.postgres import PostgresDatabase


def _cli(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    import os

    return subprocess.run([sys.executable, "-m", "contactlab", *args], capture_output=True, text=True,
                          timeout=300, env=dict(os.environ, **(env or {})))


def _one_error_line(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 1, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("contactlab: error:"), result.stderr
    return lines[0]


def _tables(pg_server, database: str) -> list[str]:
    import psycopg

    with psycopg.connect(pg_server.url(database)) as connection:
        return sorted(r[0] for r in connection.execute(
            "SELECT tablename FROM pg_tables WHERE schemaname = 'public'"))


def test_unreachable_server(tmp_path):
    url = f"postgresql:///team?host={tmp_path}"  # no server listens on this socket folder
    with pytest.raises(ContactLabError, match="cannot reach the PostgreSQL server"):
        Project.open(url)
    line = _one_error_line(_cli("status", url))
    assert "cannot reach the PostgreSQL server" in line
    line = _one_error_line(_cli("import", url, str(tmp_path), "--format", "images"))
    assert "cannot reach" in line


def test_wrong_or_missing_password(pg_server, tmp_path):
    url = pg_server.url("postgres", user="annotator_pw")
    no_file = str(tmp_path / "no-pgpass")
    line = _one_error_line(_cli("status", url, env={"PGPASSWORD": "wrong", "PGPASSFILE": no_file}))
    assert "refused the password of user annotator_pw" in line and "wrong" not in line
    line = _one_error_line(_cli("status", url, env={"PGPASSFILE": no_file, "PGPASSWORD": ""}))
    assert "asks for a password" in line
    with pytest.raises(ContactLabError, match="holds a password"):
        Project.open("postgresql://annotator_pw:secret@localhost/postgres")


def test_password_file_is_used(pg_server, tmp_path, monkeypatch):
    pg_server.create_database("pw_project", owner="annotator_pw")
    pgpass = tmp_path / "pgpass"
    pgpass.write_text(f"*:*:*:annotator_pw:right-password\n")
    pgpass.chmod(0o600)
    monkeypatch.setenv("PGPASSFILE", str(pgpass))
    monkeypatch.delenv("PGPASSWORD", raising=False)
    url = pg_server.url("pw_project", user="annotator_pw")
    with Project.create(url, actor="ann") as project:
        project.add_item("img")
    with Project.open(url) as project:
        assert [i.name for i in project.items()] == ["img"]
        assert project.meta_keys() == ["body_model", "created"]  # no URL, no credentials in the project


def test_database_of_another_program_is_left_alone(pg_server, tmp_path):
    import psycopg

    url = pg_server.create_database()
    with psycopg.connect(url, autocommit=True) as connection:
        connection.execute("CREATE TABLE users (id serial PRIMARY KEY, name text)")
        connection.execute("INSERT INTO users (name) VALUES ('someone')")
    name = url.split("///")[1].split("?")[0]
    (tmp_path / "imgs").mkdir()
    line = _one_error_line(_cli("import", url, str(tmp_path / "imgs"), "--format", "images"))
    assert "another program" in line
    with pytest.raises(ContactLabError, match="not a ContactLab project"):
        Project.open(url)
    assert _tables(pg_server, name) == ["users"]


def test_newer_schema_on_the_command_line(pg_server, tmp_path):
    url = pg_server.create_database()
    Project.create(url).close()
    db = PostgresDatabase(url)
    with db.transaction(write=True) as cur:
        db.set_schema_version(cur, 99)
    db.close()
    (tmp_path / "imgs").mkdir()
    line = _one_error_line(_cli("import", url, str(tmp_path / "imgs"), "--format", "images"))
    assert "newer ContactLab" in line
    with PostgresDatabase(url) as db:
        assert db.schema_version() == 99
        assert db.run("SELECT COUNT(*) FROM history")[0][0] == 0


def test_missing_database(pg_server):
    line = _one_error_line(_cli("status", pg_server.url("no_such_database")))
    assert "does not exist" in line


def test_a_dropped_connection_reconnects_and_loses_no_committed_edit(pg_server):
    from contactlab.annotate.signature import Correspondence, PairAnnotation

    url = pg_server.create_database()
    with Project.create(url, actor="ann") as project:
        item = project.add_item("img")
        project.add_person(item)
        project.add_person(item)
        pair = project.add_pair(item, PairAnnotation(0, 1))
        project.add_correspondence(pair, Correspondence(1, 2))
        pg_server.admin(f"SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
                        f"WHERE datname = '{url.split('///')[1].split('?')[0]}' AND pid <> pg_backend_pid()")
        project.add_correspondence(pair, Correspondence(3, 4))  # the next transaction reconnects
        assert len(project.annotation(pair).correspondences) == 2
