"""Frames on demand from a video file (PyAV, FFmpeg) or a folder of frame images.

A :class:`FrameSource` holds at most ``cache_size`` decoded frames (least
recently used first out), so memory stays flat however many frames are
scrubbed. A video file is indexed on open (every frame's time, the
keyframes): stepping forward decodes on, a jump seeks to the keyframe
before the frame (:class:`VideoFile`). Frames are RGB ``uint8`` arrays
``(height, width, 3)``. Videos are written with OpenCV (:func:`write_video`).
:class:`ReadAhead` decodes the frames after the last one asked for (in the
direction it moved) in a thread, while the caller shows that one.

Bad input raises one :class:`ContactLabError` naming the file: a video
FFmpeg cannot open, one whose last frame cannot be decoded (truncated), a
folder without frames, a frame index outside the video.
"""

from __future__ import annotations

import bisect
import collections
import os
import threading
from pathlib import Path

import numpy as np

from contactlab.errors import ContactLabError
from contactlab.io.formats.common import IMAGE_SUFFIXES

DEFAULT_CACHE = 32
DECODED = 48  # decoded frames kept unconverted (YUV: half an RGB frame's bytes); bench_video, docs/video.md
AHEAD = 8  # frames ReadAhead decodes past the last one asked for (fewer than the RGB cache holds)
CONVERTED_AHEAD = 2  # of which converted to RGB too (bench_video: converting every one slows a scrub)


class FrameSource:
    """The frames of one video item: ``count`` frames of ``width`` x ``height`` at ``fps``."""

    path: Path
    count: int
    width: int
    height: int
    fps: float

    def __init__(self, cache_size: int = DEFAULT_CACHE) -> None:
        self._cache: collections.OrderedDict[int, np.ndarray] = collections.OrderedDict()
        self._cache_size = max(1, cache_size)

    def __len__(self) -> int:
        return self.count

    def frame(self, index: int) -> np.ndarray:
        """Frame ``index`` (0-based), from the cache or decoded now."""
        self.check_index(index)
        cached = self._cache.get(index)
        if cached is not None:
            self._cache.move_to_end(index)
            return cached
        image = self._decode(index)
        self._cache[index] = image
        if len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return image

    def check_index(self, index: int, field: str = "frame") -> None:
        if not 0 <= index < self.count:
            raise ContactLabError(f"frame {index} is outside the video (frames 0..{self.count - 1})",
                                  file=self.path, field=field)

    def check_span(self, start: int, end: int) -> None:
        """A span ``start..end`` (inclusive) must lie inside the video and not be reversed."""
        self.check_index(start, "start")
        self.check_index(end, "end")
        if end < start:
            raise ContactLabError(f"span ends ({end}) before it starts ({start})", file=self.path, field="end")

    def cached(self) -> int:
        return len(self._cache)

    def has(self, index: int) -> bool:
        """Frame ``index`` is in the RGB cache (a :meth:`frame` of it decodes nothing)."""
        return index in self._cache

    def prepare(self, index: int) -> None:
        """Do ahead what a later :meth:`frame` of ``index`` would do (here: all of it)."""
        self.frame(index)

    def prepared(self, index: int) -> bool:
        """:meth:`prepare` of ``index`` has nothing left to do."""
        return self.has(index)

    def close(self) -> None:
        self._cache.clear()

    def __enter__(self) -> "FrameSource":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _decode(self, index: int) -> np.ndarray:
        raise NotImplementedError


