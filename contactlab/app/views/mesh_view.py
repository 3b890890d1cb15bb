"""A 3D view of body meshes: one pyvistaqt interactor, camera presets, reset.

Each view has its own small "view" menu button (a preset for this view only)
and reset button, in ``view_buttons`` for the window to place in the view's
title row; the window's toolbar acts on all views.
``camera_state``/``set_camera_state`` read and write the exact camera
(position, focal point, view-up, view angle). :class:`MarkerLayer` draws
numbered markers (the correspondences' numbers) over a view.

Software OpenGL is slow, so anti-aliasing and multi-sampling are off and the
interactor renders only when asked (no auto-update timer).
"""

from __future__ import annotations

import contextlib
import dataclasses

import numpy as np
import pyvista as pv
import vtk
from pyvistaqt import QtInteractor
from PySide6.QtCore import QPoint, Qt, QTimer
from PySide6.QtGui import QCloseEvent
from PySide6.QtWidgets import QHBoxLayout, QMenu, QToolButton, QVBoxLayout, QWidget

pv.global_theme.multi_samples = 0
pv.global_theme.anti_aliasing = None
pv.global_theme.smooth_shading = False

BACKGROUND = "#2b2d31"

# name -> (direction from the focal point to the camera, view-up); world is y up, facing +z, left +x.
CAMERA_PRESETS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "front": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "back": ((0.0, 0.0, -1.0), (0.0, 1.0, 0.0)),
    "left": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "right": ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    "top": ((0.0, 1.0, 0.0), (0.0, 0.0, -1.0)),
}


def faces_to_vtk(faces: np.ndarray) -> np.ndarray:
    """(F, 3) triangles -> VTK's flat ``[3, a, b, c, ...]`` cell array."""
    cells = np.empty((len(faces), 4), dtype=np.int64)
    cells[:, 0] = 3
    cells[:, 1:] = faces
    return cells.ravel()


def triangle_mesh(vertices: np.ndarray, faces: np.ndarray) -> pv.PolyData:
    return pv.PolyData(np.asarray(vertices, dtype=np.float32), faces_to_vtk(np.asarray(faces)))


COLORS = "face_colors"
REPAINT_SHARE = 0.3  # more changed faces than this share: the body's own colours are rewritten instead
DISPLAY_FACES = 9000  # about this many faces drawn for a body (the full Anny mesh has 27k)


@dataclasses.dataclass(frozen=True)
class DisplayMesh:
    """A lighter mesh drawn in place of a body, made of the body's own vertices (so that it follows any pose
    by indexing) and showing the body's face colours (each face the colour of one body face).

    Attributes:
        vertex_index: (P,) the body vertex of each drawn vertex.
        faces: (G, 3) triangles over the drawn vertices.
        parent_faces: (G,) the body face (nearest its centre) whose colour each drawn face shows.
    """

    vertex_index: np.ndarray
    faces: np.ndarray
    parent_faces: np.ndarray


def display_mesh(vertices: np.ndarray, faces: np.ndarray, target_faces: int = DISPLAY_FACES) -> DisplayMesh | None:
    """The body decimated to about ``target_faces`` (None when it is that small already), about 200 ms.

    Software GL draws a view in time proportional to its triangles (about 0.4 us each here), so a 9k-face
    body draws in a third of the time of the 27k-face one. Quadric decimation (``vtkQuadricDecimation``:
    even, well-shaped triangles), each vertex then snapped to the nearest body vertex (faces that collapse
    are dropped), so that the drawn mesh is made of the body's vertices.
    """
    if len(faces) <= target_faces:
        return None
    body = triangle_mesh(vertices, faces)
    decimate = vtk.vtkQuadricDecimation()
    decimate.SetInputData(body)
    decimate.SetTargetReduction(1.0 - target_faces / len(faces))
    decimate.Update()
    low = pv.wrap(decimate.GetOutput())
    snapped = _nearest(body, np.asarray(low.points, dtype=np.float64))[
        np.asarray(low.faces).reshape(-1, 4)[:, 1:]]
    snapped = snapped[(snapped[:, 0] != snapped[:, 1]) & (snapped[:, 1] != snapped[:, 2])
                      & (snapped[:, 0] != snapped[:, 2])]
    vertex_index, low_faces = np.unique(snapped, return_inverse=True)
    low_faces = low_faces.reshape(-1, 3).astype(np.int64)
    vertices = np.asarray(vertices, dtype=np.float64)
    centres = pv.PolyData(vertices[np.asarray(faces)].mean(axis=1))
    parent_faces = _nearest(centres, vertices[vertex_index][low_faces].mean(axis=1))
    return DisplayMesh(vertex_index.astype(np.int64), low_faces, parent_faces)


