"""Posable body models behind one interface (:class:`BodyModel`).

``load_body_model("anny")`` gives the default model; ``"smplx"`` needs a
user-given model folder. Models are cached per process: loading twice is free.
Importing this package does not import torch (the window reads the cached
neutral mesh, :mod:`contactlab.body.neutral_mesh`, before torch has loaded).
"""

from __future__ import annotations

import importlib
import threading
from typing import TYPE_CHECKING, Any, Callable

if TYPE_CHECKING:
    from contactlab.body.base import BodyModel, BodyOutput
    from contactlab.body.params import BodyParams, ParamSpec

# Re-exported lazily, so that ``contactlab.body.neutral_mesh`` can be imported without torch.
_LAZY = {"BodyModel": "base", "BodyOutput": "base", "BodyParams": "params", "ParamSpec": "params"}

MODEL_NAMES = ("anny", "smplx")

_loaded: dict[tuple[str, str | None, str], BodyModel] = {}
_loading = threading.Lock()


def _build(name: str, model_path: str | None, device: str, progress: Callable[[str], None]) -> BodyModel:
    if name == "anny":
        from contactlab.body.anny import AnnyBody

        return AnnyBody(device=device, progress=progress)
    if name == "smplx":
        from contactlab.body.smplx import SmplxBody

        return SmplxBody(model_path, device=device)
    raise ValueError(f"unknown body model {name!r}; known: {', '.join(MODEL_NAMES)}")


def load_body_model(name: str = "anny", *, model_path: str | None = None, device: str = "cpu",
                    progress: Callable[[str], None] | None = None) -> BodyModel:
    """The body model called ``name`` (``anny`` or ``smplx``), loaded once per process.

    ``progress`` receives the lines of a first (cold-cache) build; default: print them.
    """
    key = (name, None if model_path is None else str(model_path), device)
    with _loading:
        if key not in _loaded:
            _loaded[key] = _build(*key, progress or print)
        return _loaded[key]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f"contactlab.body.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["BodyModel", "BodyOutput", "BodyParams", "ParamSpec", "load_body_model", "MODEL_NAMES"]
