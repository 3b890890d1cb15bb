"""A small plot of each loss term against the iteration, painted with QPainter.

Values are drawn on a log scale (terms differ by orders of magnitude), each
term scaled to its own range; the legend gives each term's latest value.
"""

from __future__ import annotations

import math

import numpy as np
from PySide6.QtCore import QPointF, QRectF, Qt
from PySide6.QtGui import QColor, QPainter, QPen, QPolygonF
from PySide6.QtWidgets import QSizePolicy, QWidget

TERM_COLORS = [
    (230, 25, 75), (60, 180, 75), (255, 225, 25), (0, 130, 200), (245, 130, 48), (145, 30, 180),
    (70, 240, 240), (240, 50, 230), (210, 245, 60),
]
TOTAL_COLOR = (240, 240, 240)
MARGIN = 6
LEGEND_ROW = 13


class LossPlot(QWidget):
    """Curves of every term; :meth:`add` appends one iteration, :meth:`clear` starts over."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.series: dict[str, list[tuple[int, float]]] = {}
        self.points = 0  # iterations shown (set_curve)
        self.key = None  # whose curve is shown (set_curve): another's starts over
        self.setMinimumHeight(110)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)

    def clear(self) -> None:
        self.series = {}
        self.points = 0
        self.update()

    def set_curve(self, points: list[tuple[int, dict[str, float]]], key=None) -> None:
        """Show exactly ``points`` (iteration, losses) of ``key`` (a pair): appends when they extend what is
        shown of the same key, else starts over (another pair's curve, however long, is never continued)."""
        shown = self.points
        if len(points) < shown or not points or key != self.key:
            self.clear()
            shown = 0
        self.key = key
        for iteration, losses in points[shown:]:
            self.add(iteration, losses)
        self.points = len(points)

    def add(self, iteration: int, losses: dict[str, float]) -> None:
        for name, value in losses.items():
            if math.isfinite(value):
                self.series.setdefault(name, []).append((iteration, float(value)))
        self.update()

    def _color(self, name: str, index: int) -> QColor:
        return QColor(*TOTAL_COLOR) if name == "total" else QColor(*TERM_COLORS[index % len(TERM_COLORS)])

    def paintEvent(self, _event) -> None:  # noqa: N802
        painter = QPainter(self)
        painter.fillRect(self.rect(), QColor("#1e1f22"))
        legend_width = 138
        plot = QRectF(MARGIN, MARGIN, self.width() - legend_width - 2 * MARGIN, self.height() - 2 * MARGIN)
        painter.setPen(QPen(QColor("#555"), 1))
        painter.drawRect(plot)
        if not self.series:
            painter.setPen(QColor("#999"))
            flags = Qt.AlignmentFlag.AlignCenter | Qt.TextFlag.TextWordWrap
            painter.drawText(QRectF(self.rect()), flags, "losses appear while a fit runs")
            return
        last = max(points[-1][0] for points in self.series.values())
        first = min(points[0][0] for points in self.series.values())
        span = max(1, last - first)
        for index, (name, points) in enumerate(sorted(self.series.items())):
            self._draw_curve(painter, plot, points, first, span, self._color(name, index))
            painter.setPen(self._color(name, index))
            value = points[-1][1]
            painter.drawText(QPointF(plot.right() + 6, MARGIN + 10 + index * LEGEND_ROW), f"{name} {value:.3g}")

    @staticmethod
    def _draw_curve(painter: QPainter, plot: QRectF, points, first: int, span: int, color: QColor) -> None:
        """One term's curve as a polyline (a cosmetic pen: no stroking of a path, a few times cheaper)."""
        iterations, values = np.asarray(points, dtype=float).reshape(-1, 2).T
        logs = np.log10(np.maximum(values, 1e-12))
        top, bottom = logs.max(), logs.min()
        xs = plot.left() + (iterations - first) / span * plot.width()
        ys = plot.top() + (top - logs) / max(top - bottom, 1e-9) * plot.height()
        pen = QPen(color, 1.5)
        pen.setCosmetic(True)
        painter.setPen(pen)
        painter.drawPolyline(QPolygonF([QPointF(x, y) for x, y in zip(xs.tolist(), ys.tolist())]))
