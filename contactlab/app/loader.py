"""Loads the body model and region scheme off the GUI thread.

The first load builds Anny's cache (a minute or more); the window stays
responsive and shows the build's progress lines (relayed from Anny's log)
in its status bar. Before the model has loaded, :func:`cached_neutral_mesh`
gives the pick views their mesh from disk without importing torch.
"""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QObject, Signal

from contactlab.errors import ContactLabError


class BodyLoader(QObject):
    """Runs in a worker thread; emits ``loaded(model, scheme)`` or ``failed(message)``."""

    progress = Signal(str)
    loaded = Signal(object, object)
    failed = Signal(str)

    def __init__(self, model_name: str) -> None:
        super().__init__()
        self.model_name = model_name

    def run(self) -> None:
        try:
            from contactlab.annotate.regions import load_region_scheme
            from contactlab.body import anny as anny_body
            from contactlab.body import load_body_model

            if self.model_name == "anny" and not anny_body.cache_is_built():
                self.progress.emit("Building the body model cache (first use, 1-3 minutes)...")
            else:
                self.progress.emit("Loading the body model...")
            model = load_body_model(self.model_name, progress=self.progress.emit)
            scheme = load_region_scheme(self.model_name)
            # The metrics' surface distances (review table, live numbers) use open3d: imported
            # here, off the GUI thread, and not at the first review (0.4 s).
            import open3d  # noqa: F401
        except Exception as exc:  # shown in a dialog; the window keeps running
            self.failed.emit(str(exc))
            return
        self.loaded.emit(model, scheme)


def cached_neutral_mesh(model_name: str) -> tuple[np.ndarray, np.ndarray, object] | None:
    """(vertices, faces, region scheme) from the neutral-mesh cache, or None when not cached or unusable."""
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.body.neutral_mesh import read_neutral_mesh

    mesh = read_neutral_mesh(model_name)
    if mesh is None:
        return None
    try:
        scheme = load_region_scheme(model_name)
    except ContactLabError:
        return None  # the loader reports it
    if len(scheme.face_region) != len(mesh.faces):
        return None
    return mesh.vertices, mesh.faces, scheme
