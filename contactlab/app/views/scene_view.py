"""Both people posed as fitted, correspondences as colours and connecting lines.

Each body is added once; later poses and colours are written into the same
arrays (points, face colours), and lines are one poly-data replaced per edit;
the correspondences' numbers are markers at both ends of each line.
"""

from __future__ import annotations

import numpy as np
import pyvista as pv
from PySide6.QtWidgets import QWidget

from contactlab.app.views.mesh_view import ColoredBody, MarkerLayer, MeshView

LINE_COLORS = "line_colors"


class SceneView(MeshView):
    """Two posed bodies; ``set_links`` draws the correspondence lines."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._bodies: list[ColoredBody | None] = [None, None]
        self._opacity = [1.0, 1.0]
        self._lines_actor = None
        self._lines: pv.PolyData | None = None
        self._link_key = None
        self.markers = MarkerLayer(self.plotter.renderer, occlude=False)

    @property
    def _meshes(self) -> list[pv.PolyData | None]:
        return [None if body is None else body.mesh for body in self._bodies]

    def set_bodies(self, bodies: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> None:
        """Show ``[(vertices, faces, face_colors), ...]`` (one or two bodies)."""
        self.plotter.clear_actors()
        self._lines_actor, self._link_key = None, None
        self._bodies = [None, None]
        for index, (vertices, faces, colors) in enumerate(bodies[:2]):
            self._bodies[index] = ColoredBody(self.plotter, vertices, faces, colors)
            self._bodies[index].set_opacity(self._opacity[index])
        self.set_camera_preset(self.preset)

    def set_face_colors(self, index: int, colors: np.ndarray) -> None:
        body = self._bodies[index]
        if body is not None and body.set_colors(colors):
            self.request_render()

    def swap_bodies(self) -> None:
        """Body 0 becomes body 1 and back (persons A and B swapped): nothing moves on the screen, so
        nothing is redrawn unless the two opacities differ."""
        self._bodies.reverse()
        for index, body in enumerate(self._bodies):
            if body is not None and body.actor.GetProperty().GetOpacity() != self._opacity[index]:
                body.set_opacity(self._opacity[index])
                self.request_render()

    def set_vertices(self, index: int, vertices: np.ndarray) -> None:
        """Move body ``index`` to new vertex positions (a re-fit), in place."""
        mesh = self._meshes[index]
        if mesh is None:
            return
        mesh.points[:] = vertices
        mesh.GetPoints().Modified()
        self.request_render()

    def set_opacity(self, index: int, opacity: float) -> None:
        self._opacity[index] = float(opacity)
        body = self._bodies[index]
        if body is not None:
            body.set_opacity(opacity)
            self.request_render()

    def body_vertices(self, index: int) -> np.ndarray | None:
        mesh = self._meshes[index]
        return None if mesh is None else np.asarray(mesh.points)

    def set_links(self, starts: np.ndarray, ends: np.ndarray, colors: np.ndarray) -> None:
        """Lines from ``starts[i]`` to ``ends[i]`` (N, 3), coloured ``colors`` (N, 3) uint8; the same lines
        again (either way round: a swap) are not redrawn."""
        count = len(starts)
        ends_of = [np.asarray(v, dtype=np.float32).round(5).tobytes() for v in (starts, ends)]
        key = (frozenset([tuple(ends_of), tuple(ends_of[::-1])]), np.asarray(colors, dtype=np.uint8).tobytes())
        if key == self._link_key:
            return
        self._link_key = key
        if count:
            points = np.concatenate([starts, ends]).astype(np.float32)
            cells = np.column_stack([np.full(count, 2), np.arange(count), np.arange(count) + count]).ravel()
            lines = pv.PolyData(points, lines=cells)
            lines.cell_data[LINE_COLORS] = np.asarray(colors, dtype=np.uint8)
            if self._lines_actor is None:
                self._lines = lines
                self._lines_actor = self.plotter.add_mesh(lines, scalars=LINE_COLORS, rgb=True, line_width=3,
                                                          show_scalar_bar=False, reset_camera=False, lighting=False)
            else:
                self._lines.shallow_copy(lines)
        if self._lines_actor is not None:
            self._lines_actor.SetVisibility(bool(count))
        self.request_render()

    @property
    def num_links(self) -> int:
        return 0 if self._lines_actor is None or not self._lines_actor.GetVisibility() else self._lines.n_cells

    def set_markers(self, points: np.ndarray, labels: list[str], colors, text_colors,
                    selected: str | None = None) -> None:
        """Numbered markers at ``points`` (the line ends); redrawn only when they changed."""
        if self.markers.set_markers(points, None, labels, colors, text_colors, selected):
            self.request_render()
