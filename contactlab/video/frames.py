"""Frames on demand from a video file (OpenCV) or a folder of frame images.

A :class:`FrameSource` holds at most ``cache_size`` decoded frames (least
recently used first out), so memory stays flat however many frames are
scrubbed. Stepping forward reads the next frame of the decoder; any other
jump seeks. Frames are RGB ``uint8`` arrays ``(height, width, 3)``.

Bad input raises one :class:`ContactLabError` naming the file: a video
OpenCV cannot open, one whose last frame cannot be decoded (truncated), a
folder without frames, a frame index outside the video.
"""

from __future__ import annotations

import collections
import os
from pathlib import Path

import numpy as np

from contactlab.errors import ContactLabError
from contactlab.io.formats.common import IMAGE_SUFFIXES

DEFAULT_CACHE = 32
WINDOW = 16  # frames decoded through (ahead) or kept (behind) instead of a seek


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

    def close(self) -> None:
        self._cache.clear()

    def __enter__(self) -> "FrameSource":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _decode(self, index: int) -> np.ndarray:
        raise NotImplementedError


class VideoFile(FrameSource):
    """A video file read with OpenCV's ``VideoCapture``."""

    def __init__(self, path: str | os.PathLike, cache_size: int = DEFAULT_CACHE) -> None:
        import cv2

        super().__init__(cache_size)
        self.path = Path(path)
        if not self.path.is_file():
            raise ContactLabError("video file not found", file=self.path)
        self._capture = cv2.VideoCapture(str(self.path))
        if not self._capture.isOpened():
            raise ContactLabError("cannot open the video (not a video, or a codec OpenCV lacks)", file=self.path)
        self.count = int(self._capture.get(cv2.CAP_PROP_FRAME_COUNT))
        self.width = int(self._capture.get(cv2.CAP_PROP_FRAME_WIDTH))
        self.height = int(self._capture.get(cv2.CAP_PROP_FRAME_HEIGHT))
        self.fps = float(self._capture.get(cv2.CAP_PROP_FPS)) or 25.0
        self._next = 0  # the index the decoder returns on its next read
        if self.count <= 0 or self.width <= 0 or self.height <= 0:
            self._capture.release()
            raise ContactLabError("the video has no frames OpenCV can read", file=self.path)
        self._probe()

    def _probe(self) -> None:
        """Decode the first and the last frame: a truncated file fails here, not mid-scrub."""
        self.frame(0)
        self.frame(self.count - 1)

    def _decode(self, index: int) -> np.ndarray:
        window = min(WINDOW, self._cache_size)
        if self._next < index <= self._next + window:
            self._skip(index - self._next)  # a short jump ahead: cheaper to decode through than to seek
        elif index < self._next and self._next - index <= window and self._cache_size > 1:
            return self._decode_back(index, window)
        elif index != self._next:
            self._seek(index)
        return self._read(index)

    def _decode_back(self, index: int, window: int) -> np.ndarray:
        """Stepping back: one seek decodes the ``window`` frames before too, so the next steps hit the cache."""
        first = max(0, index - window + 1)
        self._seek(first)
        for k in range(first, index):
            image = self._read(k)
            if k not in self._cache:
                self._cache[k] = image
                if len(self._cache) > self._cache_size - 1:  # keep room for ``index`` itself
                    self._cache.popitem(last=False)
        return self._read(index)

    def _seek(self, index: int) -> None:
        import cv2

        self._capture.set(cv2.CAP_PROP_POS_FRAMES, index)
        self._next = index

    def _skip(self, frames: int) -> None:
        for _ in range(frames):
            if not self._capture.grab():
                self._fail(self._next)
            self._next += 1

    def _read(self, index: int) -> np.ndarray:
        import cv2

        ok, image = self._capture.read()
        if not ok or image is None:
            self._fail(index)
        self._next = index + 1
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)

    def _fail(self, index: int) -> None:
        self._next = -(10 ** 9)  # position unknown: the next read seeks
        raise ContactLabError(f"cannot decode frame {index} of {self.count} (truncated or damaged video)",
                              file=self.path, field="frame")

    def close(self) -> None:
        super().close()
        self._capture.release()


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
