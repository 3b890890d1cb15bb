"""The project's exception: every user-facing error names where it came from."""

from __future__ import annotations

from os import PathLike


class ContactLabError(Exception):
    """An error caused by input or environment, reported to the user in one line.

    ``file``, ``entry`` and ``field`` say where the problem is (any may be None):
    the file that was read, the entry inside it (an image name, a pair index),
    and the field of that entry.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | PathLike | None = None,
        entry: str | int | None = None,
        field: str | None = None,
    ) -> None:
        self.message = message
        self.file = None if file is None else str(file)
        self.entry = entry
        self.field = field
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = []
        if self.file is not None:
            where.append(self.file)
        if self.entry is not None:
            where.append(f"entry {self.entry!r}")
        if self.field is not None:
            where.append(f"field {self.field!r}")
        return f"{': '.join(where)}: {self.message}" if where else self.message
