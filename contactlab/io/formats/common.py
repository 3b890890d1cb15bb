"""Shared checks for importers (every problem names its file, entry and field), image lookup that stays
inside its folder, and the file names export and ``--copy-images`` build from item names.

Reading JSON files (whole or one entry at a time) is :mod:`.jsonfile`.
"""

from __future__ import annotations

import contextlib
import gc
import hashlib
import math
import os
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Iterator

from contactlab.errors import ContactLabError

if TYPE_CHECKING:
    from contactlab.io.store import Item, Pair, Snapshot

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".webp", ".tif", ".tiff")
MAX_NAME_BYTES = 255  # an item name longer than this cannot be a file name anywhere
MAX_IMAGE_SIDE = 100_000  # pixels; a larger width or height in a label file is an error
MAX_IMAGE_PIXELS = 178_956_970  # what Pillow opens without a decompression-bomb error
FILE_NAME_BYTES = 120  # the longest file name export and --copy-images build from an item name
_UNSAFE = re.compile(r"[^\w.\- ()+,=@]", re.UNICODE)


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

    def name(self, value: Any, entry: Any = None, field: str | None = None) -> str:
        """An image or item name: a non-empty string, at most 255 bytes, no NUL or control characters."""
        if not isinstance(value, str) or not value:
            self.fail("must be a non-empty string", entry, field)
        size = len(value.encode("utf-8", "surrogatepass"))
        if size > MAX_NAME_BYTES:
            self.fail(f"the name is {size} bytes long; at most {MAX_NAME_BYTES}", entry, field)
        if any(ord(c) < 32 or ord(c) == 127 for c in value):
            self.fail("the name holds a NUL or control character", entry, field)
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
    """(width, height) from the image header, or (None, None) when it cannot be read.

    An image too large to open safely (a decompression bomb) is refused.
    """
    try:
        from PIL import Image
    except ImportError:
        return None, None
    try:
        with Image.open(path) as image:
            width, height = image.size
    except Image.DecompressionBombError:
        raise ContactLabError(f"the image is larger than {MAX_IMAGE_PIXELS} pixels; refusing to read it",
                              file=path) from None
    except (OSError, ValueError, SyntaxError):
        return None, None
    if width * height > MAX_IMAGE_PIXELS:
        raise ContactLabError(f"the image is {width} x {height} pixels, more than the {MAX_IMAGE_PIXELS} "
                              "ContactLab reads", file=path)
    return width, height


def find_image(folder: Path, stem: str) -> Path | None:
    """The image called ``stem`` with any usual suffix in ``folder`` (never one outside it)."""
    if not stem or os.sep in stem or (os.altsep and os.altsep in stem) or stem in (".", "..") or "\0" in stem:
        return None
    for suffix in IMAGE_SUFFIXES:
        candidate = folder / f"{stem}{suffix}"
        try:
            if candidate.is_file() and is_inside(candidate, folder):
                return candidate
        except (OSError, ValueError):  # a name too long for the file system
            return None
    return None


def find_named_image(check: "Checker", folder: Path, stem: str, entry: Any, field: str | None) -> Path | None:
    """:func:`find_image` for a name read from a file: a name that is a path is refused."""
    if Path(stem).name != stem or stem in (".", ".."):
        check.fail(f"the image name {stem!r} is a path; it must be a plain file name", entry, field)
    return find_image(folder, stem)


def is_inside(path: str | os.PathLike, folder: str | os.PathLike) -> bool:
    """True when ``path`` (symbolic links followed) lies inside ``folder``."""
    try:
        return Path(path).resolve().is_relative_to(Path(folder).resolve())
    except (OSError, ValueError, RuntimeError):
        return False


def image_in(check: "Checker", folder: Path | None, relative: str, entry: Any, field: str | None) -> Path | None:
    """The image ``folder/relative`` if it exists; refuses a name that leads outside ``folder``."""
    parts = Path(relative).parts
    if Path(relative).is_absolute() or ".." in parts or "\0" in relative:
        check.fail(f"image path {relative!r} leads outside the image folder", entry, field)
    if folder is None:
        return None
    candidate = folder / relative
    try:
        if not candidate.is_file():
            return None
    except (OSError, ValueError):
        return None
    if not is_inside(candidate, folder):
        check.fail(f"image {relative!r} is a link to a file outside the image folder {str(folder)!r}", entry, field)
    return candidate


def safe_file_name(name: str) -> str:
    """A file name made from an item name: no separators or odd characters, not hidden, at most
    ``FILE_NAME_BYTES``; a name that had to change gets a short hash of the original (so two
    names never meet). The original name stays in the label files."""
    safe = _UNSAFE.sub("_", name).strip(" .")
    if safe != name or not safe or len(safe.encode("utf-8")) > FILE_NAME_BYTES:
        digest = hashlib.sha1(name.encode("utf-8", "surrogatepass")).hexdigest()[:10]
        head = safe.encode("utf-8")[: FILE_NAME_BYTES - 11].decode("utf-8", "ignore").strip(" .")
        safe = f"{head}-{digest}" if head else digest
    return safe


def unique_file_names(names: Iterable[str]) -> dict[str, str]:
    """:func:`safe_file_name` of each name, made unique (case-insensitively) in sorted order."""
    out: dict[str, str] = {}
    taken: set[str] = set()
    for name in sorted(set(names)):
        safe = base = safe_file_name(name)
        k = 1
        while safe.casefold() in taken:
            k += 1
            safe = f"{base}-{k}"
        taken.add(safe.casefold())
        out[name] = safe
    return out


def inside(folder: Path, path: Path) -> Path:
    """``path``, after checking that it stays inside ``folder`` (raises otherwise)."""
    if not os.path.abspath(path).startswith(os.path.abspath(folder) + os.sep):
        raise ContactLabError(f"refusing to write outside {folder}", file=path)
    return path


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
