"""Face colours of a body for the pick and scene views (numpy only, no Qt).

The base colours come from the region scheme at the displayed level; the
selected region is lightened, a pending pick is marked white, and each
correspondence paints its patch (its facet's surroundings, or its whole
region when it is known at region level only) in its own colour, the same
on both bodies.
"""

from __future__ import annotations

import numpy as np

from contactlab.annotate.signature import Correspondence

PATCH_RADIUS_M = 0.04
PENDING_COLOR = np.array([255, 255, 255], dtype=np.uint8)
# Distinct, saturated colours for correspondences 1, 2, 3, ... (cycled).
PALETTE = np.array([
    [230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48], [145, 30, 180],
    [70, 240, 240], [240, 50, 230], [210, 245, 60], [250, 190, 212], [0, 128, 128], [170, 110, 40],
], dtype=np.uint8)


def correspondence_color(index: int) -> tuple[int, int, int]:
    return tuple(int(c) for c in PALETTE[index % len(PALETTE)])


def base_face_colors(scheme, level: str) -> np.ndarray:
    """(F, 3) uint8: every face in its region's colour at ``level``, muted so marks stand out."""
    coarse = scheme.levels[level].fine_to_coarse[scheme.face_region]
    colors = scheme.region_colors(level)[coarse].astype(np.float32)
    return (colors * 0.45 + 75).astype(np.uint8)


def coarse_face_region(scheme, level: str) -> np.ndarray:
    """(F,) the region of each face at ``level``."""
    return np.asarray(scheme.levels[level].fine_to_coarse)[scheme.face_region]


class BodyPainter:
    """Colours one body of a pair: base regions, selection, pending pick, correspondences."""

    def __init__(self, scheme, vertices: np.ndarray, faces: np.ndarray) -> None:
        self.scheme = scheme
        self.faces = np.asarray(faces)
        self._centers = np.asarray(vertices)[self.faces].mean(axis=1)
        self._base: dict[str, np.ndarray] = {}
        self._patches: dict[tuple[int | None, int], np.ndarray] = {}

    def patch(self, face: int | None, region: int) -> np.ndarray:
        """Faces marked for one side of a correspondence (cached: picks repaint often)."""
        key = (face, region)
        if key not in self._patches:
            if face is None:
                faces = np.flatnonzero(self.scheme.face_region == region)
            else:
                faces = np.flatnonzero(np.linalg.norm(self._centers - self._centers[face], axis=1) < PATCH_RADIUS_M)
            self._patches[key] = faces
        return self._patches[key]

    def base(self, level: str) -> np.ndarray:
        if level not in self._base:
            self._base[level] = base_face_colors(self.scheme, level)
        return self._base[level]

    def colors(self, level: str, side: str, correspondences: tuple[Correspondence, ...],
               selected_region: int | None = None, pending: tuple[int | None, int] | None = None,
               selected_correspondence: int | None = None) -> np.ndarray:
        """(F, 3) uint8 colours; ``side`` is "a" or "b"; ``selected_region`` is at ``level``."""
        colors = self.base(level).copy()
        if selected_region is not None and selected_region >= 0:
            mask = coarse_face_region(self.scheme, level) == selected_region
            colors[mask] = (colors[mask].astype(np.uint16) + 255) // 2
        for index, corr in enumerate(correspondences):
            face, region = (corr.face_a, corr.region_a) if side == "a" else (corr.face_b, corr.region_b)
            color = PALETTE[index % len(PALETTE)]
            if selected_correspondence == index:
                color = np.minimum(color.astype(np.uint16) + 90, 255).astype(np.uint8)
            colors[self.patch(face, region)] = color
        if pending is not None:
            colors[self.patch(*pending)] = PENDING_COLOR
        return colors

    def anchor(self, face: int | None, region: int, vertices: np.ndarray) -> np.ndarray:
        """A 3D point for one side of a correspondence on posed ``vertices`` (line ends)."""
        faces = [face] if face is not None else np.flatnonzero(self.scheme.face_region == region)
        return np.asarray(vertices)[self.faces[faces]].reshape(-1, 3).mean(axis=0)


HEAT_MAX_DEPTH_M = 0.03
HEAT_BASE = np.array([150, 150, 150], dtype=np.float32)
HEAT_DEEP = np.array([230, 20, 20], dtype=np.float32)
HEAT_SHALLOW = np.array([255, 220, 40], dtype=np.float32)


def depth_face_colors(faces: np.ndarray, vertex_depth: np.ndarray, max_depth: float = HEAT_MAX_DEPTH_M) -> np.ndarray:
    """(F, 3) uint8 heat map: grey outside, yellow to red as a face's deepest vertex goes to ``max_depth``."""
    depth = np.asarray(vertex_depth)[np.asarray(faces)].max(axis=1)
    t = np.clip(depth / max_depth, 0.0, 1.0)[:, None]
    colors = HEAT_SHALLOW * (1 - t) + HEAT_DEEP * t
    return np.where(depth[:, None] > 0, colors, HEAT_BASE).astype(np.uint8)
