"""Atomic writes, for every layer: write beside the target, fsync, then rename over it.

The temporary file is ``.<name>.<pid>.<random>.tmp`` beside the target. A
process killed mid-write leaves it behind; the next write of the same target
removes the temporaries of processes that are no longer running. A folder
that cannot be made or written (read-only, a file in the way, a full disk)
raises :class:`~contactlab.errors.ContactLabError` naming the path.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Iterable, Iterator

from contactlab.errors import ContactLabError


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``.

    A crash or an exception leaves the old file untouched (and no partial one).
    """
    path = Path(path)
    with os_errors(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(path)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file ordinary permissions
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        with os_errors(path):
            with open(tmp_path, "rb+") as fh:
                os.fsync(fh.fileno())
            os.replace(tmp_path, path)
    except OSError as exc:
        raise ContactLabError(f"cannot write ({exc.strerror or exc})", file=path) from None
    finally:
        with contextlib.suppress(OSError):
            tmp_path.unlink()


@contextlib.contextmanager
def os_errors(path: str | os.PathLike) -> Iterator[None]:
    """Turn an OSError (no permission, a file in the way, disk full) into one ContactLabError naming ``path``."""
    try:
        yield
    except OSError as exc:
        raise ContactLabError(f"cannot write ({exc.strerror or exc})", file=path) from None


def temporaries_of(path: Path) -> list[Path]:
    """The temporary files :func:`atomic_path` may have left beside ``path``."""
    try:
        return [p for p in path.parent.glob(f".{glob_escape(path.name)}.*.tmp") if p.is_file()]
    except OSError:
        return []


def remove_stale_temporaries(path: Path) -> int:
    """Remove temporaries beside ``path`` whose writing process is gone; returns how many."""
    removed = 0
    for tmp in temporaries_of(path):
        pid = tmp.name[len(path.name) + 2:].split(".", 1)[0]
        if pid.isdigit() and not _alive(int(pid)):
            with contextlib.suppress(OSError):
                tmp.unlink()
                removed += 1
    return removed


def glob_escape(name: str) -> str:
    return "".join(f"[{c}]" if c in "*?[" else c for c in name)


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_json_atomic(path: str | os.PathLike, data: Any, *, indent: int | None = None) -> None:
    write_text_atomic(path, json.dumps(data, indent=indent))


def write_json_entries_atomic(path: str | os.PathLike, entries: Iterable[tuple[str, Any]]) -> None:
    """A JSON object written one (key, value) at a time: the bytes of ``json.dumps(dict(entries))``
    without holding the whole text (or the whole object) in memory."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write("{")
            for k, (key, value) in enumerate(entries):
                fh.write((", " if k else "") + json.dumps(key) + ": " + json.dumps(value))
            fh.write("}")
