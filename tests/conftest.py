"""Shared fixtures: the shared/ folder beside the project, a loaded Anny body."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """``../shared`` beside the project; tests that need it skip when it is absent."""
    if not SHARED.is_dir():
        pytest.skip("../shared is not present")
    return SHARED


def _start_threads() -> int:
    import torch

    return torch.get_num_threads()


# torch's thread count as the process started, before any test or fit changed it:
# results that must be bit-exact (the region table) are computed with it.
START_TORCH_THREADS = _start_threads()


@pytest.fixture
def start_torch_threads():
    """Run the test with torch's start-up thread count, restoring the current one after."""
    import torch

    current = torch.get_num_threads()
    torch.set_num_threads(START_TORCH_THREADS)
    yield START_TORCH_THREADS
    torch.set_num_threads(current)


@pytest.fixture(scope="session")
def anny():
    from contactlab.body import load_body_model

    return load_body_model("anny")


@pytest.fixture(scope="session")
def pg_server():
    """A throwaway PostgreSQL cluster for the session (Unix socket only; as ``postgres`` when root), stopped at the end."""
    from contactlab.io.store.local_server import LocalServer, server_bin_dir

    if server_bin_dir() is None:
        pytest.skip("no PostgreSQL server tools (initdb, pg_ctl): install the postgresql package")
    pytest.importorskip("psycopg", reason="psycopg 3 is not installed (pip install 'psycopg[binary]')")
    server = LocalServer(fsync=False, password_user=("annotator_pw", "right-password")).start()
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture(params=["sqlite", "postgresql"])
def store_location(request, tmp_path):
    """Where a new project goes, on each back end: a folder, or the URL of a new empty database."""
    if request.param == "sqlite":
        return str(tmp_path / "proj")
    return request.getfixturevalue("pg_server").create_database()


@pytest.fixture(scope="session")
def scene(anny):
    """A synthetic handshake with ground truth (the live-fit tests of the window and the workbench)."""
    from contactlab.synth.scene import generate_scene

    return generate_scene(anny, "handshake", 1)


@pytest.fixture
def scene_project(tmp_path, scene):
    """A fresh project (SQLite) holding the synthetic handshake :func:`scene`."""
    from contactlab.io.store import Project
    from contactlab.synth.project import write_scene

    project = Project.create(tmp_path / "scene")
    write_scene(project, scene)
    yield project
    project.close()
