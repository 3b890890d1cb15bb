"""The optimizer that fits two bodies to 2D keypoints and a contact signature.

Modules: ``terms`` (loss terms as tensor functions), ``camera`` (pinhole
camera), ``priors`` (pose limits and shape prior), ``init`` (start from
keypoints), ``fitter`` (the step-by-step, streaming two-stage fitter) and
``metrics`` (PCC, contact F1, interpenetration, MPJPE). Nothing here knows
widgets, threads or the store.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "Camera": "contactlab.fit.camera",
    "FitProblem": "contactlab.fit.problem",
    "GroundPlane": "contactlab.fit.problem",
    "FitConfig": "contactlab.fit.config",
    "StageConfig": "contactlab.fit.config",
    "Fitter": "contactlab.fit.fitter",
    "FitResult": "contactlab.fit.fitter",
    "ProgressEvent": "contactlab.fit.fitter",
}


def __getattr__(name: str):
    """Lazy exports, so ``import contactlab.fit.terms`` stays light."""
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'contactlab.fit' has no attribute {name!r}")


__all__ = list(_EXPORTS)
