"""The image of the current item: zoom (wheel), pan (drag), person boxes,
2D keypoint skeletons and the fitted meshes projected over it; boxes and
keypoints edited with the mouse.

Clicking inside a person's box emits ``person_clicked(index)``. Dragging a
keypoint emits ``keypoint_moved(index, joint, x, y)`` when released (a click
on one: ``keypoint_chosen``); the selected person's box has handles (corners
and edges resize it, the centre square moves it): ``box_changed(index, box)``;
in draw mode (:meth:`set_draw_mode`) a drag draws a new box: ``box_drawn(box)``.
Elsewhere a drag pans. Labels, handles and keypoints keep their screen size at
any zoom; :meth:`frame_boxes` zooms onto a pair. The mesh overlay is one RGBA
image (rasterised by :func:`rasterize_meshes`) whose opacity is adjustable.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
from PySide6.QtCore import QPointF, QRectF, Qt, Signal
from PySide6.QtGui import (
    QBrush, QColor, QFont, QImage, QMouseEvent, QPainter, QPainterPath, QPen, QPixmap, QTextOption, QWheelEvent,
)
from PySide6.QtWidgets import (
    QGraphicsItem, QGraphicsPixmapItem, QGraphicsRectItem, QGraphicsScene, QGraphicsSimpleTextItem, QGraphicsTextItem,
    QGraphicsView, QWidget,
)

ZOOM_STEP = 1.25
KEYPOINT_MIN_CONFIDENCE = 0.1
GRAB_PX = 8  # how near (screen pixels) a keypoint or a box handle is grabbed
KEYPOINT_PX = 3.5  # keypoint radius on screen (A/B and the selected person: 4.5)
LABEL_PX = {"pair": 16, "other": 11}  # label font size on screen
HANDLE_PX = 5
FRAME_MARGIN = 0.3  # room around a framed pair, as a share of its size
DIMMED_OPACITY = 0.4
FIXED_SIZE = QGraphicsItem.GraphicsItemFlag.ItemIgnoresTransformations


@dataclasses.dataclass
class PersonOverlay:
    """What the image shows of one person.

    Attributes:
        box: (x0, y0, x1, y1) pixels.
        keypoints: (K, 3) x, y, confidence in pixels, or None.
        layout: keypoint layout name (``coco17``, ``body25``).
        color: (r, g, b) 0..255.
        role: "A", "B" or "" (not in the current pair).
        idx: the person's id in the image (its label).
        dimmed: drawn faint (not in the pair in focus).
        selected: the person box edits act on (handles drawn).
    """

    box: tuple[float, float, float, float]
    keypoints: np.ndarray | None
    layout: str
    color: tuple[int, int, int]
    role: str = ""
    idx: int = -1
    dimmed: bool = False
    selected: bool = False


def numpy_to_qimage(image: np.ndarray) -> QImage:
    """(H, W, 3|4) uint8 -> a QImage owning a copy of the pixels."""
    image = np.ascontiguousarray(image)
    height, width = image.shape[:2]
    fmt = QImage.Format.Format_RGBA8888 if image.shape[2] == 4 else QImage.Format.Format_RGB888
    return QImage(image.data, width, height, image.strides[0], fmt).copy()


def rasterize_meshes(size: tuple[int, int], meshes: list[tuple[np.ndarray, np.ndarray, tuple[int, int, int]]],
                     style: str = "silhouette") -> np.ndarray:
    """RGBA (H, W, 4) image of projected meshes ``[(pixels (V, 2), faces, colour)]``.

    ``style`` is ``silhouette`` (filled) or ``wireframe`` (triangle edges).
    """
    height, width = size
    canvas = np.zeros((height, width, 4), dtype=np.uint8)
    for pixels, faces, color in meshes:
        triangles = np.round(pixels[faces] * 4).astype(np.int32)  # 2 fractional bits
        rgba = (*color, 255)
        if style == "wireframe":
            cv2.polylines(canvas, list(triangles), True, rgba, 1, cv2.LINE_8, shift=2)
        else:
            cv2.fillPoly(canvas, list(triangles), rgba, cv2.LINE_8, shift=2)
    return canvas


class ImageView(QGraphicsView):
    """See the module docstring."""

    person_clicked = Signal(int)
    keypoint_moved = Signal(int, int, float, float)  # person index, joint, x, y (image pixels)
    keypoint_chosen = Signal(int, int)  # person index, joint
    box_changed = Signal(int, list)  # person index, [x0, y0, x1, y1]
    box_drawn = Signal(list)  # [x0, y0, x1, y1]
    draw_mode_changed = Signal(bool)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setScene(QGraphicsScene(self))
        # The viewport paints into a window of its own: in the main window the 3D views (OpenGL widgets)
        # make Qt compose the whole window with OpenGL on every flush, which held a keypoint drag to
        # about 40 frames per CPU second (its own window: about 600).
        self.viewport().setAttribute(Qt.WidgetAttribute.WA_DontCreateNativeAncestors, True)
        self.viewport().setAttribute(Qt.WidgetAttribute.WA_NativeWindow, True)
        self.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        self.setDragMode(QGraphicsView.DragMode.ScrollHandDrag)
        self.setTransformationAnchor(QGraphicsView.ViewportAnchor.AnchorUnderMouse)
        self.setViewportUpdateMode(QGraphicsView.ViewportUpdateMode.SmartViewportUpdate)
        self.setBackgroundBrush(QColor("#1e1f22"))
        self._image_item: QGraphicsPixmapItem | None = None
        self._overlay_item: QGraphicsPixmapItem | None = None
        self._person_items: list = []
        self._error_items: list = []
        self._boxes: list[QRectF] = []
        self._persons: list[PersonOverlay] = []
        self._points: list[np.ndarray | None] = []  # per person: (K, 3) keypoints as drawn (moved while dragged)
        self._grabbable: dict[int, np.ndarray] = {}  # person -> (K,) the keypoints drawn (and so draggable)
        self._skeletons: dict[int, list] = {}  # person -> its path items (bones, dots, rings), redrawn on a drag
        self._rects: dict[int, QGraphicsRectItem] = {}
        self._handles: list = []
        self._items_of: dict[int, list] = {}  # person -> every item drawn for it
        self._press = None
        self._drag: tuple | None = None
        self._rubber: QGraphicsRectItem | None = None
        self.draw_mode = False
        self.message: QGraphicsTextItem | None = None
        self.overlay_opacity = 0.45
        self._overlay_pixmaps: list[tuple[np.ndarray, QPixmap]] = []  # the last two overlays shown

    # -- content ---------------------------------------------------------------
    def set_image(self, image: np.ndarray | QImage | None) -> None:
        """Show a new image (clears boxes and overlay) and fit it in the view."""
        self.scene().clear()
        self._overlay_item, self._person_items, self._boxes, self._error_items = None, [], [], []
        self._persons, self._points, self._grabbable, self._skeletons, self._rects, self._handles = [], [], {}, {}, {}, []
        self._items_of = {}
        self._drag = self._rubber = None
        self.message = None  # the text shown instead of a missing image
        if image is None:
            self._image_item = None
            return
        qimage = image if isinstance(image, QImage) else numpy_to_qimage(image)
        self._image_item = self.scene().addPixmap(QPixmap.fromImage(qimage))
        self._image_item.setZValue(0)
        self.scene().setSceneRect(QRectF(qimage.rect()))
        self.fit_image()

    def show_frame(self, image: np.ndarray) -> None:
        """Another frame of the same video: only the pixels change (zoom, persons and overlay stay)."""
        if self._image_item is None or (self._image_item.pixmap().width(), self._image_item.pixmap().height()) \
                != (image.shape[1], image.shape[0]):
            self.set_image(image)
        else:
            self._frame_pixels = np.ascontiguousarray(image)  # kept while shown: the pixmap may share them
            pixels = self._frame_pixels
            self._image_item.setPixmap(QPixmap.fromImage(QImage(pixels.data, pixels.shape[1], pixels.shape[0],
                                                                pixels.strides[0], QImage.Format.Format_RGB888)))

    def show_message(self, text: str, size: tuple[int, int] | None = None) -> None:
        """Say ``text`` over the empty view (no image). With the image's ``size`` (width, height) the
        text sits in an empty frame of that size, so the persons' boxes are drawn where they belong."""
        self.set_image(None)
        width, height = size if size and all(size) else (max(400, self.viewport().width() - 40), 300)
        frame = self.scene().addRect(QRectF(0, 0, width, height), QPen(QColor("#5a5d63"), 0),
                                     QBrush(QColor("#26282c")))
        frame.setZValue(-1)
        self.message = QGraphicsTextItem(text)
        self.message.setDefaultTextColor(QColor("#f0c040"))
        font = QFont()
        font.setPixelSize(max(12, int(width / 32)))
        self.message.setFont(font)
        option = QTextOption(Qt.AlignmentFlag.AlignCenter)
        option.setWrapMode(QTextOption.WrapMode.WrapAtWordBoundaryOrAnywhere)
        self.message.document().setDefaultTextOption(option)
        self.message.setTextWidth(width * 0.9)
        self.message.setPos(width * 0.05, height * 0.04)  # above the persons, who stand in the middle
        self.message.setZValue(2)
        self.scene().addItem(self.message)
        self.scene().setSceneRect(QRectF(0, 0, width, height))
        self.fit_image()

    def fit_image(self) -> None:
        """Zoom so that the whole image is visible."""
        if self._image_item is not None:
            self.fitInView(self._image_item, Qt.AspectRatioMode.KeepAspectRatio)
        elif self.message is not None:
            self.fitInView(self.scene().sceneRect(), Qt.AspectRatioMode.KeepAspectRatio)

    def frame_boxes(self, boxes: list[tuple[float, float, float, float]]) -> None:
        """Zoom onto ``boxes`` (the pair in focus) with some room around them."""
        boxes = [b for b in boxes if b is not None]
        if not boxes:
            return
        x0, y0 = min(b[0] for b in boxes), min(b[1] for b in boxes)
        x1, y1 = max(b[2] for b in boxes), max(b[3] for b in boxes)
        room = FRAME_MARGIN * max(x1 - x0, y1 - y0, 1.0)
        self.fitInView(QRectF(x0 - room, y0 - room, x1 - x0 + 2 * room, y1 - y0 + 2 * room),
                       Qt.AspectRatioMode.KeepAspectRatio)

    def set_persons(self, persons: list[PersonOverlay]) -> None:
        """Draw every person's box, label and skeleton; the pair's (A, B) bold, the others faint. The same
        persons again (another pair of the photo, a swap) redraw only those whose look changed."""
        if len(persons) == len(self._persons) and all(map(_same_person, self._persons, self._points, persons)) \
                and all(rect.rect() == self._boxes[k] for k, rect in self._rects.items()):  # no box left dragged
            for index, (old, new) in enumerate(zip(self._persons, persons)):
                if not _same_look(old, new):
                    self._redraw_person(index, new)
            return
        scene = self.scene()
        for item in self._person_items:
            scene.removeItem(item)
        self._person_items, self._boxes, self._persons, self._points = [], [], list(persons), []
        self._grabbable, self._skeletons, self._rects, self._handles, self._items_of = {}, {}, {}, [], {}
        for index, person in enumerate(persons):
            self._draw_person(index, person)

    def _redraw_person(self, index: int, person: PersonOverlay) -> None:
        """Draw person ``index`` anew (its items replaced, the others left alone)."""
        old = self._items_of.pop(index, [])
        for item in old:
            self.scene().removeItem(item)
        gone = {id(item) for item in old}
        self._person_items = [item for item in self._person_items if id(item) not in gone]
        self._handles = [item for item in self._handles if id(item) not in gone]
        self._persons[index] = person
        self._skeletons.pop(index, None)
        self._grabbable.pop(index, None)
        self._draw_person(index, person)

    def _draw_person(self, index: int, person: PersonOverlay) -> None:
        first = len(self._person_items)
        color = QColor(*person.color)
        x0, y0, x1, y1 = person.box
        rect = QRectF(QPointF(x0, y0), QPointF(x1, y1)).normalized()
        _put(self._boxes, index, rect)
        focus = bool(person.role) or person.selected
        pen = QPen(QColor("#ffffff") if person.selected and not person.role else color, 3.5 if focus else 1.2)
        pen.setCosmetic(True)
        if not person.role:
            pen.setStyle(Qt.PenStyle.DashLine)
        box = self.scene().addRect(rect, pen)
        self._rects[index] = box
        self._add(box, person)
        tag = f"{person.role} #{person.idx}" if person.role else f"#{person.idx}"
        self._label(tag, color, QPointF(x0, y0), "pair" if focus else "other", person)
        keypoints = None if person.keypoints is None else np.array(person.keypoints, dtype=float)
        _put(self._points, index, keypoints)
        if keypoints is not None:
            self._draw_skeleton(index, keypoints, person, color)
        if person.selected:
            self._draw_handles(index)
        self._items_of[index] = self._person_items[first:]

    def _label(self, text: str, color: QColor, at: QPointF, size: str, person: PersonOverlay) -> None:
        """A label of constant screen size on a dark plate, at the box's top-left corner."""
        label = QGraphicsSimpleTextItem(text)
        font = label.font()
        font.setPixelSize(LABEL_PX[size])
        font.setBold(True)
        label.setFont(font)
        label.setBrush(QBrush(color))
        bounds = label.boundingRect().adjusted(-3, -1, 3, 1)
        plate = QGraphicsRectItem(bounds)
        plate.setBrush(QBrush(QColor(0, 0, 0, 170)))
        plate.setPen(QPen(Qt.PenStyle.NoPen))
        plate.setFlag(FIXED_SIZE, True)
        label.setParentItem(plate)
        plate.setPos(at)
        self.scene().addItem(plate)
        self._add(plate, person, z=4 if size == "pair" else 3)

    def _draw_skeleton(self, index: int, keypoints: np.ndarray, person: PersonOverlay, color: QColor) -> None:
        """Bones, dots and (for A, B and the selected person) rings at hidden keypoints: a few path items
        per person, the dots drawn as round caps of a cosmetic pen so they keep their screen size."""
        focus = bool(person.role) or person.selected
        visible = keypoint_visible(keypoints)
        placed = np.any(keypoints[:, :2] != 0, axis=1)  # (0, 0): a joint the detector did not find
        self._grabbable[index] = placed if focus else visible & placed
        bone_pen = QPen(color, 2.5 if focus else 1.5)
        dot = 2 * (KEYPOINT_PX + (1.0 if focus else 0.0))
        pens = [(2, bone_pen)]
        if focus:
            pens.append((3, _round_pen(QColor("#000000"), dot + 2)))  # an outline under the dots
        pens += [(3.1, _round_pen(color, dot)), (3, _round_pen(color, dot + 3)),
                 (3.1, _round_pen(QColor(0, 0, 0, 220), dot - 2))]  # rings: a dark dot on a coloured one
        items = []
        for z, pen in pens:
            pen.setCosmetic(True)
            item = self.scene().addPath(QPainterPath(), pen)
            self._add(item, person, z=z)
            items.append(item)
        self._skeletons[index] = items
        self._update_skeleton(index)

    def _update_skeleton(self, index: int) -> None:
        from contactlab.body.keypoints import EDGES  # the body package imports torch: not at start-up

        person, keypoints, items = self._persons[index], self._points[index], self._skeletons[index]
        visible = keypoint_visible(keypoints)
        bones, dots, rings = QPainterPath(), QPainterPath(), QPainterPath()
        for a, b in EDGES.get(person.layout, []):
            if a < len(keypoints) and b < len(keypoints) and visible[a] and visible[b]:
                bones.moveTo(*keypoints[a, :2])
                bones.lineTo(*keypoints[b, :2])
        for joint, (x, y) in enumerate(keypoints[:, :2]):
            if self._grabbable[index][joint]:
                target = dots if visible[joint] else rings
                target.moveTo(x, y)
                target.lineTo(x + 1e-3, y)  # a round cap: a dot of the pen's width on screen
        paths = [bones] + ([dots] if len(items) == 5 else []) + [dots, rings, rings]
        for item, path in zip(items, paths):
            item.setPath(path)

    def _draw_handles(self, index: int) -> None:
        rect = self._boxes[index]
        for point in (*_corners(rect), rect.center()):
            handle = self.scene().addRect(-HANDLE_PX, -HANDLE_PX, 2 * HANDLE_PX, 2 * HANDLE_PX,
                                          QPen(QColor("#000000"), 1), QBrush(QColor("#ffffff")))
            handle.setFlag(FIXED_SIZE, True)
            handle.setPos(point)
            handle.setZValue(5)
            self._person_items.append(handle)
            self._handles.append(handle)

    def _add(self, item, person: PersonOverlay | None = None, z: float = 2) -> None:
        item.setZValue(z + (0.5 if person is not None and person.role else 0))
        if person is not None and person.dimmed:
            item.setOpacity(DIMMED_OPACITY)
        self._person_items.append(item)

    def set_overlay(self, rgba: np.ndarray | None) -> None:
        """Show (or hide with None) the projected-mesh overlay, an (H, W, 4) image (not changed after: one
        of the last two shown again, e.g. a swap and its undo, reuses its pixmap)."""
        if self._overlay_item is not None:
            self.scene().removeItem(self._overlay_item)
            self._overlay_item = None
        if rgba is not None:
            pixmap = next((p for shown, p in self._overlay_pixmaps if shown is rgba), None)
            if pixmap is None:
                pixmap = QPixmap.fromImage(numpy_to_qimage(rgba))
                self._overlay_pixmaps = [(rgba, pixmap)] + self._overlay_pixmaps[:1]
            self._overlay_item = self.scene().addPixmap(pixmap)
            self._overlay_item.setZValue(1)
            self._overlay_item.setOpacity(self.overlay_opacity)

    def set_error_lines(self, segments: np.ndarray, color: tuple[int, int, int] = (255, 40, 40)) -> None:
        """Draw reprojection errors: ``segments`` (N, 4) x0, y0 (target), x1, y1 (model), in pixels."""
        for item in self._error_items:
            self.scene().removeItem(item)
        self._error_items = []
        pen = QPen(QColor(*color), 2)
        pen.setCosmetic(True)
        radius = max(2.0, self.sceneRect().height() / 300)
        for x0, y0, x1, y1 in np.asarray(segments, dtype=float).reshape(-1, 4):
            for item in (self.scene().addLine(x0, y0, x1, y1, pen),
                         self.scene().addEllipse(x1 - radius, y1 - radius, 2 * radius, 2 * radius, pen)):
                item.setZValue(3)
                self._error_items.append(item)

    @property
    def num_error_lines(self) -> int:
        return len(self._error_items) // 2

    def set_overlay_opacity(self, opacity: float) -> None:
        self.overlay_opacity = float(opacity)
        if self._overlay_item is not None:
            self._overlay_item.setOpacity(self.overlay_opacity)

    # -- interaction ---------------------------------------------------------
    def set_draw_mode(self, on: bool) -> None:
        """In draw mode the next drag draws a new person's box (then the mode ends)."""
        if on != self.draw_mode:
            self.draw_mode = on
            self.viewport().setCursor(Qt.CursorShape.CrossCursor if on else Qt.CursorShape.OpenHandCursor)
            self.draw_mode_changed.emit(on)

    def wheelEvent(self, event: QWheelEvent) -> None:  # noqa: N802
        factor = ZOOM_STEP if event.angleDelta().y() > 0 else 1 / ZOOM_STEP
        self.scale(factor, factor)

    def keypoint_at(self, pos) -> tuple[int, int] | None:
        """(person index, joint) of the keypoint drawn nearest to viewport ``pos`` within the grab distance
        (A, B and the selected person before the others)."""
        t = self.viewportTransform()
        best = None
        for index, keypoints in enumerate(self._points):
            if keypoints is None or index not in self._grabbable:
                continue
            x = t.m11() * keypoints[:, 0] + t.m21() * keypoints[:, 1] + t.dx() - pos.x()
            y = t.m12() * keypoints[:, 0] + t.m22() * keypoints[:, 1] + t.dy() - pos.y()
            distance = np.where(self._grabbable[index], x * x + y * y, np.inf)
            joint = int(np.argmin(distance))
            person = self._persons[index]
            rank = (0 if person.role or person.selected else 1, float(distance[joint]))
            if distance[joint] <= GRAB_PX ** 2 and (best is None or rank < best[0]):
                best = (rank, index, joint)
        return None if best is None else (best[1], best[2])

    def box_handle_at(self, pos) -> tuple[int, str] | None:
        """(person index, handle) of the selected box's handle under viewport ``pos``: ``move`` (the centre
        square), a corner (``tl``, ``tr``, ``bl``, ``br``) or an edge (``l``, ``r``, ``t``, ``b``)."""
        for index, person in enumerate(self._persons):
            if not person.selected:
                continue
            rect = self._boxes[index]
            screen = [self.mapFromScene(p) for p in (rect.topLeft(), rect.bottomRight(), rect.center())]
            (left, top), (right, bottom) = (screen[0].x(), screen[0].y()), (screen[1].x(), screen[1].y())
            if abs(pos.x() - screen[2].x()) <= GRAB_PX and abs(pos.y() - screen[2].y()) <= GRAB_PX:
                return index, "move"
            near_x = {"l": abs(pos.x() - left) <= GRAB_PX, "r": abs(pos.x() - right) <= GRAB_PX}
            near_y = {"t": abs(pos.y() - top) <= GRAB_PX, "b": abs(pos.y() - bottom) <= GRAB_PX}
            inside_x = left - GRAB_PX <= pos.x() <= right + GRAB_PX
            inside_y = top - GRAB_PX <= pos.y() <= bottom + GRAB_PX
            side_x = next((k for k, v in near_x.items() if v), "")
            side_y = next((k for k, v in near_y.items() if v), "")
            if side_x and side_y:
                return index, side_y + side_x
            if side_x and inside_y:
                return index, side_x
            if side_y and inside_x:
                return index, side_y
        return None

    def mousePressEvent(self, event: QMouseEvent) -> None:  # noqa: N802
        pos = event.position().toPoint()
        self._press = pos
        if event.button() == Qt.MouseButton.LeftButton:
            scene = self.mapToScene(pos)
            if self.draw_mode:
                self._drag = ("draw", scene)
                pen = QPen(QColor("#ffffff"), 2, Qt.PenStyle.DashLine)
                pen.setCosmetic(True)
                self._rubber = self.scene().addRect(QRectF(scene, scene), pen)
                self._rubber.setZValue(6)
                return
            handle = self.box_handle_at(pos)
            if handle is not None:
                self._drag = ("box", handle[0], handle[1], scene, QRectF(self._boxes[handle[0]]))
                return
            hit = self.keypoint_at(pos)
            if hit is not None:
                self._drag = ("keypoint", *hit)
                return
        super().mousePressEvent(event)

    def mouseMoveEvent(self, event: QMouseEvent) -> None:  # noqa: N802
        if self._drag is None:
            super().mouseMoveEvent(event)
            return
        scene = self.mapToScene(event.position().toPoint())
        kind = self._drag[0]
        if kind == "draw":
            self._rubber.setRect(QRectF(self._drag[1], scene).normalized())
        elif kind == "box":
            _, index, handle, start, rect = self._drag
            moved = _moved_rect(rect, handle, scene - start)
            self._rects[index].setRect(moved)
            for item, point in zip(self._handles, (*_corners(moved), moved.center())):
                item.setPos(point)
        else:
            self._move_keypoint(self._drag[1], self._drag[2], scene)

    def _move_keypoint(self, index: int, joint: int, scene: QPointF) -> None:
        """Redraw the dragged person's skeleton only (drags stay smooth on crowded photos)."""
        self._points[index][joint, :2] = (scene.x(), scene.y())
        if not keypoint_visible(self._points[index][joint:joint + 1])[0]:
            self._points[index][joint, 2] = 1.0  # dragged: seen (as stored on release)
        self._update_skeleton(index)

    def mouseReleaseEvent(self, event: QMouseEvent) -> None:  # noqa: N802
        pos = event.position().toPoint()
        clicked = self._press is not None and (pos - self._press).manhattanLength() <= 4
        drag, self._drag, self._press = self._drag, None, None
        if drag is None:
            super().mouseReleaseEvent(event)
            if clicked:
                self._click(self.mapToScene(pos))
            return
        kind = drag[0]
        if kind == "draw":
            rect = self._rubber.rect()
            self.scene().removeItem(self._rubber)
            self._rubber = None
            self.set_draw_mode(False)
            if not clicked:
                self.box_drawn.emit([rect.left(), rect.top(), rect.right(), rect.bottom()])
        elif kind == "box":
            rect = self._rects[drag[1]].rect()
            if clicked:
                self._click(self.mapToScene(pos))
            else:
                self.box_changed.emit(drag[1], [rect.left(), rect.top(), rect.right(), rect.bottom()])
        elif clicked:
            self.keypoint_chosen.emit(drag[1], drag[2])
        else:
            x, y = self._points[drag[1]][drag[2], :2]
            self.keypoint_moved.emit(drag[1], drag[2], float(x), float(y))

    def _click(self, point: QPointF) -> None:
        """Emit the person whose box contains ``point`` and whose centre is nearest to it."""
        inside = [
            ((rect.center().x() - point.x()) ** 2 + (rect.center().y() - point.y()) ** 2, index)
            for index, rect in enumerate(self._boxes) if rect.contains(point)
        ]
        if inside:
            self.person_clicked.emit(min(inside)[1])

    def scene_to_widget(self, x: float, y: float):
        """Where image pixel (x, y) is in this widget's viewport (for tests and tools)."""
        return self.mapFromScene(QPointF(x, y))