def _nearest(dataset, points: np.ndarray) -> np.ndarray:
    """(N,) index of the point of ``dataset`` nearest each of ``points``."""
    locator = vtk.vtkStaticPointLocator()
    locator.SetDataSet(dataset)
    locator.BuildLocator()
    return np.array([locator.FindClosestPoint(p) for p in points.tolist()], dtype=np.int64)


class ColoredBody:
    """One body mesh coloured per face, recoloured cheaply.

    ``mesh`` is the body (all its faces: read and move its points with :meth:`set_points`, pick on
    ``pick_actor``); with a :class:`DisplayMesh` the view draws that lighter mesh (``drawn``) instead, each
    of its faces in its parent face's colour, and the full mesh is only picked (its actor is shown for the
    picker's ray only: :meth:`pickable`). An opaque body has its back faces culled (a closed surface: the
    same picture, half the triangles rasterised).

    Rewriting the drawn colour array makes VTK upload the whole mesh again
    (about 20 ms a view in software GL for the full body), so a recolouring that touches few
    faces (marks, a hovered region) is drawn as a small *patch* mesh over the
    body instead: the faces whose colour differs from the body's, sharing the
    drawn points (it moves with a re-fit) and drawn in front of it
    (polygon offset). Many changed faces (another level's region map, a heat
    map) rewrite the body's colours and empty the patch.
    """

    def __init__(self, plotter, vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray,
                 display: DisplayMesh | None = None, **mesh_args) -> None:
        self.faces = np.asarray(faces, dtype=np.int64)
        self.display = display
        self.mesh = triangle_mesh(vertices, self.faces)
        self.colors = np.array(colors, dtype=np.uint8)  # what is shown, per body face
        if display is None:
            self.drawn, self._drawn_faces = self.mesh, self.faces
        else:
            self.drawn = triangle_mesh(np.asarray(vertices)[display.vertex_index], display.faces)
            self._drawn_faces = display.faces
            self.mesh.cell_data[COLORS] = self.colors  # the same array: the body's shown colours (never drawn)
        self.drawn.cell_data[COLORS] = np.array(self._drawn_colors(self.colors))  # a copy: not self.colors
        self._shown = np.array(self.drawn.cell_data[COLORS])  # the drawn faces' colours (body's or patch's)
        self.actor = plotter.add_mesh(self.drawn, scalars=COLORS, rgb=True, show_scalar_bar=False,
                                      reset_camera=False, **mesh_args)
        self.actor.GetProperty().BackfaceCullingOn()
        self.pick_actor = self.actor
        if display is not None:  # the full body, never drawn: what the picker's ray meets
            mapper = vtk.vtkPolyDataMapper()
            mapper.SetInputData(self.mesh)
            self.pick_actor = vtk.vtkActor()
            self.pick_actor.SetMapper(mapper)
            self.pick_actor.VisibilityOff()
            plotter.add_actor(self.pick_actor, reset_camera=False)
        self.patch = vtk.vtkPolyData()
        self.patch.SetPoints(self.drawn.GetPoints())  # shared: a re-fit moves the patch too
        self._set_patch(np.zeros(0, dtype=np.int64))
        mapper = vtk.vtkPolyDataMapper()
        mapper.SetInputData(self.patch)
        mapper.SetScalarModeToUseCellData()
        mapper.SetColorModeToDirectScalars()
        mapper.SetResolveCoincidentTopologyToPolygonOffset()
        mapper.SetRelativeCoincidentTopologyPolygonOffsetParameters(-1.0, -4.0)
        self.patch_actor = vtk.vtkActor()
        self.patch_actor.SetMapper(mapper)
        self.patch_actor.SetProperty(self.actor.GetProperty())  # the body's lighting, opacity and culling
        self.patch_actor.PickableOff()
        plotter.add_actor(self.patch_actor, reset_camera=False)

    def _drawn_colors(self, colors: np.ndarray) -> np.ndarray:
        return colors if self.display is None else np.take(colors, self.display.parent_faces, axis=0)  # 4x [idx]

    def _set_patch(self, faces: np.ndarray) -> None:
        """The patch: drawn ``faces`` in their shown colours."""
        from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray

        cells = vtk.vtkCellArray()
        cells.SetData(numpy_to_vtkIdTypeArray(np.arange(0, 3 * len(faces) + 1, 3, dtype=np.int64), deep=True),
                      numpy_to_vtkIdTypeArray(np.ascontiguousarray(self._drawn_faces[faces].ravel()), deep=True))
        colors = numpy_to_vtk(np.ascontiguousarray(self._shown[faces]).reshape(-1, 3), deep=True,
                              array_type=vtk.VTK_UNSIGNED_CHAR)
        colors.SetName(COLORS)
        self.patch.SetPolys(cells)
        self.patch.GetCellData().SetScalars(colors)
        self.patch.Modified()

    def set_colors(self, colors: np.ndarray) -> bool:
        """Show ``colors`` (F, 3) uint8 (per body face); False when the picture stays the same."""
        colors = np.asarray(colors, dtype=np.uint8)
        if np.array_equal(self.colors, colors):
            return False
        self.colors[:] = colors
        drawn = self._drawn_colors(colors)
        if np.array_equal(self._shown, drawn):
            return False  # only faces no drawn face shows changed
        self._shown[:] = drawn
        own = self.drawn.cell_data[COLORS]
        differs = own != drawn
        changed = np.flatnonzero(differs[:, 0] | differs[:, 1] | differs[:, 2])  # 8x .any(axis=1)
        if len(changed) > REPAINT_SHARE * len(self._drawn_faces):
            own[:] = drawn
            self.drawn.GetCellData().GetArray(COLORS).Modified()
            changed = changed[:0]
        self._set_patch(changed)
        return True

    def set_points(self, vertices: np.ndarray) -> None:
        """Move the body to ``vertices`` (V, 3) (a re-fit), in place."""
        self.mesh.points[:] = vertices
        self.mesh.GetPoints().Modified()
        if self.display is not None:
            self.drawn.points[:] = np.asarray(vertices)[self.display.vertex_index]
            self.drawn.GetPoints().Modified()

    @contextlib.contextmanager
    def pickable(self):
        """The full body shown to a picker for as long as the block runs (it is not drawn)."""
        hidden = not self.pick_actor.GetVisibility()
        self.pick_actor.SetVisibility(True)
        try:
            yield self.pick_actor
        finally:
            self.pick_actor.SetVisibility(not hidden)

    def set_opacity(self, opacity: float) -> None:
        prop = self.actor.GetProperty()  # the patch shares it
        prop.SetOpacity(float(opacity))
        prop.SetBackfaceCulling(opacity >= 1.0)  # a see-through body shows its far side too


