"""A body in a neutral pose, coloured per face, that reports what is clicked.

A click (press and release within a few pixels, so camera drags do not pick)
runs a ``vtkCellPicker`` at that screen position (with a cell locator: well
under 1 ms), on the full
body even when a lighter :class:`~contactlab.app.views.mesh_view.DisplayMesh`
is drawn (the face ids are the full mesh's), and emits
``picked(face, vertex, region)``; moving the mouse emits ``hovered(region)``
when the region under it changes (-1 off the body). Highlights are drawn by
rewriting the face-colour array in place: the mesh is added once; the
correspondences' numbers are markers (:class:`MarkerLayer`, hidden on the far
side of the body). Redraws are coalesced (one frame per event-loop turn) and
asked only when colours or markers changed; the clicked view draws first.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import vtk
from PySide6.QtCore import QEvent, QObject, QPoint, Qt, Signal
from PySide6.QtWidgets import QWidget

from contactlab.app.views.mesh_view import ColoredBody, DisplayMesh, MarkerLayer, MeshView

CLICK_SLOP_PX = 4


@dataclasses.dataclass(frozen=True)
class Pick:
    """One pick: the face hit, its vertex nearest the hit point, and its region."""

    face: int
    vertex: int
    region: int
    position: tuple[float, float, float]


class PickView(MeshView):
    """One person's body to click on; see the module docstring."""

    picked = Signal(int, int, int)
    hovered = Signal(int)
    ctrl_clicked = Signal(int)  # a face clicked with Ctrl held: select what is drawn there
    preset_zoom = 1.3

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._mesh = self._body = None
        self._faces = np.zeros((0, 3), dtype=np.int64)
        self._face_region = np.zeros(0, dtype=np.int64)
        self._picker = vtk.vtkCellPicker()
        self._picker.SetTolerance(0.0005)
        self._picker.PickFromListOn()
        self._press: QPoint | None = None
        self._hovered_region = -1
        self.markers = MarkerLayer(self.plotter.renderer, occlude=True)
        self.plotter.setMouseTracking(True)
        self.plotter.installEventFilter(self)

    # -- content -------------------------------------------------------------
    def set_body(self, vertices: np.ndarray, faces: np.ndarray, face_region: np.ndarray,
                 face_colors: np.ndarray, display: DisplayMesh | None = None) -> None:
        """Show one body (drawn as ``display`` when given; picks are on the full body); ``face_region``
        maps faces to the region ids emitted."""
        self.plotter.clear_actors()
        self._faces = np.asarray(faces, dtype=np.int64)
        self._face_region = np.asarray(face_region, dtype=np.int64)
        self._body = ColoredBody(self.plotter, vertices, self._faces, face_colors, display, lighting=True)
        self._mesh = self._body.mesh
        self._picker.InitializePickList()
        self._picker.AddPickList(self._body.pick_actor)
        self._picker.RemoveAllLocators()
        locator = vtk.vtkStaticCellLocator()  # the ray meets the same faces, found in a fraction of a ms
        locator.SetDataSet(self._mesh)
        locator.BuildLocator()
        self._picker.AddLocator(locator)
        self.set_camera_preset(self.preset)

    def set_face_colors(self, face_colors: np.ndarray) -> None:
        """Recolour every face (``(F, 3)`` uint8) and redraw (only when they changed)."""
        if self._body is not None and self._body.set_colors(face_colors):
            self.request_render()

    def set_markers(self, points: np.ndarray, normals: np.ndarray, labels: list[str], colors, text_colors,
                    selected: str | None = None) -> None:
        """Numbered markers (see :class:`MarkerLayer`); redrawn only when they changed."""
        if self.markers.set_markers(points, normals, labels, colors, text_colors, selected):
            self.request_render()

    @property
    def face_colors(self) -> np.ndarray:
        """The colours shown, (F, 3) uint8 (one array, kept)."""
        return self._body.colors if self._body is not None else np.zeros((0, 3), np.uint8)

    def face_center(self, face: int) -> np.ndarray:
        return np.asarray(self._mesh.points)[self._faces[face]].mean(axis=0)

    def widget_position_of_face(self, face: int) -> QPoint:
        """Where the centre of ``face`` appears in the interactor widget (Qt pixels)."""
        return self.world_to_widget(self.face_center(face))

    # -- picking ---------------------------------------------------------------
    def pick_at(self, pos: QPoint) -> Pick | None:
        """The face under the widget pixel ``pos`` (Qt coordinates), or None."""
        if self._mesh is None:
            return None
        x, y = self.widget_to_display(pos)
        with self._body.pickable():
            self._picker.Pick(x, y, 0.0, self.plotter.renderer)
        face = int(self._picker.GetCellId())
        if face < 0:
            return None
        hit = np.array(self._picker.GetPickPosition())
        corners = self._faces[face]
        nearest = int(corners[np.argmin(np.linalg.norm(np.asarray(self._mesh.points)[corners] - hit, axis=1))])
        return Pick(face, nearest, int(self._face_region[face]), tuple(hit))

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:  # noqa: N802
        kind = event.type()
        if kind == QEvent.Type.MouseButtonPress and event.button() == Qt.MouseButton.LeftButton:
            self._press = event.position().toPoint()
        elif kind == QEvent.Type.MouseButtonRelease and event.button() == Qt.MouseButton.LeftButton:
            pos, press, self._press = event.position().toPoint(), self._press, None
            if press is not None and (pos - press).manhattanLength() <= CLICK_SLOP_PX:
                self._end_rotation_quietly(event)
                self._click(pos, bool(event.modifiers() & Qt.KeyboardModifier.ControlModifier))
                return True  # handled (VTK has seen it)
        elif kind == QEvent.Type.MouseMove and event.buttons() == Qt.MouseButton.NoButton:
            self._hover(event.position().toPoint())
        elif kind == QEvent.Type.Leave:
            self._set_hovered(-1)
        return False

    def _end_rotation_quietly(self, event: QEvent) -> None:
        """Let VTK end the rotation the press began without the frame it renders then: a click did not move
        the camera (the moves rendered), and its highlight is drawn next (one frame, not two)."""
        interactor = self.plotter.iren.interactor
        interactor.EnableRenderOff()
        try:
            self.plotter.mouseReleaseEvent(event)
        finally:
            interactor.EnableRenderOn()

    def _click(self, pos: QPoint, ctrl: bool = False) -> None:
        pick = self.pick_at(pos)
        if pick is not None and ctrl:
            self.ctrl_clicked.emit(pick.face)
        elif pick is not None:
            self.picked.emit(pick.face, pick.vertex, pick.region)
            self.flush_render()  # the clicked view shows its highlight before the others

    def _hover(self, pos: QPoint) -> None:
        pick = self.pick_at(pos)
        self._set_hovered(-1 if pick is None else pick.region)

    def _set_hovered(self, region: int) -> None:
        if region != self._hovered_region:
            self._hovered_region = region
            self.hovered.emit(region)