def keypoint_visible(keypoints: np.ndarray) -> np.ndarray:
    """(K,) bool: the keypoints confident enough to draw as seen."""
    if keypoints.shape[1] > 2:
        return keypoints[:, 2] > KEYPOINT_MIN_CONFIDENCE
    return np.ones(len(keypoints), bool)


def _same_person(old: PersonOverlay, drawn: np.ndarray | None, new: PersonOverlay) -> bool:
    """The same person drawn at the same place (box, layout, and keypoints as drawn: a drag moves them)."""
    if (old.idx, old.layout, tuple(old.box)) != (new.idx, new.layout, tuple(new.box)):
        return False
    if drawn is None or new.keypoints is None:
        return drawn is None and new.keypoints is None
    return np.array_equal(drawn, np.asarray(new.keypoints, dtype=float))


def _same_look(old: PersonOverlay, new: PersonOverlay) -> bool:
    return (tuple(old.color), old.role, old.dimmed, old.selected) == (tuple(new.color), new.role, new.dimmed,
                                                                       new.selected)


def _put(values: list, index: int, value) -> None:
    """``values[index] = value``, appending when ``index`` is the next one."""
    if index < len(values):
        values[index] = value
    else:
        values.append(value)


def _round_pen(color: QColor, width: float) -> QPen:
    pen = QPen(color, width)
    pen.setCapStyle(Qt.PenCapStyle.RoundCap)
    return pen


def _corners(rect: QRectF) -> tuple[QPointF, ...]:
    return rect.topLeft(), rect.topRight(), rect.bottomLeft(), rect.bottomRight()


def _moved_rect(rect: QRectF, handle: str, delta: QPointF) -> QRectF:
    """``rect`` with ``handle`` (``move``, an edge or a corner) dragged by ``delta`` scene pixels."""
    if handle == "move":
        return rect.translated(delta)
    left, top, right, bottom = rect.left(), rect.top(), rect.right(), rect.bottom()
    if "l" in handle:
        left += delta.x()
    if "r" in handle:
        right += delta.x()
    if "t" in handle:
        top += delta.y()
    if "b" in handle:
        bottom += delta.y()
    return QRectF(QPointF(left, top), QPointF(right, bottom)).normalized()