class VideoFile(FrameSource):
    """A video file, decoded with PyAV (FFmpeg) from a packet index read on open.

    Opening demuxes the file once (no decoding: about 1 ms per 100 frames) into the presentation
    time of every frame and which frames are keyframes, so a jump seeks straight to the keyframe
    at or before the frame and decodes only from there (OpenCV's ``CAP_PROP_POS_FRAMES`` seeks 16
    frames further back and decodes all of them). A jump ahead decodes through when that is
    cheaper than the seek (no keyframe in between). The frames decoded on the way to a frame are
    kept decoded (YUV, not converted to RGB; ``decoded_size`` at most, least recently used out), so
    a step back or a scrub near a jump costs one RGB conversion, no seek and no decoding.
    """

    def __init__(self, path: str | os.PathLike, cache_size: int = DEFAULT_CACHE, decoded_size: int = DECODED) -> None:
        import av

        super().__init__(cache_size)
        self._decoded: collections.OrderedDict[int, object] = collections.OrderedDict()  # frame -> av.VideoFrame
        self._decoded_size = max(0, decoded_size)
        self.path = Path(path)
        if not self.path.is_file():
            raise ContactLabError("video file not found", file=self.path)
        try:
            self._container = av.open(str(self.path))
        except (av.FFmpegError, ValueError, OSError):
            raise ContactLabError("cannot open the video (not a video, or a codec FFmpeg lacks)",
                                  file=self.path) from None
        try:
            self._index()
            self._probe()
        except ContactLabError:
            self._container.close()
            raise

    def _index(self) -> None:
        """Every frame's presentation time and the keyframes, from one pass over the packets."""
        import av

        streams = self._container.streams.video
        if not streams:
            raise ContactLabError("the file holds no video stream", file=self.path)
        self._stream = streams[0]
        packets = []
        try:
            for packet in self._container.demux(self._stream):
                time = packet.pts if packet.pts is not None else packet.dts
                if time is not None and packet.size:
                    packets.append((time, packet.is_keyframe))
        except av.FFmpegError:
            raise ContactLabError("cannot read the video's packets (truncated or damaged video)",
                                  file=self.path) from None
        packets.sort()
        self._times = [time for time, _ in packets]
        self._frame_of = {time: k for k, time in enumerate(self._times)}
        self._keys = [k for k, (_time, key) in enumerate(packets) if key] or [0]
        context = self._stream.codec_context
        self.count, self.width, self.height = len(packets), int(context.width), int(context.height)
        self.fps = float(self._stream.average_rate or 0) or 25.0
        if self.count <= 0 or self.width <= 0 or self.height <= 0:
            raise ContactLabError("the video has no frames FFmpeg can read", file=self.path)
        self._frames = None  # the decoder's frame iterator, positioned at frame ``self._next``
        self._next = -1

    def _probe(self) -> None:
        """Decode the first and the last frame: a truncated file fails here, not mid-scrub."""
        self.frame(0)
        self.frame(self.count - 1)

    def keyframe_before(self, index: int) -> int:
        """The last keyframe at or before ``index`` (where a seek to ``index`` starts decoding)."""
        return self._keys[bisect.bisect_right(self._keys, index) - 1]

    def _decode(self, index: int) -> np.ndarray:
        kept = self._decoded.get(index)
        if kept is not None:  # decoded on the way to another frame: only the conversion is left
            self._decoded.move_to_end(index)
            return kept.to_ndarray(format="rgb24")
        key = self.keyframe_before(index)
        if index < self._next or self._next < key or self._frames is None:
            self._seek(key)
        return self._decode_to(index)

    def prepare(self, index: int) -> None:
        """Decode frame ``index`` and keep it decoded (not converted: that is left to :meth:`frame`)."""
        self.check_index(index)
        if index in self._cache or index in self._decoded or not self._decoded_size:
            return
        key = self.keyframe_before(index)
        if index < self._next or self._next < key or self._frames is None:
            self._seek(key)
        self._decode_to(index, convert=False)

    def prepared(self, index: int) -> bool:
        return index in self._cache or index in self._decoded or not self._decoded_size

    def decoded(self) -> int:
        """How many decoded frames (not yet converted to RGB) are kept."""
        return len(self._decoded)

    def _seek(self, key: int) -> None:
        import av

        try:
            self._container.seek(self._times[key], stream=self._stream, backward=True, any_frame=False)
        except av.FFmpegError:
            self._fail(key)
        self._frames = self._container.decode(self._stream)
        self._next = key

    def _decode_to(self, index: int, convert: bool = True) -> np.ndarray | None:
        """Decode on to ``index`` and return it as RGB; the frames before are kept decoded (not converted,
        :data:`DECODED` at most): the next request of one of them (a step back, a scrub near the jump) only
        converts it. ``convert=False``: ``index`` is kept decoded too, nothing returned."""
        while True:
            k = self._next
            frame = self._next_frame(index)
            if self._next > index and convert:
                return frame.to_ndarray(format="rgb24")
            if self._decoded_size:
                self._decoded[k] = frame
                self._decoded.move_to_end(k)
                if len(self._decoded) > self._decoded_size:
                    self._decoded.popitem(last=False)
            if self._next > index:
                return None

    def _next_frame(self, wanted: int):
        """The decoder's next frame (it must be frame ``self._next``; a seek that landed early decodes on)."""
        import av

        try:
            while True:
                frame = next(self._frames)
                time = frame.pts if frame.pts is not None else frame.dts
                k = self._frame_of.get(time, self._next)
                if k >= self._next:
                    break
        except (StopIteration, av.FFmpegError):
            self._fail(wanted)
        if k != self._next:
            self._fail(wanted)
        self._next = k + 1
        return frame

    def _fail(self, index: int) -> None:
        self._frames, self._next = None, -1  # position unknown: the next read seeks
        raise ContactLabError(f"cannot decode frame {index} of {self.count} (truncated or damaged video)",
                              file=self.path, field="frame")

    def close(self) -> None:
        super().close()
        self._decoded.clear()
        self._container.close()