class MarkerLayer:
    """Numbered markers over one view's renderer: a small label on its colour at each 3D point, drawn over
    the bodies. With ``occlude`` a marker whose surface faces away from the camera is hidden (checked before
    every frame, so it follows the camera). The text actors are reused: an edit changes text and places."""

    FONT_SIZE = 13

    def __init__(self, renderer, occlude: bool = True) -> None:
        self.renderer = renderer
        self._actors: list[vtk.vtkTextActor] = []
        self._points = self._normals = np.zeros((0, 3))
        self._key = None
        if occlude:
            renderer.AddObserver("StartEvent", lambda *_args: self._cull())

    def set_markers(self, points: np.ndarray, normals: np.ndarray | None, labels: list[str],
                    colors: list[tuple[int, int, int]], text_colors: list[tuple[int, int, int]],
                    selected: str | None = None) -> bool:
        """Show ``labels[i]`` at ``points[i]`` on ``colors[i]`` (framed white where the label is
        ``selected``); False when nothing changed."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        key = (sorted(zip(map(tuple, points.round(5).tolist()), labels, colors)), selected)  # any order: a swap
        if key == self._key:
            return False
        self._key = key
        self._points = points
        self._normals = None if normals is None else np.asarray(normals, dtype=float).reshape(-1, 3)
        while len(self._actors) < len(labels):
            self._actors.append(self._new_actor())
        for index, actor in enumerate(self._actors):
            shown = index < len(labels)
            actor.SetVisibility(shown)
            if not shown:
                continue
            actor.SetInput(f" {labels[index]} ")
            actor.GetPositionCoordinate().SetValue(*points[index])
            prop = actor.GetTextProperty()
            prop.SetBackgroundColor(*(c / 255 for c in colors[index]))
            prop.SetColor(*(c / 255 for c in text_colors[index]))
            prop.SetFrameColor(*((1.0, 1.0, 1.0) if labels[index] == selected else (0.1, 0.1, 0.1)))
            prop.SetFrameWidth(3 if labels[index] == selected else 1)
        self._cull()
        return True

    @property
    def shown(self) -> list[str]:
        """The labels drawn (visible from the camera)."""
        return [a.GetInput().strip() for a in self._actors if a.GetVisibility()]

    def _new_actor(self) -> vtk.vtkTextActor:
        actor = vtk.vtkTextActor()
        actor.GetPositionCoordinate().SetCoordinateSystemToWorld()
        prop = actor.GetTextProperty()
        prop.SetFontSize(self.FONT_SIZE)
        prop.BoldOn()
        prop.SetJustificationToLeft()  # the label's corner at the point: the mark's colour stays in sight
        prop.SetVerticalJustificationToBottom()
        prop.SetBackgroundOpacity(1.0)
        prop.FrameOn()
        self.renderer.AddViewProp(actor)
        return actor

    def _cull(self) -> None:
        if self._normals is None or not len(self._points):
            return
        camera = np.array(self.renderer.GetActiveCamera().GetPosition())
        facing = np.einsum("ij,ij->i", self._normals, camera - self._points) > 0
        for actor, visible in zip(self._actors, facing):
            if actor.GetVisibility() != visible:
                actor.SetVisibility(bool(visible))


class MeshView(QWidget):
    """A widget holding one 3D renderer; subclasses add meshes."""

    preset_zoom = 1.0  # camera zoom after framing the scene (VTK's reset leaves wide margins)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.plotter = QtInteractor(self, auto_update=False, multi_samples=0, lighting="none")
        # A window of its own: an OpenGL widget makes Qt compose its whole native window with OpenGL on every
        # flush (software GL here), so in the main window's any label change cost a composition of the
        # whole window (about 14 ms CPU) and each render composed the whole window, not this view.
        self.plotter.setAttribute(Qt.WidgetAttribute.WA_DontCreateNativeAncestors, True)
        self.plotter.setAttribute(Qt.WidgetAttribute.WA_NativeWindow, True)
        self.plotter.add_light(pv.Light(light_type="headlight"))  # one light: cheaper in software GL
        self.plotter.set_background(BACKGROUND)
        self._render_timer = QTimer(self, singleShot=True, interval=0)
        self._render_timer.timeout.connect(self.flush_render)
        self._dirty = False
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.plotter)
        self.view_buttons = self._build_view_buttons()
        self.preset = "front"
        self._linked: list[MeshView] = []

    def _build_view_buttons(self) -> QWidget:
        """This view's own preset menu and reset button, side by side, no taller than a line of text."""
        box = QWidget(self)
        self.view_button = QToolButton(box)
        self.view_button.setText("view")
        self.view_button.setToolTip("Camera preset of this view only")
        self.view_button.setPopupMode(QToolButton.ToolButtonPopupMode.InstantPopup)
        menu = QMenu(self.view_button)
        for name in CAMERA_PRESETS:
            menu.addAction(f"from the {name}", lambda n=name: self.set_camera_preset(n))
        self.view_button.setMenu(menu)
        self.reset_button = QToolButton(box)
        self.reset_button.setText("reset")
        self.reset_button.setToolTip("Reset this view's camera")
        self.reset_button.clicked.connect(self.reset_camera)
        row = QHBoxLayout(box)
        row.setContentsMargins(0, 0, 0, 0)
        row.setSpacing(2)
        height = self.fontMetrics().height() + 2
        for button in (self.view_button, self.reset_button):
            button.setFixedHeight(height)
            button.setAutoRaise(True)
            row.addWidget(button)
        return box

    # -- camera ------------------------------------------------------------
    def set_camera_preset(self, name: str) -> None:
        """Look at the whole scene from ``name`` (one of :data:`CAMERA_PRESETS`)."""
        direction, up = CAMERA_PRESETS[name]
        self.preset = name
        bounds = np.array(self.plotter.renderer.ComputeVisiblePropBounds())
        if not np.all(np.isfinite(bounds)) or bounds[0] > bounds[1]:
            return
        center = (bounds[0::2] + bounds[1::2]) / 2
        camera = self.plotter.renderer.GetActiveCamera()
        camera.SetFocalPoint(*center)
        camera.SetPosition(*(center + np.array(direction) * 4.0))
        camera.SetViewUp(*up)
        self.plotter.renderer.ResetCamera()
        camera.Zoom(self.preset_zoom)
        self.plotter.renderer.ResetCameraClippingRange()
        self.render()

    def reset_camera(self) -> None:
        """Back to the current preset's framing."""
        self.set_camera_preset(self.preset)

    def camera_state(self) -> list[float]:
        """Position, focal point and view-up (3 each) and view angle of the camera: 10 numbers."""
        camera = self.plotter.renderer.GetActiveCamera()
        return [*camera.GetPosition(), *camera.GetFocalPoint(), *camera.GetViewUp(), camera.GetViewAngle()]

    def set_camera_state(self, state: list[float]) -> bool:
        """Put the camera exactly where :meth:`camera_state` found it; False (unchanged) for a bad state."""
        values = np.asarray(state, dtype=float).ravel()
        if values.shape != (10,) or not np.all(np.isfinite(values)) or np.allclose(values[0:3], values[3:6]):
            return False
        camera = self.plotter.renderer.GetActiveCamera()
        camera.SetPosition(*values[0:3])
        camera.SetFocalPoint(*values[3:6])
        camera.SetViewUp(*values[6:9])
        camera.SetViewAngle(float(values[9]))
        self.plotter.renderer.ResetCameraClippingRange()
        self.render()
        return True

    def sees_what_it_draws(self) -> bool:
        """Whether the centre of what the view draws lies in front of its camera and inside its picture
        (True when it draws nothing: nothing to judge by)."""
        renderer = self.plotter.renderer
        bounds = np.asarray(renderer.ComputeVisiblePropBounds(), dtype=float)
        if not np.all(np.isfinite(bounds)) or bounds[0] > bounds[1]:
            return True
        centre = (bounds[0::2] + bounds[1::2]) / 2
        camera = renderer.GetActiveCamera()
        if np.dot(centre - np.asarray(camera.GetPosition()), camera.GetDirectionOfProjection()) <= 0:
            return False
        renderer.SetWorldPoint(*centre, 1.0)
        renderer.WorldToView()
        x, y, _ = renderer.GetViewPoint()
        return abs(x) <= 1.0 and abs(y) <= 1.0

    def link_camera(self, other: "MeshView") -> None:
        """Share one camera with ``other``: moving either moves both."""
        other.plotter.renderer.SetActiveCamera(self.plotter.renderer.GetActiveCamera())
        self._linked.append(other)
        other._linked.append(self)
        for view in (self, other):
            view.plotter.iren.add_observer("InteractionEvent", view._render_linked)
        other.render()

    def unlink_cameras(self) -> None:
        """Give every linked view its own copy of the camera again."""
        for other in self._linked:
            camera = other.plotter.renderer.GetActiveCamera()
            copy = type(camera)()
            copy.DeepCopy(camera)
            other.plotter.renderer.SetActiveCamera(copy)
            other._linked.remove(self)
            other.render()
        self._linked.clear()

    def _render_linked(self, *_args) -> None:
        for view in self._linked:
            view.render()

    # -- drawing -----------------------------------------------------------
    def render(self) -> None:  # type: ignore[override]
        """Draw now."""
        self._dirty = False
        self._render_timer.stop()
        self.plotter.render()

    def request_render(self) -> None:
        """Draw once the event loop is free; many requests make one frame."""
        self._dirty = True
        self._render_timer.start()

    def flush_render(self) -> None:
        """Draw now if a frame was requested."""
        if self._dirty:
            self.render()

    def world_to_widget(self, point: np.ndarray) -> QPoint:
        """Where a 3D point appears, in this widget's Qt (y-down) pixel coordinates."""
        renderer = self.plotter.renderer
        renderer.SetWorldPoint(float(point[0]), float(point[1]), float(point[2]), 1.0)
        renderer.WorldToDisplay()
        x, y, _ = renderer.GetDisplayPoint()
        ratio = self.plotter.devicePixelRatioF()
        height = self.plotter.render_window.GetSize()[1]
        return QPoint(round(x / ratio), round((height - 1 - y) / ratio))

    def widget_to_display(self, pos: QPoint) -> tuple[float, float]:
        """Qt's y-down widget pixel -> VTK's y-up display pixel."""
        ratio = self.plotter.devicePixelRatioF()
        height = self.plotter.render_window.GetSize()[1]
        return pos.x() * ratio, height - 1 - pos.y() * ratio

    def closeEvent(self, event: QCloseEvent) -> None:  # noqa: N802
        self.close_plotter()
        super().closeEvent(event)

    def close_plotter(self) -> None:
        if getattr(self.plotter, "_closed", False):
            return
        self.plotter.close()
