"""Body parameters to vertices: the one place every reader asks.

A stored fit keeps one ``BodyParams.to_dict()`` per person id (see
:class:`contactlab.io.store.Fit`); :func:`stored_params` stacks the persons
asked for, in that order, and :func:`posed_vertices` poses them without
gradients on the model's device and dtype.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from contactlab.errors import ContactLabError

if TYPE_CHECKING:
    import numpy as np
    import torch

    from contactlab.body.base import BodyModel
    from contactlab.body.params import BodyParams


def stored_params(params: Mapping[str, dict], person_ids: Sequence[int], model: "BodyModel | None" = None,
                  *, source: str | None = None) -> "BodyParams":
    """The persons ``person_ids`` of a stored fit's ``params``, stacked in that order.

    With ``model`` the shapes are checked against its parameter spec.
    """
    from contactlab.body.params import BodyParams

    people = []
    for person in person_ids:
        data = params.get(str(person))
        if data is None:
            raise ContactLabError(f"no body parameters for person {person}", entry=source, field="params")
        people.append(BodyParams.from_dict(data, expect=None if model is None else model.spec, source=source))
    return BodyParams.cat(people)


def posed_vertices(model: "BodyModel", params: "BodyParams") -> "torch.Tensor":
    """(P, V, 3) vertices of ``params`` posed by ``model``, without gradients."""
    import torch

    with torch.no_grad():
        return model.forward(params.to(model.device, model.dtype)).vertices


def posed_fit(model: "BodyModel", params: Mapping[str, dict], person_ids: Sequence[int] | None = None,
              *, source: str | None = None) -> dict[int, "np.ndarray"]:
    """Vertices (V, 3) of each person of a stored fit's ``params`` as numpy, keyed by person id."""
    ids = sorted((int(p) for p in params), key=int) if person_ids is None else [int(p) for p in person_ids]
    vertices = posed_vertices(model, stored_params(params, ids, model, source=source)).cpu().numpy()
    return {pid: vertices[k] for k, pid in enumerate(ids)}
