"""Binds the workbench's :class:`~contactlab.workbench.timeline.Timeline` to the timeline view, the
image view and the pick views.

A new current frame shows its pixels in the image view (zoom kept), its persons' keypoints and, in
the pick views, the signature of the span at that frame (the pair's own correspondences outside
every span); the scene and the overlay follow the frame's fit through the session. A timer drives
playback; a click or drag on the timeline scrubs (and pauses).
"""

from __future__ import annotations

from typing import Callable

from PySide6.QtCore import QObject, QTimer

from contactlab.annotate.signature import Correspondence
from contactlab.app.views.timeline import TimelineView


class TimelineCoordinator(QObject):
    """See the module docstring. ``drawing`` gives the window's Drawing (built after this)."""

    def __init__(self, timeline, view: TimelineView, image_view, drawing: Callable, parent=None) -> None:
        super().__init__(parent)
        self.timeline, self.view, self.image_view, self.drawing = timeline, view, image_view, drawing
        self.timer = QTimer(self)
        self.timer.timeout.connect(timeline.tick)
        self._paint = QTimer(self)  # after the drawing has painted the annotation's own marks
        self._paint.setSingleShot(True)
        self._paint.setInterval(0)
        self._paint.timeout.connect(self.paint_signature)
        timeline.changed.connect(self.refresh)
        timeline.frame_changed.connect(self.show_frame)
        timeline.playing_changed.connect(self._playing)
        view.scrubbed.connect(self.scrub)
        editor = timeline.session.editor
        editor.changed.connect(self._paint.start)
        editor.pending_changed.connect(self._paint.start)
        view.set_state(0, 0, [])

    def refresh(self) -> None:
        t = self.timeline
        spans = [(s.start, s.end, sorted(s.frames)) for s in t.spans]
        self.view.set_state(t.count, t.frame, spans, t.mark, t.playing)
        self._paint.start()

    def scrub(self, frame: int) -> None:
        self.timeline.pause()
        self.timeline.seek(frame)

    def show_frame(self, frame: int) -> None:
        """The current frame's pixels, persons and signature (the scene follows the session)."""
        item = self.timeline.session.item
        if item is not None and item.image is not None:
            self.image_view.show_frame(item.image)
        drawing = self.drawing()
        if drawing is not None and drawing.painter is not None:
            drawing.draw_persons()
        self.view.set_frame(frame)
        self.paint_signature()

    def paint_signature(self) -> None:
        """The pick views show the signature of the span at the current frame."""
        t, drawing = self.timeline, self.drawing()
        if drawing is None or drawing.painter is None or not t.active or t.span_here() is None:
            return
        editor = t.session.editor
        corrs = tuple(Correspondence(a, b) for a, b in t.signature_here())
        coarse = t.session.scheme.levels[drawing.level].fine_to_coarse
        for side, view in (("a", drawing.pick_a), ("b", drawing.pick_b)):
            pending = editor.pending[side]
            view.set_face_colors(drawing.painter.colors(
                drawing.level, side, corrs, None if pending is None else int(coarse[pending.region]),
                None if pending is None else (pending.face, pending.region)))

    def _playing(self, on: bool) -> None:
        if on:
            self.timer.start(max(5, int(500 / max(1.0, self.timeline.fps))))  # twice a frame: none is late
        else:
            self.timer.stop()
        self.refresh()
