"""Binds the workbench's :class:`~contactlab.workbench.timeline.Timeline` to the timeline view, the
image view and the pick views.

A new current frame shows its pixels in the image view (zoom kept) and its persons' keypoints; the
pick views and the correspondences table show what the editor's picks edit there
(``Editor.correspondences``: the signature of the span at that frame, the pair's own correspondences
outside every span), the scene and the overlay the frame's fit, through the session. A timer drives
playback; a click or drag on the timeline scrubs (and pauses).
"""

from __future__ import annotations

from typing import Callable

from PySide6.QtCore import QObject, QTimer

from contactlab.app.views.timeline import TimelineView


class TimelineCoordinator(QObject):
    """See the module docstring. ``drawing`` gives the window's Drawing (built after this)."""

    def __init__(self, timeline, view: TimelineView, image_view, drawing: Callable, parent=None) -> None:
        super().__init__(parent)
        self.timeline, self.view, self.image_view, self.drawing = timeline, view, image_view, drawing
        self.timer = QTimer(self)
        self.timer.timeout.connect(timeline.tick)
        timeline.changed.connect(self.refresh)
        timeline.frame_changed.connect(self.show_frame)
        timeline.playing_changed.connect(self._playing)
        view.scrubbed.connect(self.scrub)
        view.set_state(0, 0, [])

    def refresh(self) -> None:
        t = self.timeline
        spans = [(s.start, s.end, sorted(s.frames)) for s in t.spans]
        self.view.set_state(t.count, t.frame, spans, t.mark, t.playing)

    def scrub(self, frame: int) -> None:
        self.timeline.pause()
        self.timeline.seek(frame)

    def show_frame(self, frame: int) -> None:
        """The current frame's pixels and persons (the scene and the marks follow the session and editor)."""
        item = self.timeline.session.item
        if item is not None and item.image is not None:
            self.image_view.show_frame(item.image)
        drawing = self.drawing()
        if drawing is not None and drawing.painter is not None:
            drawing.draw_persons()
        self.view.set_frame(frame)

    def _playing(self, on: bool) -> None:
        if on:
            self.timer.start(max(5, int(500 / max(1.0, self.timeline.fps))))  # twice a frame: none is late
        else:
            self.timer.stop()
        self.refresh()
