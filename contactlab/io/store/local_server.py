"""A throwaway PostgreSQL cluster in a temporary folder: for the tests and the team benchmark.

:class:`LocalServer` runs the server's own tools (``initdb``, ``pg_ctl``;
Debian keeps them in ``/usr/lib/postgresql/<version>/bin``, off PATH). It
listens on a Unix socket inside its folder only (no TCP port), trusts
local connections, and as root (CI) runs as the ``postgres`` user, since
``initdb`` refuses root. :meth:`LocalServer.stop` (also registered with
:mod:`atexit`) stops the server and removes the folder.

This is not how a team runs its server (see the README): it is a
disposable cluster for one test session or one benchmark run.
"""

from __future__ import annotations

import atexit
import glob
import os
import pwd
import shutil
import subprocess
import tempfile
from pathlib import Path
from urllib.parse import quote

from contactlab.errors import ContactLabError

SERVER_USER = "postgres"  # the unprivileged account Debian's package creates


def server_bin_dir() -> Path | None:
    """The folder of ``initdb`` and ``pg_ctl`` (PATH first, then the newest /usr/lib/postgresql/*/bin), or None."""
    found = shutil.which("pg_ctl")
    if found and shutil.which("initdb"):
        return Path(found).parent
    versions = sorted(glob.glob("/usr/lib/postgresql/*/bin/pg_ctl"),
                      key=lambda p: int(Path(p).parts[-3]) if Path(p).parts[-3].isdigit() else 0)
    return Path(versions[-1]).parent if versions else None


class LocalServer:
    """A started cluster: :meth:`url` names a database on it, :meth:`create_database` makes one."""

    def __init__(self, *, fsync: bool = True, password_user: tuple[str, str] | None = None) -> None:
        """``password_user`` (name, password) adds a role that must log in with its password."""
        self.bin_dir = server_bin_dir()
        if self.bin_dir is None:
            raise ContactLabError("no PostgreSQL server tools found (install the postgresql package)")
        self.run_as = SERVER_USER if os.geteuid() == 0 else None
        self.folder = Path(tempfile.mkdtemp(prefix="contactlab-pg-"))
        self.data = self.folder / "data"
        self.socket_dir = self.folder
        self.superuser = self.run_as or pwd.getpwuid(os.geteuid()).pw_name
        self._fsync = fsync
        self._password_user = password_user
        self._started = False
        self._databases = 0

    def _tool(self, name: str, *args: str) -> subprocess.CompletedProcess:
        command = [str(self.bin_dir / name), *args]
        if self.run_as:
            command = ["runuser", "-u", self.run_as, "--", *command]
        result = subprocess.run(command, capture_output=True, text=True, timeout=120)
        if result.returncode != 0:
            raise ContactLabError(f"{name} failed: {' '.join((result.stderr or result.stdout).split())}")
        return result

    def start(self) -> "LocalServer":
        if self.run_as:
            shutil.chown(self.folder, self.run_as)
        atexit.register(self.stop)
        self._tool("initdb", "-D", str(self.data), "-A", "trust", "-U", self.superuser, "--no-sync")
        if self._password_user:
            hba = self.data / "pg_hba.conf"
            hba.write_text(f"local all {self._password_user[0]} scram-sha-256\n" + hba.read_text())
        options = f"-k {self.socket_dir} -c listen_addresses='' -c max_connections=100"
        if not self._fsync:
            options += " -c fsync=off -c synchronous_commit=off -c full_page_writes=off"
        self._tool("pg_ctl", "-D", str(self.data), "-l", str(self.folder / "server.log"), "-o", options,
                   "-w", "-t", "60", "start")
        self._started = True
        if self._password_user:
            name, password = self._password_user
            self.admin(f"CREATE ROLE {name} LOGIN PASSWORD '{password}'")
        return self

    def stop(self) -> None:
        """Stop the server (fast shutdown) and remove its folder; safe to call twice."""
        if self._started:
            self._started = False
            try:
                self._tool("pg_ctl", "-D", str(self.data), "-m", "fast", "-w", "stop")
            except ContactLabError:
                pass
        shutil.rmtree(self.folder, ignore_errors=True)

    def url(self, database: str, user: str | None = None) -> str:
        """``postgresql:///DATABASE?host=SOCKET&user=...``: the libpq URL of a database on the socket."""
        return (f"postgresql:///{database}?host={quote(str(self.socket_dir), safe='/')}"
                f"&user={user or self.superuser}")

    def admin(self, sql: str) -> None:
        """Run one statement as the superuser on the ``postgres`` database."""
        import psycopg

        with psycopg.connect(self.url("postgres"), autocommit=True) as connection:
            connection.execute(sql)

    def create_database(self, name: str | None = None, owner: str | None = None) -> str:
        """Make a new empty database; returns its URL."""
        self._databases += 1
        name = name or f"project{self._databases}"
        self.admin(f'CREATE DATABASE "{name}"' + (f' OWNER "{owner}"' if owner else ""))
        return self.url(name)

    def __enter__(self) -> "LocalServer":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
