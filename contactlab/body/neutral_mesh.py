"""The neutral mesh of a body model, cached on disk so it can be read without torch.

The annotation window's pick views only need a body's rest-pose vertices and
faces; reading them from ``<cache>/meshes/<model>-<version>.npz`` takes
milliseconds, while importing torch and loading the model takes seconds.
:class:`~contactlab.body.anny.AnnyBody` writes the file (atomically) the
first time it computes its neutral vertices; :func:`read_neutral_mesh` never
imports torch or the model's package.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import zipfile

import numpy as np

from contactlab import paths
from contactlab.atomic import atomic_path

# Models whose installed package version identifies their topology and rest shape.
_PACKAGES = {"anny": "anny"}


@dataclasses.dataclass(frozen=True)
class NeutralMesh:
    """(V, 3) float32 rest-pose vertices in the world frame and (F, 3) int64 faces."""

    vertices: np.ndarray
    faces: np.ndarray


def package_version(model_name: str) -> str | None:
    """The installed version of ``model_name``'s package (no import), or None if unknown."""
    package = _PACKAGES.get(model_name)
    if package is None:
        return None
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return None


def neutral_mesh_path(model_name: str, version: str):
    return paths.cache_dir() / "meshes" / f"{model_name}-{version}.npz"


def write_neutral_mesh(model_name: str, version: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    """Store the neutral mesh of ``model_name`` ``version`` (atomically: never a partial file)."""
    with atomic_path(neutral_mesh_path(model_name, version)) as tmp:
        with open(tmp, "wb") as handle:
            np.savez(handle, vertices=np.asarray(vertices, dtype=np.float32), faces=np.asarray(faces, dtype=np.int64))


def read_neutral_mesh(model_name: str) -> NeutralMesh | None:
    """The cached neutral mesh of the installed ``model_name``, or None (not cached, unreadable)."""
    version = package_version(model_name)
    if version is None:
        return None
    path = neutral_mesh_path(model_name, version)
    try:
        with np.load(path) as data:
            vertices, faces = data["vertices"], data["faces"]
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        return None
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        return None
    return NeutralMesh(vertices, faces)
