"""Reading JSON label files: whole (:func:`load_json`) or one top-level entry at a time
(:func:`iter_json_object`), with the same checks: a key twice in one object, NaN or infinity,
nesting too deep, and truncation reported with its line and column.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Iterator

from contactlab.errors import ContactLabError
from contactlab.io.formats.common import Checker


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
        return json.loads(text, parse_constant=_refuse_constant, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as exc:
        raise ContactLabError(
            f"not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno}; truncated?)", file=path
        ) from None
    except ValueError as exc:
        raise ContactLabError(str(exc), file=path) from None
    except RecursionError:
        raise ContactLabError("the JSON is nested too deeply to read", file=path) from None


STREAM_CHUNK = 1 << 20  # characters read at a time by iter_json_object


def iter_json_object(path: str | os.PathLike) -> Iterator[tuple[str, Any]]:
    """The (key, value) entries of a file holding one JSON object, parsed one entry at a time.

    The same checks and messages as :func:`load_json` (a key twice, NaN,
    truncation with its line and column), but the file is never in memory
    whole: a 200 MB signature file is read in 1 MB pieces.
    """
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as fh:
            yield from _JsonStream(fh, path).entries()
    except FileNotFoundError:
        raise ContactLabError("file not found", file=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ContactLabError(f"cannot read the file ({exc})", file=path) from None
    except RecursionError:
        raise ContactLabError("the JSON is nested too deeply to read", file=path) from None


class _JsonStream:
    """A read buffer over a text file that decodes one JSON value at a time."""

    def __init__(self, fh: Any, path: Path) -> None:
        self.fh, self.path = fh, path
        self.decoder = json.JSONDecoder(parse_constant=_refuse_constant, object_pairs_hook=_unique_keys)
        self.buf, self.pos, self.eof = "", 0, False
        self.lines, self.column = 0, 0  # newlines in, and characters after the last newline of, dropped text

    def entries(self) -> Iterator[tuple[str, Any]]:
        if self._next_char() != "{":
            self.fh.seek(0)  # not an object: let the whole-file reader say what it is
            value = load_json(self.path)
            Checker(self.path).obj(value)
        self.pos += 1
        seen: set[str] = set()
        if self._next_char() == "}":
            self.pos += 1
            return self._end()
        while True:
            if self._next_char() != '"':
                self._fail("Expecting property name enclosed in double quotes")
            key = self._value()
            if key in seen:
                raise ContactLabError(f"the key {key!r} appears twice in one object (only one can be kept)",
                                      file=self.path)
            seen.add(key)
            if self._next_char() != ":":
                self._fail("Expecting ':' delimiter")
            self.pos += 1
            self._next_char()
            yield key, self._value()
            char = self._next_char()
            self.pos += 1
            if char == "}":
                return self._end()
            if char != ",":
                self._fail("Expecting ',' delimiter", self.pos - 1)

    def _end(self) -> None:
        if self._next_char() != "":
            self._fail("Extra data")

    def _next_char(self) -> str:
        """Skip white space; the next character ('' at the end of the file)."""
        while True:
            while self.pos < len(self.buf) and self.buf[self.pos] in " \t\r\n":
                self.pos += 1
            if self.pos < len(self.buf) or not self._read():
                return self.buf[self.pos] if self.pos < len(self.buf) else ""

    def _read(self) -> bool:
        if self.eof:
            return False
        if self.pos > STREAM_CHUNK:  # drop what was decoded, keeping the count of lines for messages
            dropped = self.buf[: self.pos]
            newlines = dropped.count("\n")
            self.lines += newlines
            self.column = len(dropped) - dropped.rfind("\n") - 1 if newlines else self.column + len(dropped)
            self.buf, self.pos = self.buf[self.pos:], 0
        chunk = self.fh.read(STREAM_CHUNK)
        self.eof = not chunk
        self.buf += chunk
        return bool(chunk)

    def _value(self) -> Any:
        while True:
            try:
                value, end = self.decoder.raw_decode(self.buf, self.pos)
            except json.JSONDecodeError as exc:
                if self._read():
                    continue
                self._fail(exc.msg, exc.pos)
            except ValueError as exc:
                raise ContactLabError(str(exc), file=self.path) from None
            if end == len(self.buf) and self._read():
                continue  # a number may go on in the next piece
            self.pos = end
            return value

    def _fail(self, message: str, pos: int | None = None) -> None:
        pos = self.pos if pos is None else pos
        before = self.buf[:pos]
        newlines = before.count("\n")
        line = self.lines + newlines + 1
        column = (pos - before.rfind("\n")) if newlines else self.column + pos + 1
        raise ContactLabError(f"not valid JSON ({message} at line {line} column {column}; truncated?)",
                              file=self.path)


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict:
    """An object's dict; a key that appears twice is an error (``json`` would keep only the last)."""
    out = dict(pairs)
    if len(out) != len(pairs):
        seen: set[str] = set()
        for key, _ in pairs:
            if key in seen:
                raise ValueError(f"the key {key!r} appears twice in one object (only one can be kept)")
            seen.add(key)
    return out


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number JSON allows (NaN or infinity)")
