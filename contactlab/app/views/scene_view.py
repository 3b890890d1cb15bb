"""Both people posed as fitted, correspondences as colours and connecting lines.

Each body is added once; later poses and colours are written into the same
arrays (points, face colours), and lines are one poly-data replaced per edit;
the correspondences' numbers are markers at both ends of each line.

While a fit runs the scene draws its steps on a *preview*: each body's
low-resolution proxy (about 2,000 faces, a few ms a frame in software GL
instead of about 10 for the full mesh), coloured as the body. The full
vertices of every step are kept, and the full bodies come back, posed as the
last vertices given, when the preview ends (:meth:`SceneView.set_preview`).
In a preview the correspondences' numbered markers move with the bodies every
:data:`PREVIEW_MARKER_INTERVAL_S` (the lines every step): a moved text actor
renders its text again, and the 42 markers of a pair with 21 correspondences
cost about 4 ms of CPU a frame more than unmoved ones (the render about 14 ms
instead of 10); when the preview ends they are placed on the result.
"""

from __future__ import annotations

import time

import numpy as np
import pyvista as pv
from PySide6.QtWidgets import QWidget

from contactlab.app.views.mesh_view import ColoredBody, DisplayMesh, MarkerLayer, MeshView

LINE_COLORS = "line_colors"
PREVIEW_MARKER_INTERVAL_S = 0.25  # in a preview (a running fit) the markers move this often, the lines every step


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
        self._preview = None  # (proxy vertex index, proxy faces, parent face of each) while a fit runs
        self._proxy_of = None  # the preview the proxy bodies were made for (kept for the next fit)
        self._proxies: list[ColoredBody | None] = [None, None]
        self._pending: list[np.ndarray | None] = [None, None]  # full vertices not yet written (preview)
        self._markers_due: tuple | None = None  # set_markers's arguments not shown yet (a preview's)
        self._markers_at = -np.inf  # when a preview's markers last moved
        self._marker_style: tuple | None = None  # (labels, colours, selected) of the markers shown

    @property
    def _meshes(self) -> list[pv.PolyData | None]:
        return [None if body is None else body.mesh for body in self._bodies]

    def set_bodies(self, bodies: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
                   display: DisplayMesh | None = None) -> None:
        """Show ``[(vertices, faces, face_colors), ...]`` (one or two bodies), drawn as ``display``."""
        self.plotter.clear_actors()
        self._lines_actor, self._link_key = None, None
        self._bodies, self._proxies, self._pending = [None, None], [None, None], [None, None]
        for index, (vertices, faces, colors) in enumerate(bodies[:2]):
            self._bodies[index] = ColoredBody(self.plotter, vertices, faces, colors, display)
            self._bodies[index].set_opacity(self._opacity[index])
        if self._preview is not None:
            self._show_preview()
        elif self._proxy_of is not None:
            self._build_proxies()
        self.set_camera_preset(self.preset)

    @property
    def previewing(self) -> bool:
        return self._preview is not None

    def set_preview(self, proxy: tuple[np.ndarray, np.ndarray, np.ndarray] | None) -> None:
        """Draw the bodies as their proxy (``(vertex_index, faces, parent_faces)``, see
        :class:`~contactlab.body.proxy.ProxyMesh`) from now on (a fit runs), or the full bodies again
        (None), posed as the newest vertices given."""
        if proxy is None:
            if self._preview is not None:
                self._preview = None
                self._show_full()
                if self._markers_due is not None:
                    self.set_markers(*self._markers_due)
            return
        if self._preview is not None:
            return
        if self._proxy_of is None or self._proxy_of[0] is not proxy[0]:  # another model's proxy
            self._drop_proxies()
        self._preview = self._proxy_of = tuple(proxy)
        self._show_preview()

    def prepare_preview(self, proxy: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
        """Make the proxy bodies of a coming preview now, hidden (``set_preview``'s ``proxy``): adding their
        actors takes about 130 ms CPU, which the first fit's first update then does not wait for."""
        if self._preview is None and (self._proxy_of is None or self._proxy_of[0] is not proxy[0]):
            self._drop_proxies()
            self._proxy_of = tuple(proxy)
            self._build_proxies()

    def _drop_proxies(self) -> None:
        for body in self._proxies:
            if body is not None:
                self.plotter.remove_actor([body.actor, body.patch_actor], render=False)
        self._proxies = [None, None]

    def _build_proxies(self) -> None:
        """The proxy body of each body that has none yet (hidden), from ``_proxy_of``."""
        index_map, faces, parents = self._proxy_of
        for index, body in enumerate(self._bodies):
            if body is not None and self._proxies[index] is None:
                proxy = ColoredBody(self.plotter, np.asarray(body.mesh.points)[index_map], faces, body.colors[parents])
                _set_visible(proxy, False)
                self._proxies[index] = proxy

    def _show_preview(self) -> None:
        index_map, faces, parents = self._preview
        self._build_proxies()
        for index, body in enumerate(self._bodies):
            if body is None:
                continue
            proxy = self._proxies[index]
            proxy.mesh.points[:] = np.asarray(body.mesh.points)[index_map]
            proxy.mesh.GetPoints().Modified()
            proxy.set_colors(body.colors[parents])
            proxy.set_opacity(self._opacity[index])
            _set_visible(proxy, True)
            _set_visible(body, False)
        self.request_render()

    def _show_full(self) -> None:
        for index, body in enumerate(self._bodies):
            if body is None:
                continue
            if self._pending[index] is not None:
                body.set_points(self._pending[index])
                self._pending[index] = None
            _set_visible(body, True)
            if self._proxies[index] is not None:
                _set_visible(self._proxies[index], False)
        self.request_render()

    def set_face_colors(self, index: int, colors: np.ndarray) -> None:
        body = self._bodies[index]
        if body is not None and body.set_colors(colors):
            proxy = self._proxies[index]
            if proxy is not None and self._preview is not None:  # else recoloured when the next preview starts
                proxy.set_colors(body.colors[self._preview[2]])
            self.request_render()

    def swap_bodies(self) -> None:
        """Body 0 becomes body 1 and back (persons A and B swapped): nothing moves on the screen, so
        nothing is redrawn unless the two opacities differ."""
        self._bodies.reverse()
        self._proxies.reverse()
        self._pending.reverse()
        for index, body in enumerate(self._bodies):
            if body is not None and body.actor.GetProperty().GetOpacity() != self._opacity[index]:
                body.set_opacity(self._opacity[index])
                self.request_render()
            if self._proxies[index] is not None:
                self._proxies[index].set_opacity(self._opacity[index])

    def set_vertices(self, index: int, vertices: np.ndarray) -> None:
        """Move body ``index`` to new (full) vertex positions (a re-fit), in place; in a preview only its
        proxy moves (the full body takes them when the preview ends)."""
        mesh = self._meshes[index]
        if mesh is None:
            return
        proxy = self._proxies[index] if self._preview is not None else None
        if proxy is None:
            self._bodies[index].set_points(vertices)
        else:
            self._pending[index] = vertices
            proxy.mesh.points[:] = np.asarray(vertices)[self._preview[0]]
            proxy.mesh.GetPoints().Modified()
        self.request_render()

    def set_opacity(self, index: int, opacity: float) -> None:
        self._opacity[index] = float(opacity)
        body = self._bodies[index]
        if body is not None:
            body.set_opacity(opacity)
            if self._proxies[index] is not None:
                self._proxies[index].set_opacity(opacity)
            self.request_render()

    def body_vertices(self, index: int) -> np.ndarray | None:
        """The (full) vertices body ``index`` is posed as (in a preview: the newest given)."""
        mesh = self._meshes[index]
        if mesh is None:
            return None
        pending = self._pending[index] if self._preview is not None else None
        return np.asarray(mesh.points) if pending is None else np.asarray(pending, dtype=np.float32)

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
        """Numbered markers at ``points`` (the line ends); redrawn only when they changed (in a preview: at
        most every :data:`PREVIEW_MARKER_INTERVAL_S`, the newest when the preview ends)."""
        self._markers_due = None
        style = (list(labels), [tuple(c) for c in colors], selected)
        if self._preview is not None:
            now = time.monotonic()
            if style == self._marker_style and now - self._markers_at < PREVIEW_MARKER_INTERVAL_S:
                self._markers_due = (points, labels, colors, text_colors, selected)  # the same, moved: a step's
                return
            self._markers_at = now
        self._marker_style = style
        if self.markers.set_markers(points, None, labels, colors, text_colors, selected):
            self.request_render()


def _set_visible(body: ColoredBody, on: bool) -> None:
    body.actor.SetVisibility(on)
    body.patch_actor.SetVisibility(on)
