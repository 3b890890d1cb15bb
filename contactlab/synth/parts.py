"""Body parts that a scene design asks to bring into contact.

A part is a set of vertex ids chosen on the neutral body from its skinning
(which bone moves a vertex most) and the direction its surface faces at
rest. Parts only steer the contact-making optimisation; the ground-truth
signature is read off the final geometry with the region scheme.
"""

from __future__ import annotations

import functools
import re

import numpy as np

from contactlab.geometry import vertex_normals

_HAND = r"(wrist|finger\d-\d|metacarpal\d)"
_TORSO_UPPER = r"(spine01|spine02|clavicle\.[LR])"
_TORSO_LOWER = r"(spine03|spine04|spine05|pelvis\.[LR])"

# part name -> (bone-name pattern, facing direction or None, minimal cosine)
PART_RULES: dict[str, tuple[str, tuple[float, float, float] | None, float]] = {
    "hand.L": (_HAND + r"\.L", None, 0.0),
    "hand.R": (_HAND + r"\.R", None, 0.0),
    "upper_back": (_TORSO_UPPER, (0.0, 0.0, -1.0), 0.5),
    "lower_back": (_TORSO_LOWER, (0.0, 0.0, -1.0), 0.4),
    "chest": (_TORSO_UPPER, (0.0, 0.0, 1.0), 0.5),
    "belly": (_TORSO_LOWER, (0.0, 0.0, 1.0), 0.5),
    "waist.L": (_TORSO_LOWER, (1.0, 0.0, 0.0), 0.5),
    "waist.R": (_TORSO_LOWER, (-1.0, 0.0, 0.0), 0.5),
    "shoulder.L": (r"(clavicle|shoulder01|upperarm01)\.L", (0.0, 1.0, 0.0), 0.5),
    "shoulder.R": (r"(clavicle|shoulder01|upperarm01)\.R", (0.0, 1.0, 0.0), 0.5),
}


@functools.lru_cache(maxsize=4)
def _model_parts(model) -> dict[str, np.ndarray]:
    rest = np.asarray(model.neutral_vertices())
    normals = vertex_normals(rest, np.asarray(model.faces))
    bone_index, bone_weight = model.skinning_weights
    dominant = bone_index[np.arange(len(bone_index)), bone_weight.argmax(axis=1)]
    labels = np.array(model.bone_labels)[dominant]
    parts = {}
    for name, (pattern, facing, min_cos) in PART_RULES.items():
        matcher = re.compile(pattern + r"$")
        mask = np.array([bool(matcher.match(label)) for label in labels])
        if facing is not None:
            mask &= normals @ np.asarray(facing) >= min_cos
        parts[name] = np.flatnonzero(mask)
    return parts


def part_vertices(model, name: str) -> np.ndarray:
    """Vertex ids of the part ``name`` (a key of :data:`PART_RULES`)."""
    return _model_parts(model)[name]
