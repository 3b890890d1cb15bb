"""The on-disk neutral mesh: written by Anny, read back exactly, without torch."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from contactlab.body.neutral_mesh import neutral_mesh_path, package_version, read_neutral_mesh, write_neutral_mesh


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CONTACTLAB_CACHE_DIR", str(tmp_path))
    return tmp_path


def test_anny_writes_its_neutral_mesh(cache, anny, monkeypatch):
    assert read_neutral_mesh("anny") is None
    monkeypatch.setattr(anny, "_neutral_cached", False)  # the session's model wrote into another cache
    vertices = anny.neutral_vertices()
    mesh = read_neutral_mesh("anny")
    assert anny.version == package_version("anny")
    np.testing.assert_array_equal(mesh.vertices, vertices.astype(np.float32))
    np.testing.assert_array_equal(mesh.faces, anny.faces)


def test_broken_or_inconsistent_files_are_ignored(cache):
    version = package_version("anny")
    write_neutral_mesh("anny", version, np.zeros((3, 3)), np.array([[0, 1, 2]]))
    assert read_neutral_mesh("anny").faces.tolist() == [[0, 1, 2]]
    write_neutral_mesh("anny", version, np.zeros((3, 3)), np.array([[0, 1, 3]]))
    assert read_neutral_mesh("anny") is None
    neutral_mesh_path("anny", version).write_bytes(b"not a zip file")
    assert read_neutral_mesh("anny") is None
    assert read_neutral_mesh("smplx") is None  # no package version: never cached


def test_read_without_importing_torch(cache):
    write_neutral_mesh("anny", package_version("anny"), np.eye(3), np.array([[0, 1, 2]]))
    code = ("import sys; from contactlab.body.neutral_mesh import read_neutral_mesh; "
            "from contactlab.app.loader import cached_neutral_mesh; "
            "assert read_neutral_mesh('anny') is not None; "
            "import contactlab.app.main_window; print(sorted(m for m in ('torch', 'anny') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "CONTACTLAB_CACHE_DIR": str(cache)})
    assert out.stdout.strip() == "[]"
