"""The timeline of a video item (no Qt): the current frame, stepping and scrubbing, the open pair's
contact spans and their edits at the current frame, playback.

:class:`Timeline` follows the session. A video item (``extra["video"]``, see docs/video.md) opens
its frames (:func:`contactlab.video.item.video_frames`, read on demand, the next ones decoded ahead in a
thread: :class:`contactlab.video.frames.ReadAhead`) and its per-frame keypoints;
the session's item then holds the current frame's image and its persons with that frame's
keypoints, and ``session.frame`` makes the scene and the image overlay show that frame's fit
(:meth:`Project.current_fit` of the frame, else the frame's reference bodies). Each span edit is a
pure edit of :mod:`contactlab.video.spans` stored as one annotator step (undo and redo in the
pair's history, as every edit of the window). At a frame inside a span the picks edit that frame's
signature (the editor's ``frame_signature`` hook: :meth:`Timeline.frame_correspondences`,
:meth:`Timeline.set_frame_signature`, as ``contactlab span set``); outside every span they edit the
pair's own correspondences (the signature a new span starts with), and the status bar says so. A refit of the open pair fits the current frame
(its keypoints and signature, warm-started from its fit or the previous frame's) through the
live-fit path; the fit kept is that frame's.

Playback: :meth:`Timeline.toggle_play` starts a :class:`PlaybackClock`; a driver (the window's
timer) calls :meth:`Timeline.tick`, which shows the frame the clock says is due (frames are
skipped when showing falls behind, the clock never slows). A thread poses every frame's fit
ahead (about 0.1 s each on a loaded core), so playing does not wait for the body model.

Events: ``changed()`` (the item, its spans or the pending start mark), ``frame_changed(frame)``,
``playing_changed(on)``.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from typing import Callable

from contactlab.errors import ContactLabError
from contactlab.workbench.events import Event
from contactlab.workbench.history import APP_PREFIX

JUMP = 10  # frames of a long step


class PlaybackClock:
    """Which frame is due while playing: ``fps`` frames per second of wall time from where it started."""

    def __init__(self, fps: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.fps = fps
        self.clock = clock
        self._origin: tuple[int, float] | None = None

    @property
    def running(self) -> bool:
        return self._origin is not None

    def start(self, frame: int) -> None:
        self._origin = (frame, self.clock())

    def stop(self) -> None:
        self._origin = None

    def due(self) -> int:
        frame, started = self._origin
        return frame + int((self.clock() - started) * self.fps)


class Timeline:
    """See the module docstring. ``frame`` is the current frame, ``count`` the video's frames,
    ``spans`` the open pair's spans, ``mark`` a start set outside every span (the end makes the span)."""

    def __init__(self, session, live=None, clock: Callable[[], float] = time.monotonic) -> None:
        self.session, self.live, self.clock = session, None, clock
        self.frames = None  # contactlab.video.frames.ReadAhead over the open video item's FrameSource
        self.keypoint_files: list = []
        self.count, self.fps, self.frame = 0, 25.0, 0
        self.spans: list = []
        self.mark: int | None = None
        self.playback: PlaybackClock | None = None
        self._persons: list = []  # the item's stored persons (their first frame's keypoints)
        self._fit_frames: dict[int, int] = {}  # live-fit generation -> the frame it fits
        self._posing = 0  # generation of the thread posing the frames' fits ahead (a newer one stops it)
        self.changed, self.frame_changed, self.playing_changed = Event(), Event(), Event()
        session.item_loaded.connect(self._item_loaded)
        session.pair_opened.connect(lambda _pair: (self._reload_spans(), self._pose_ahead()))
        session.model_loaded.connect(lambda _model: self._pose_ahead())
        session.history.changed.connect(self._reload_spans)
        session.editor.frame_signature = self
        if live is not None:
            self.attach_live(live)

    def attach_live(self, live) -> None:
        """Refits of a video's pair fit the current frame (the live fit's ``problem_for`` hook)."""
        self.live = live
        live.started.connect(self._fit_started)
        live.finished.connect(self._fit_finished)
        if self.active:
            live.problem_for = self._frame_problem

    @property
    def active(self) -> bool:
        """A video item is open."""
        return self.frames is not None

    @property
    def playing(self) -> bool:
        return self.playback is not None and self.playback.running

    # -- the item ------------------------------------------------------------------
    def _item_loaded(self, _item_id: int) -> None:
        from contactlab.video.frames import ReadAhead
        from contactlab.video.item import VIDEO_KEY, video_frames, video_keypoint_files

        self._close()
        s = self.session
        item = s.item.item
        if isinstance((item.extra or {}).get(VIDEO_KEY), dict):
            try:
                self.frames = ReadAhead(video_frames(s.project, item))  # the next frames decoded in a thread
                self.keypoint_files = video_keypoint_files(s.project, item)
            except ContactLabError as exc:
                self._close()
                s.message.emit(str(exc), 15000)
        if self.frames is not None:
            self.count, self.fps = self.frames.count, self.frames.fps
            self._persons = list(s.item.persons)
            s.frame = 0
            self._show_frame()
            if self.live is not None:
                self.live.problem_for = self._frame_problem
        self.changed.emit()

    def _pose_ahead(self) -> None:
        """Pose every frame's shown fit of the open pair in a thread (from the current frame on), so that
        playing never waits for the body model; the scene reads them from the session's cache."""
        from contactlab.workbench.session import POSED_KEPT, shown_frame_fits

        s = self.session
        self._posing += 1
        if not self.active or s.model is None or s.pair_key is None:
            return
        fits = shown_frame_fits(s.project, s.pair_key, self.count)
        todo = [fits[k] for k in sorted(fits, key=lambda k: (k < self.frame, k))][:POSED_KEPT // 2]
        generation, model = self._posing, s.model

        def pose() -> None:
            for fit in todo:
                if generation != self._posing:
                    return
                s.posed(fit, model)

        threading.Thread(target=pose, name="contactlab-pose-ahead", daemon=True).start()

    def _close(self) -> None:
        self._posing += 1
        self.pause()
        if self.frames is not None:
            self.frames.close()
        self.frames, self.keypoint_files, self.count, self.frame, self.mark = None, [], 0, 0, None
        self.session.frame = None
        if self.live is not None:
            self.live.problem_for = None

    def _show_frame(self) -> None:
        """The session's item shows the current frame: its image and its persons' keypoints there."""
        from contactlab.io.formats.common import box_of_keypoints
        from contactlab.video.keypoints import frame_people

        item = self.session.item
        item.image = self.frames.frame(self.frame)
        if not self.keypoint_files:
            return
        people = {p.idx: p for p in frame_people(self.keypoint_files, self.frame)}
        item.persons = [
            dataclasses.replace(person, keypoints=people[person.idx].keypoints,
                                box=box_of_keypoints(people[person.idx].keypoints))
            if person.idx in people and people[person.idx].keypoints else person
            for person in self._persons]

    # -- moving --------------------------------------------------------------------
    def seek(self, frame: int) -> bool:
        """Make ``frame`` (clamped to the video) the current frame; False when nothing changed."""
        if not self.active:
            return False
        frame = min(max(int(frame), 0), self.count - 1)
        if frame == self.frame:
            return False
        try:
            self.frame = frame
            self._show_frame()
        except ContactLabError as exc:
            self.pause()
            self.session.message.emit(str(exc), 15000)
            return False
        self.session.set_frame(frame)
        self.frame_changed.emit(frame)
        self.session.editor.frame_moved()
        return True

    def step(self, frames: int) -> bool:
        return self.seek(self.frame + frames)

    # -- playback --------------------------------------------------------------------
    def toggle_play(self) -> bool:
        """Play from the current frame (from the first when at the last), or pause; returns playing."""
        if self.playing:
            self.pause()
        elif self.active:
            if self.frame >= self.count - 1:
                self.seek(0)
            self.playback = PlaybackClock(self.fps, self.clock)
            self.playback.start(self.frame)
            self.session.playing = True
            self.playing_changed.emit(True)
        return self.playing

    def pause(self) -> None:
        if self.playing:
            self.playback.stop()
            self.session.playing = False
            self.playing_changed.emit(False)
            self.session.editor.frame_moved()  # review mode measures the frame played to

    def tick(self) -> int:
        """While playing: show the frame that is due (stop at the last); returns the current frame."""
        if self.playing:
            due = self.playback.due()
            self.seek(min(due, self.count - 1))
            if due >= self.count - 1:
                self.pause()
        return self.frame

    # -- spans -------------------------------------------------------------------------
    def _reload_spans(self) -> None:
        from contactlab.video.spans import pair_spans

        key = self.session.pair_key
        spans = pair_spans(self.session.project.pair(key)) if self.active and key is not None else []
        if spans != self.spans:
            self.spans = spans
            self.changed.emit()
            self.session.editor.frame_moved()

    def signature_here(self) -> tuple[tuple[int, int], ...]:
        """The contact signature at the current frame (empty outside every span)."""
        from contactlab.video.spans import signature_at

        return signature_at(self.spans, self.frame)

    def span_here(self):
        from contactlab.video.spans import span_at

        return span_at(self.spans, self.frame)

    def frame_correspondences(self):
        """The current frame's span signature as region-only correspondences (what picks edit there), or
        None: no video open, or the frame is outside every span."""
        from contactlab.annotate.signature import Correspondence

        span = self.span_here() if self.active else None
        if span is None:
            return None
        return tuple(Correspondence(a, b) for a, b in span.signature_at(self.frame))

    def set_frame_signature(self, signature, text: str) -> bool:
        """Store ``signature`` as the current frame's (one undoable step ``text at frame F``)."""
        from contactlab.video.spans import set_frame_signature

        frame = self.frame
        signature = tuple(dict.fromkeys(tuple(p) for p in signature))  # a region pair counts once
        if signature == self.signature_here():
            self.session.message.emit(f"{text}: frame {frame}'s signature has that region pair already", 5000)
            return False
        return self._edit(lambda spans: set_frame_signature(spans, frame, signature), f"{text} at frame {frame}")

    def outside_text(self) -> str | None:
        """What the status says when the current frame of a video is outside every span (None: inside, or
        not a video)."""
        if not self.active or self.span_here() is not None:
            return None
        return (f"frame {self.frame} is outside every contact span: picks edit the pair's own correspondences "
                "(new spans start with them); I and O set a span")

    def picked(self) -> None:
        """A pick on the pick views: outside every span of a video, the status says what it edits."""
        text = self.outside_text()
        if text is not None:
            self.session.message.emit(text, 6000)

    def _edit(self, edit: Callable[[list], list], text: str) -> bool:
        """Store ``edit(spans)`` as the annotator's step ``text``; a refused edit is said, nothing stored."""
        from contactlab.video.spans import save_spans

        s = self.session
        if not self.active or s.pair_key is None:
            s.message.emit("open a pair of a video item to edit its contact spans", 5000)
            return False
        try:
            save_spans(s.project, s.project.pair(s.pair_key), edit(list(self.spans)), APP_PREFIX + text)
        except ContactLabError as exc:
            s.message.emit(f"{text}: {exc.message}", 8000)
            return False
        s.history.changed.emit()  # the spans are read again from the store
        s.message.emit(text, 3000)
        return True

    def _default_signature(self) -> tuple[tuple[int, int], ...]:
        """A new span's signature: the pair's annotated region pairs (as ``contactlab span add``)."""
        annotation = self.session.editor.annotation
        return tuple(annotation.region_pairs()) if annotation is not None else ()

    def set_start(self) -> bool:
        """Inside a span: its start moves here. Elsewhere: the start of a new span is marked here."""
        from contactlab.video.spans import resize_span

        if self.span_here() is not None:
            frame = self.frame
            return self._edit(lambda spans: resize_span(spans, frame, start=frame), f"span start at frame {frame}")
        if not self.active:
            return False
        self.mark = self.frame
        self.changed.emit()
        self.session.message.emit(f"contact starts at frame {self.frame}: go to its last frame and set the end", 0)
        return True

    def set_end(self) -> bool:
        """Inside a span: its end moves here. After a marked start: the span from the mark to here is added.
        Else the span that ended before grows to here."""
        from contactlab.video.spans import add_span, resize_span

        frame = self.frame
        if self.span_here() is not None:
            return self._edit(lambda spans: resize_span(spans, frame, end=frame), f"span end at frame {frame}")
        if self.mark is not None:
            start, end = sorted((self.mark, frame))
            signature = self._default_signature()
            if self._edit(lambda spans: add_span(spans, start, end, signature), f"add span {start}..{end}"):
                self.mark = None
                self.changed.emit()
                return True
            return False
        before = [span for span in self.spans if span.end < frame]
        if not before:
            self.session.message.emit("set the start of the contact first", 5000)
            return False
        last = before[-1]
        return self._edit(lambda spans: resize_span(spans, last.start, end=frame), f"span end at frame {frame}")

    def add_span(self) -> bool:
        """A one-frame span at the current frame with the pair's signature (grow it with copy or set end)."""
        from contactlab.video.spans import add_span

        frame, signature = self.frame, self._default_signature()
        return self._edit(lambda spans: add_span(spans, frame, frame, signature), f"add span {frame}..{frame}")

    def remove_span(self) -> bool:
        from contactlab.video.spans import remove_span

        frame = self.frame
        if self.span_here() is None:
            self.session.message.emit(f"no contact span covers frame {frame}", 5000)
            return False
        return self._edit(lambda spans: remove_span(spans, frame), f"remove the span at frame {frame}")

    def copy_signature(self, step: int) -> bool:
        """Copy the current frame's signature to the next (``step`` 1) or previous (-1) frame and go there."""
        from contactlab.video.spans import copy_signature

        source, target = self.frame, self.frame + step
        if not 0 <= target < self.count:
            return False
        if self.span_here() is None:
            self.session.message.emit(f"no contact span covers frame {source}", 5000)
            return False
        if self._edit(lambda spans: copy_signature(spans, source, target),
                      f"copy signature {source} -> {target}"):
            self.seek(target)
            return True
        return False

    # -- fitting the span ------------------------------------------------------------------------
    def span_fit_job(self):
        """Video > Fit the span: ``(work, done)`` that fit the span at the current frame and store one fit per
        frame, as ``contactlab span fit`` does (:func:`contactlab.fit.temporal.fit_pair_span`, with its default
        refinement), ``work`` off the window's thread on its own connection; ``done`` shows the new fits and
        returns the status text. None (said in the status bar) when there is nothing to fit yet."""
        from contactlab.fit.temporal import fit_pair_span
        from contactlab.io.store import Project

        s = self.session
        if not self.active or s.pair_key is None or self.span_here() is None:
            s.message.emit(f"no contact span of the open pair covers frame {self.frame}", 5000)
            return None
        if s.model is None:
            s.message.emit("the body model is still loading", 5000)
            return None
        location, pair_id, frame, model = s.project.location, s.pair_key, self.frame, s.model

        def work():
            with Project.open(location) as project:
                span, results, seconds = fit_pair_span(project, project.pair(pair_id), frame, model)
            return span, seconds, results[0].metrics.get("refined")

        def done(outcome) -> str:
            span, seconds, refined = outcome
            s.show_stored()  # the frame's new current fit
            self._pose_ahead()
            how = f", refined together ({refined:g} steps)" if refined else ""
            return f"fitted frames {span.start}..{span.end}{how}: {seconds:.2f} s per frame"

        return work, done

    # -- fitting the current frame -------------------------------------------------------------
    def _frame_problem(self, pair_key: int):
        """The current frame's fit problem, warm-started from that frame's fit, else the previous one's."""
        from contactlab.fit.temporal import frame_warm_start, span_problems

        project = self.session.project
        pair = project.pair(pair_key)
        problem = span_problems(project, project.item(pair.item_id), pair, self.frame, self.frame)[0]
        return dataclasses.replace(problem, init_params=frame_warm_start(project, pair, self.frame,
                                                                         self.session.model))

    def _fit_started(self, generation: int) -> None:
        if self.active:
            self._fit_frames[generation] = self.frame

    def _fit_finished(self, candidate) -> None:
        """The fit is of the frame it started at: keeping it stores it as that frame's fit."""
        frame = self._fit_frames.pop(candidate.generation, None)
        if frame is not None:
            candidate.metrics["frame"] = frame
