"""`contactlab regions import`: a user's official SMPL-X region map becomes usable by name."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import trimesh

from contactlab.annotate.regions import LEFT_REGIONS, MIDLINE_REGION, REGION_MIRROR
from tests.test_body import write_fake_smplx


def banded_face_regions(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Left regions in height bands on +x, their mirrors on -x, the midline region between."""
    centroids = vertices[faces].mean(axis=1)
    bands = np.digitize(centroids[:, 1], np.linspace(-0.9, 0.9, len(LEFT_REGIONS) + 1)[1:-1])
    left = np.asarray(LEFT_REGIONS)[bands]
    regions = np.where(centroids[:, 0] > 0, left, REGION_MIRROR[left])
    return np.where(np.abs(centroids[:, 0]) < 1e-9, MIDLINE_REGION, regions)


def run_cli(env: dict, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "contactlab", *args], capture_output=True, text=True,
                          env=env, timeout=300)


def test_imported_smplx_map_is_loaded_by_model_name(tmp_path):
    write_fake_smplx(tmp_path / "models" / "smplx")
    blob = trimesh.creation.icosphere(subdivisions=5)
    vertices = np.asarray(blob.vertices) * np.array([0.3, 0.9, 0.2])
    face_region = banded_face_regions(vertices, np.asarray(blob.faces))
    official = {"rid_to_smplx_fids": [np.flatnonzero(face_region == r).tolist() for r in range(75)]}
    (tmp_path / "contact_regions.json").write_text(json.dumps(official))
    env = {**os.environ, "CONTACTLAB_DATA_DIR": str(tmp_path / "data")}

    imported = run_cli(env, "regions", "import", str(tmp_path / "contact_regions.json"),
                       "--model", "smplx", "--model-path", str(tmp_path / "models"))
    assert imported.returncode == 0, imported.stderr
    exported = run_cli(env, "regions", "export", str(tmp_path / "out.json"), "--model", "smplx")
    assert exported.returncode == 0, exported.stderr

    table = json.loads((tmp_path / "out.json").read_text())
    assert table["model"] == "smplx"
    assert table["faces"] == len(blob.faces)
    assert table["face_region"] == face_region.tolist()
    mirror = np.asarray(table["face_mirror"])
    assert (REGION_MIRROR[face_region] == face_region[mirror]).mean() > 0.99


def test_missing_map_names_the_import_command(tmp_path):
    env = {**os.environ, "CONTACTLAB_DATA_DIR": str(tmp_path / "empty")}
    result = run_cli(env, "regions", "export", str(tmp_path / "out.json"), "--model", "smplx")
    assert result.returncode == 1
    assert "contactlab regions import" in result.stderr
    assert not (tmp_path / "out.json").exists()
