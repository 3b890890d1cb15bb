"""Shared checks for importers: every problem names its file, entry and field."""

from __future__ import annotations

import contextlib
import gc
import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Iterator

from contactlab.errors import ContactLabError

if TYPE_CHECKING:
    from contactlab.io.store import Item, Pair, Snapshot

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".webp", ".tif", ".tiff")


def load_json(path: str | os.PathLike) -> Any:
    """Parse a JSON file; a missing, truncated or invalid file raises naming the position."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ContactLabError("file not found", file=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ContactLabError(f"cannot read the file ({exc})", file=path) from None
    try:
        return json.loads(text, parse_constant=_refuse_constant)
    except json.JSONDecodeError as exc:
        raise ContactLabError(
            f"not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno}; truncated?)", file=path
        ) from None
    except ValueError as exc:
        raise ContactLabError(str(exc), file=path) from None


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number JSON allows (NaN or infinity)")


class Checker:
    """Raises :class:`ContactLabError` for one file, with the entry being read."""

    def __init__(self, file: str | os.PathLike) -> None:
        self.file = str(file)

    def fail(self, message: str, entry: Any = None, field: str | None = None) -> None:
        raise ContactLabError(message, file=self.file, entry=entry, field=field)

    def obj(self, value: Any, entry: Any = None, field: str | None = None) -> dict:
        if not isinstance(value, dict):
            self.fail(f"must be an object, got {_type(value)}", entry, field)
        return value

    def list(self, value: Any, entry: Any = None, field: str | None = None, length: int | None = None) -> list:
        if not isinstance(value, list):
            self.fail(f"must be a list, got {_type(value)}", entry, field)
        if length is not None and len(value) != length:
            self.fail(f"must have {length} elements, got {len(value)}", entry, field)
        return value

    def int(self, value: Any, entry: Any = None, field: str | None = None, low: int | None = None,
            high: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                self.fail(f"must be an integer, got {value!r}", entry, field)
        if (low is not None and value < low) or (high is not None and value > high):
            self.fail(f"{value} is out of range {low}..{high}", entry, field)
        return value

    def number(self, value: Any, entry: Any = None, field: str | None = None) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(f"must be a number, got {value!r}", entry, field)
        if not math.isfinite(value):
            self.fail(f"must be finite, got {value!r}", entry, field)
        return value

    def numbers(self, value: Any, entry: Any = None, field: str | None = None, length: int | None = None) -> list:
        return [self.number(v, entry, field) for v in self.list(value, entry, field, length)]

    def box(self, value: Any, entry: Any = None, field: str | None = None) -> list[float]:
        """``[x1, y1, x2, y2]`` of finite numbers, kept exactly as read."""
        box = self.numbers(value, entry, field, 4)
        if box[2] < box[0] or box[3] < box[1]:
            self.fail(f"box {box} has x2 < x1 or y2 < y1", entry, field)
        return box

    def keypoints(self, value: Any, count: int, entry: Any = None, field: str | None = None) -> list[list[float]]:
        """A flat ``[x, y, c] * count`` list as ``count`` rows of three."""
        flat = self.numbers(value, entry, field)
        if len(flat) != 3 * count:
            self.fail(f"must hold {count} points of 3 numbers ({3 * count} values), got {len(flat)}", entry, field)
        return [flat[3 * k : 3 * k + 3] for k in range(count)]


def _type(value: Any) -> str:
    return {dict: "an object", list: "a list", str: "a string", bool: "a boolean", type(None): "null"}.get(
        type(value), type(value).__name__
    )


def box_of_keypoints(points: list[list[float]]) -> list[float] | None:
    """The bounding box of the detected points (confidence > 0), or None."""
    seen = [(x, y) for x, y, c in points if c > 0]
    if not seen:
        return None
    xs, ys = zip(*seen)
    return [min(xs), min(ys), max(xs), max(ys)]


def image_size(path: Path) -> tuple[int | None, int | None]:
    """(width, height) from the image header, or (None, None) when it cannot be read."""
    try:
        from PIL import Image

        with Image.open(path) as image:
            return image.size
    except (OSError, ValueError, ImportError):
        return None, None


def find_image(folder: Path, stem: str) -> Path | None:
    """The image called ``stem`` with any usual suffix in ``folder``."""
    for suffix in IMAGE_SUFFIXES:
        candidate = folder / f"{stem}{suffix}"
        if candidate.is_file():
            return candidate
    return None


def list_images(folder: Path) -> list[Path]:
    """The image files directly in ``folder``, sorted by name."""
    if not folder.is_dir():
        raise ContactLabError("image folder not found", file=folder)
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())


@contextlib.contextmanager
def paused_gc() -> Iterator[None]:
    """Pause the cyclic garbage collector while building many small objects (bulk import/export).

    Without it, collections triggered by allocation rescan the whole heap of
    parsed JSON again and again; reference counting still frees everything.
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def file_in(source: str | os.PathLike, name: str) -> Path:
    """``source`` itself, or ``source/name`` when ``source`` is a folder."""
    source = Path(source)
    return source / name if source.is_dir() else source


def sample_names(snapshot: "Snapshot") -> Iterable[tuple[str, "Item", "Pair"]]:
    """(``<image>_<index>``, item, pair) for every pair, index counting the image's pairs."""
    for item in snapshot.items:
        for index, pair in enumerate(snapshot.pairs.get(item.id, [])):
            yield f"{item.name}_{index}", item, pair
