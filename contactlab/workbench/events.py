"""A tiny event type for the workbench models (no Qt).

Each model owns a few :class:`Event` attributes; the window (or a test)
``connect``s callbacks and the model ``emit``s. Callbacks run at once, on the
thread that emits, in the order they were connected. Work done in other
threads reaches its events through a model's ``poll()`` (see
:mod:`contactlab.workbench.live`), which the window calls on its own thread.
"""

from __future__ import annotations

from typing import Any, Callable


class Event:
    """A list of callbacks: ``connect(cb)``, ``disconnect(cb)``, ``emit(*args)``."""

    def __init__(self) -> None:
        self._callbacks: list[Callable[..., Any]] = []

    def connect(self, callback: Callable[..., Any]) -> Callable[..., Any]:
        self._callbacks.append(callback)
        return callback

    def disconnect(self, callback: Callable[..., Any]) -> None:
        if callback in self._callbacks:
            self._callbacks.remove(callback)

    def emit(self, *args: Any) -> None:
        for callback in list(self._callbacks):
            callback(*args)

    def __len__(self) -> int:
        return len(self._callbacks)
