"""Posable body models behind one interface (:class:`BodyModel`).

``load_body_model("anny")`` gives the default model; ``"smplx"`` needs a
user-given model folder. Models are cached per process: loading twice is free.
"""

from __future__ import annotations

import functools

from contactlab.body.base import BodyModel, BodyOutput
from contactlab.body.params import BodyParams, ParamSpec

MODEL_NAMES = ("anny", "smplx")


@functools.lru_cache(maxsize=4)
def _load_cached(name: str, model_path: str | None, device: str):
    if name == "anny":
        from contactlab.body.anny import AnnyBody

        return AnnyBody(device=device, progress=print)
    if name == "smplx":
        from contactlab.body.smplx import SmplxBody

        return SmplxBody(model_path, device=device)
    raise ValueError(f"unknown body model {name!r}; known: {', '.join(MODEL_NAMES)}")


def load_body_model(name: str = "anny", *, model_path: str | None = None, device: str = "cpu") -> BodyModel:
    """The body model called ``name`` (``anny`` or ``smplx``), loaded once per process."""
    return _load_cached(name, None if model_path is None else str(model_path), device)


__all__ = ["BodyModel", "BodyOutput", "BodyParams", "ParamSpec", "load_body_model", "MODEL_NAMES"]