class FrameFolder(FrameSource):
    """A folder of frame images, in file-name order (``000000.png``, ``000001.png`` ...)."""

    def __init__(self, path: str | os.PathLike, cache_size: int = DEFAULT_CACHE, fps: float = 25.0) -> None:
        super().__init__(cache_size)
        self.path = Path(path)
        if not self.path.is_dir():
            raise ContactLabError("frame folder not found", file=self.path)
        self.files = sorted(p for p in self.path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise ContactLabError(f"no frame images ({', '.join(IMAGE_SUFFIXES)}) in the folder", file=self.path)
        self.count = len(self.files)
        self.fps = fps
        first = self.frame(0)
        self.height, self.width = first.shape[:2]

    def _decode(self, index: int) -> np.ndarray:
        import cv2

        path = self.files[index]
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise ContactLabError("cannot read the frame image", file=path, field="frame")
        if self._cache and image.shape[:2] != (getattr(self, "height", image.shape[0]),
                                               getattr(self, "width", image.shape[1])):
            raise ContactLabError(f"frame is {image.shape[1]}x{image.shape[0]}, the first is "
                                  f"{self.width}x{self.height}", file=path, field="frame")
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


class ReadAhead:
    """A :class:`FrameSource` whose next frames are decoded in a thread while the caller shows the current one.

    After a :meth:`frame` ``k`` that moved at most ``ahead`` frames from the one before (stepping,
    playing, scrubbing by a drag), the thread decodes ``k + d``, ``k + 2d`` ... (``ahead`` frames; ``d``
    the direction of that move), the first :data:`CONVERTED_AHEAD` of them to RGB and the others only
    decoded (:meth:`FrameSource.prepare`: a scrub skips most of them, and the conversion is a third of a
    frame's cost), one frame at a time under the source's lock, and starts over from the newest request
    when one comes. After a longer jump nothing is read ahead (the next request is anywhere: decoding
    on would only slow it). A request of a frame read ahead costs a cache look-up or its conversion;
    any other costs what the source costs (a jump: a seek and the decoding from its keyframe) plus at
    most the one frame the thread is decoding. PyAV releases the GIL while decoding and converting, so
    the thread runs on another core when one is free. Memory is the source's (its caches are bounded;
    ``ahead`` is below their sizes, so frames read ahead are not pushed out before they are shown).
    Errors of frames read ahead are dropped: the request of that frame raises its own.
    """

    def __init__(self, source: FrameSource, ahead: int = AHEAD) -> None:
        self.source = source
        self.ahead = max(0, min(ahead, source._cache_size - 2))
        self.path, self.count, self.width, self.height, self.fps = (source.path, source.count, source.width,
                                                                     source.height, source.fps)
        self._lock = threading.Lock()  # one decoder: the caller and the thread take turns, a frame at a time
        self._wake = threading.Condition()
        self._wanted: tuple[int, int] | None = None  # (frame, direction) the thread reads ahead from
        self._generation = 0  # grows with each request: the thread drops the plan of an older one
        self._last = None
        self._closed = False
        self.read_ahead = 0  # frames decoded by the thread (bench_video, tests)
        self._thread = threading.Thread(target=self._run, name="contactlab-read-ahead", daemon=True)
        self._thread.start()

    def __len__(self) -> int:
        return self.count

    def frame(self, index: int) -> np.ndarray:
        self.source.check_index(index)
        with self._wake:  # the thread stops its older plan before its next frame
            self._generation += 1
        with self._lock:
            image = self.source.frame(index)
        last, self._last = self._last, index
        if last is None or abs(index - last) <= self.ahead:
            with self._wake:
                self._wanted = (index, -1 if last is not None and index < last else 1)
                self._wake.notify()
        return image

    def check_index(self, index: int, field: str = "frame") -> None:
        self.source.check_index(index, field)

    def check_span(self, start: int, end: int) -> None:
        self.source.check_span(start, end)

    def cached(self) -> int:
        return self.source.cached()

    def has(self, index: int) -> bool:
        return self.source.has(index)

    def decoded(self) -> int:
        return self.source.decoded() if hasattr(self.source, "decoded") else 0

    def _run(self) -> None:
        while True:
            with self._wake:
                while self._wanted is None and not self._closed:
                    self._wake.wait()
                if self._closed:
                    return
                (index, direction), generation = self._wanted, self._generation
                self._wanted = None
            for n in range(1, self.ahead + 1):
                k = index + direction * n
                if self._closed or generation != self._generation or not 0 <= k < self.count:
                    break
                with self._lock:
                    if self._closed or generation != self._generation:
                        break
                    convert = n <= CONVERTED_AHEAD
                    if self.source.has(k) if convert else self.source.prepared(k):
                        continue
                    try:
                        self.source.frame(k) if convert else self.source.prepare(k)
                    except ContactLabError:
                        break
                    self.read_ahead += 1

    def close(self) -> None:
        with self._wake:
            self._closed = True
            self._wake.notify()
        self._thread.join()
        with self._lock:
            self.source.close()

    def __enter__(self) -> "ReadAhead":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_frames(path: str | os.PathLike, cache_size: int = DEFAULT_CACHE) -> FrameSource:
    """The frames of a video file or of a folder of frame images."""
    path = Path(path)
    if path.is_dir():
        return FrameFolder(path, cache_size)
    return VideoFile(path, cache_size)


def write_video(path: str | os.PathLike, frames, fps: float = 25.0) -> str:
    """Write RGB frames to a video with the first codec this OpenCV build writes (mp4v, then MJPG).

    Returns the codec used. For tests, the benchmark and ``synth --video``.
    """
    import cv2

    from contactlab.atomic import atomic_path

    path = Path(path)
    frames = iter(frames)
    first = next(frames)
    height, width = first.shape[:2]
    with atomic_path(path) as tmp:
        # OpenCV picks the container from the extension: write under the target's suffix, then move.
        staged = tmp.with_name(tmp.name + path.suffix)
        for codec in ("mp4v", "MJPG"):
            writer = cv2.VideoWriter(str(staged), cv2.VideoWriter_fourcc(*codec), fps, (width, height))
            if writer.isOpened():
                break
            writer.release()
        else:
            raise ContactLabError("this OpenCV build writes neither mp4v nor MJPG video", file=path)
        try:
            writer.write(cv2.cvtColor(first, cv2.COLOR_RGB2BGR))
            for image in frames:
                writer.write(cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
            writer.release()
            os.replace(staged, tmp)
        finally:
            staged.unlink(missing_ok=True)
    return codec
