"""The image of the current item: zoom (wheel), pan (drag), person boxes,
2D keypoint skeletons and the fitted meshes projected over it.

Clicking inside a person's box emits ``person_clicked(index)``. The mesh
overlay is one RGBA image (rasterised by :func:`rasterize_meshes`) whose
opacity is adjustable.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
from PySide6.QtCore import QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QBrush, QColor, QFont, QImage, QMouseEvent, QPainter, QPen, QPixmap, QTextOption, QWheelEvent
from PySide6.QtWidgets import QGraphicsPixmapItem, QGraphicsScene, QGraphicsTextItem, QGraphicsView, QWidget

ZOOM_STEP = 1.25
KEYPOINT_MIN_CONFIDENCE = 0.1


@dataclasses.dataclass
class PersonOverlay:
    """What the image shows of one person.

    Attributes:
        box: (x0, y0, x1, y1) pixels.
        keypoints: (K, 3) x, y, confidence in pixels, or None.
        layout: keypoint layout name (``coco17``, ``body25``).
        color: (r, g, b) 0..255.
        role: "A", "B" or "" (not in the current pair).
    """

    box: tuple[float, float, float, float]
    keypoints: np.ndarray | None
    layout: str
    color: tuple[int, int, int]
    role: str = ""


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

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setScene(QGraphicsScene(self))
        self.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        self.setDragMode(QGraphicsView.DragMode.ScrollHandDrag)
        self.setTransformationAnchor(QGraphicsView.ViewportAnchor.AnchorUnderMouse)
        self.setBackgroundBrush(QColor("#1e1f22"))
        self._image_item: QGraphicsPixmapItem | None = None
        self._overlay_item: QGraphicsPixmapItem | None = None
        self._person_items: list = []
        self._error_items: list = []
        self._boxes: list[QRectF] = []
        self._press = None
        self.message: QGraphicsTextItem | None = None
        self.overlay_opacity = 0.45

    # -- content ---------------------------------------------------------------
    def set_image(self, image: np.ndarray | QImage | None) -> None:
        """Show a new image (clears boxes and overlay) and fit it in the view."""
        self.scene().clear()
        self._overlay_item, self._person_items, self._boxes, self._error_items = None, [], [], []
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

    def set_persons(self, persons: list[PersonOverlay]) -> None:
        """Draw every person's box and skeleton; pair members get thicker boxes and a label."""
        for item in self._person_items:
            self.scene().removeItem(item)
        self._person_items, self._boxes = [], []
        for person in persons:
            self._draw_person(person)

    def _draw_person(self, person: PersonOverlay) -> None:
        color = QColor(*person.color)
        x0, y0, x1, y1 = person.box
        rect = QRectF(QPointF(x0, y0), QPointF(x1, y1))
        self._boxes.append(rect)
        pen = QPen(color, 4 if person.role else 1.5)
        pen.setCosmetic(True)
        if not person.role:
            pen.setStyle(Qt.PenStyle.DashLine)
        self._add(self.scene().addRect(rect, pen))
        if person.role:
            label = self.scene().addSimpleText(person.role)
            label.setBrush(QBrush(color))
            font = label.font()
            font.setPointSizeF(max(10.0, rect.height() / 18))
            font.setBold(True)
            label.setFont(font)
            label.setPos(x0 + 4, y0 + 2)
            self._add(label)
        if person.keypoints is not None:
            self._draw_skeleton(np.asarray(person.keypoints, dtype=float), person.layout, color)

    def _draw_skeleton(self, keypoints: np.ndarray, layout: str, color: QColor) -> None:
        from contactlab.body.keypoints import EDGES  # the body package imports torch: not at start-up

        pen = QPen(color, 2.5)
        pen.setCosmetic(True)
        visible = keypoints[:, 2] > KEYPOINT_MIN_CONFIDENCE if keypoints.shape[1] > 2 else np.ones(len(keypoints), bool)
        for a, b in EDGES.get(layout, []):
            if a < len(keypoints) and b < len(keypoints) and visible[a] and visible[b]:
                self._add(self.scene().addLine(*keypoints[a, :2], *keypoints[b, :2], pen))
        radius = max(2.0, self.sceneRect().height() / 250)
        for x, y in keypoints[visible, :2]:
            self._add(self.scene().addEllipse(x - radius, y - radius, 2 * radius, 2 * radius, pen, QBrush(color)))

    def _add(self, item) -> None:
        item.setZValue(2)
        self._person_items.append(item)

    def set_overlay(self, rgba: np.ndarray | None) -> None:
        """Show (or hide with None) the projected-mesh overlay, an (H, W, 4) image."""
        if self._overlay_item is not None:
            self.scene().removeItem(self._overlay_item)
            self._overlay_item = None
        if rgba is not None:
            self._overlay_item = self.scene().addPixmap(QPixmap.fromImage(numpy_to_qimage(rgba)))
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
    def wheelEvent(self, event: QWheelEvent) -> None:  # noqa: N802
        factor = ZOOM_STEP if event.angleDelta().y() > 0 else 1 / ZOOM_STEP
        self.scale(factor, factor)

    def mousePressEvent(self, event: QMouseEvent) -> None:  # noqa: N802
        self._press = event.position().toPoint()
        super().mousePressEvent(event)

    def mouseReleaseEvent(self, event: QMouseEvent) -> None:  # noqa: N802
        super().mouseReleaseEvent(event)
        pos = event.position().toPoint()
        if self._press is not None and (pos - self._press).manhattanLength() <= 4:
            self._click(self.mapToScene(pos))
        self._press = None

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
