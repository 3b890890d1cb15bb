"""Small mesh-geometry helpers on numpy arrays (arrays in, arrays out)."""

from __future__ import annotations

import numpy as np


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) unit area-weighted vertex normals."""
    corners = vertices[faces]
    face_normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    corner_index = np.asarray(faces).ravel()  # each face's normal goes to its three corners (bincount: no np.add.at)
    normals = np.stack([np.bincount(corner_index, weights=np.repeat(face_normals[:, c], 3), minlength=len(vertices))
                        for c in range(3)], axis=1).astype(vertices.dtype, copy=False)
    return normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
