"""The timeline under the image of a video item: the frames axis, the open pair's contact spans, a
marked start, the current frame; click or drag to scrub.

:class:`TimelineView` only draws and reports: ``scrubbed(frame)`` while the mouse presses or drags
on it. What a frame shows and every span edit live in :class:`contactlab.workbench.timeline.Timeline`;
the window binds the two (``MainWindow._build_timeline``). Scrub requests are coalesced: a drag
faster than frames can be shown asks for the newest frame only.
"""

from __future__ import annotations

from PySide6.QtCore import QRectF, Qt, QTimer, Signal
from PySide6.QtGui import QColor, QFont, QMouseEvent, QPainter, QPaintEvent, QPen, QPixmap
from PySide6.QtWidgets import QWidget

SPAN_COLOR = QColor(230, 90, 60, 190)
SPAN_EDITED = QColor(255, 210, 60)  # ticks of frames with their own signature
MARK_COLOR = QColor(120, 220, 90)
CURSOR_COLOR = QColor(255, 255, 255)
MARGIN = 10


class TimelineView(QWidget):
    """See the module docstring."""

    scrubbed = Signal(int)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setMinimumHeight(46)
        self.setMaximumHeight(60)
        self.setMouseTracking(False)
        self.setToolTip("Click or drag to go to a frame")
        self.count, self.frame, self.mark, self.playing = 0, 0, None, False
        self.spans: list = []
        self.shown = 0  # frames drawn since start (the benchmark's shown frames per second)
        self._wanted: int | None = None
        self._background: QPixmap | None = None  # axis, ticks, spans and mark, redrawn when they change
        self._flush = QTimer(self)
        self._flush.setSingleShot(True)
        self._flush.setInterval(0)
        self._flush.timeout.connect(self._emit_wanted)

    # -- state -----------------------------------------------------------------
    def set_state(self, count: int, frame: int, spans, mark: int | None = None, playing: bool = False) -> None:
        """What to draw: ``count`` frames, the current ``frame``, ``spans`` (start, end, frames edited)."""
        self.count, self.frame, self.spans, self.mark, self.playing = count, frame, list(spans), mark, playing
        self._background = None
        self.setVisible(count > 0)
        self.update()

    def set_frame(self, frame: int) -> None:
        self.frame = frame
        self.update()

    # -- geometry ---------------------------------------------------------------
    def _axis(self) -> QRectF:
        return QRectF(MARGIN, 18, max(1, self.width() - 2 * MARGIN), self.height() - 26)

    def x_of(self, frame: float) -> float:
        axis = self._axis()
        return axis.left() + axis.width() * (frame + 0.5) / max(1, self.count)

    def frame_at(self, x: float) -> int:
        axis = self._axis()
        frame = int((x - axis.left()) / axis.width() * self.count)
        return min(max(frame, 0), max(0, self.count - 1))

    # -- drawing ------------------------------------------------------------------
    def paintEvent(self, _event: QPaintEvent) -> None:  # noqa: N802
        """The axis and spans (drawn once per state and size, then copied), the cursor and frame number."""
        if self._background is None or self._background.size() != self.size():
            self._background = QPixmap(self.size())
            painter = QPainter(self._background)
            self._draw_background(painter)
            painter.end()
        painter = QPainter(self)
        painter.drawPixmap(0, 0, self._background)
        if self.count > 0:
            axis = self._axis()
            painter.setPen(QPen(CURSOR_COLOR, 2))
            x = self.x_of(self.frame)
            painter.drawLine(int(x), int(axis.top()) - 2, int(x), int(axis.bottom()) + 2)
            text = f"frame {self.frame} / {self.count - 1}" + ("  \u25b6" if self.playing else "")
            painter.setPen(QPen(QColor("#e0e0e0"), 1))
            painter.drawText(QRectF(0, 0, self.width() - MARGIN, 16), Qt.AlignmentFlag.AlignRight, text)
        painter.end()
        self.shown += 1

    def _draw_background(self, painter: QPainter) -> None:
        painter.fillRect(self.rect(), QColor("#1e1f22"))
        if self.count <= 0:
            return
        axis = self._axis()
        painter.fillRect(axis, QColor("#2d3036"))
        step = self.count / max(1.0, axis.width() / 6)  # a tick every 6 px at most
        tick = next(t for t in (1, 5, 10, 25, 50, 100, 250, 500, 1000, 2500, 5000, 10**9) if t >= step)
        font = QFont()
        font.setPixelSize(10)
        painter.setFont(font)
        painter.setPen(QPen(QColor("#6b6f78"), 1))
        for frame in range(0, self.count, tick):
            x = self.x_of(frame)
            major = frame % (tick * 10) == 0
            painter.drawLine(int(x), int(axis.bottom()), int(x), int(axis.bottom() - (8 if major else 4)))
            if major and x < self.width() - 130:  # the right end holds the frame number
                painter.drawText(int(x) + 2, int(axis.top()) - 4, str(frame))
        for start, end, edited in self.spans:
            left, right = self.x_of(start - 0.5), self.x_of(end + 0.5)
            painter.fillRect(QRectF(left, axis.top() + 4, max(2.0, right - left), axis.height() - 8), SPAN_COLOR)
            painter.setPen(QPen(SPAN_EDITED, 1))
            for frame in edited:
                painter.drawLine(int(self.x_of(frame)), int(axis.top() + 4), int(self.x_of(frame)), int(axis.top() + 9))
        if self.mark is not None:
            painter.setPen(QPen(MARK_COLOR, 2))
            x = self.x_of(self.mark - 0.5)
            painter.drawLine(int(x), int(axis.top()), int(x), int(axis.bottom()))

    # -- scrubbing -------------------------------------------------------------------
    def mousePressEvent(self, event: QMouseEvent) -> None:  # noqa: N802
        if event.button() == Qt.MouseButton.LeftButton:
            self._want(self.frame_at(event.position().x()))

    def mouseMoveEvent(self, event: QMouseEvent) -> None:  # noqa: N802
        if event.buttons() & Qt.MouseButton.LeftButton:
            self._want(self.frame_at(event.position().x()))

    def _want(self, frame: int) -> None:
        """Ask for ``frame`` once the event loop is idle (older asks of the same drag are dropped)."""
        self._wanted = frame
        self._flush.start()

    def _emit_wanted(self) -> None:
        frame, self._wanted = self._wanted, None
        if frame is not None:
            self.scrubbed.emit(frame)
