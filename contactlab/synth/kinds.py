"""Hand-designed starting arrangements of each interaction kind.

Each kind gives, for a seed's random generator: the two phenotypes, each
person's pose design (arm segment directions in their own frame), where B
stands relative to A (A at the origin facing +z), which body parts the
contact-making optimisation should bring together, and which bones it may
move. Directions: +x is A's left, +y up, +z forward.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from contactlab.synth.posing import PoseDesign

ARM_L = ["shoulder01.L", "upperarm01.L", "lowerarm01.L", "wrist.L"]
ARM_R = [bone.replace(".L", ".R") for bone in ARM_L]
SPINE = ["spine03", "spine01"]


@dataclasses.dataclass
class Arrangement:
    """The designed start of a scene (before the contact-making optimisation).

    Attributes:
        kind: interaction kind name.
        shapes: (2, 6) Anny phenotypes of A and B.
        designs: pose design of A and of B, each in its own frame.
        b_place: (x, z, yaw) of B in A's frame, metres and radians.
        targets: (part of A, part of B) pairs that must touch.
        free_bones: bones the optimisation may rotate, for A and for B.
        taller_first: swap the phenotypes when B comes out taller than A.
    """

    kind: str
    shapes: np.ndarray
    designs: tuple[PoseDesign, PoseDesign]
    b_place: tuple[float, float, float]
    targets: list[tuple[str, str]]
    free_bones: tuple[list[str], list[str]]
    taller_first: bool = False


def adult_shape(rng: np.random.Generator) -> np.ndarray:
    """gender, age, muscle, weight, height, proportions of a random adult."""
    return np.array([rng.uniform(0, 1), rng.uniform(0.4, 0.75), rng.uniform(0.3, 0.7),
                     rng.uniform(0.3, 0.7), rng.uniform(0.35, 0.7), rng.uniform(0.35, 0.65)])


def child_shape(rng: np.random.Generator) -> np.ndarray:
    """A child of roughly four to eight years."""
    return np.array([rng.uniform(0, 1), rng.uniform(0.12, 0.22), rng.uniform(0.4, 0.6),
                     rng.uniform(0.4, 0.6), rng.uniform(0.4, 0.6), rng.uniform(0.4, 0.6)])


def _unit(*xyz: float) -> np.ndarray:
    v = np.asarray(xyz, dtype=np.float64)
    return v / np.linalg.norm(v)


def _jitter(direction: np.ndarray, rng: np.random.Generator, degrees: float) -> np.ndarray:
    return _unit(*(direction + rng.normal(0.0, np.radians(degrees), 3)))


def _design(rng: np.random.Generator, degrees: float = 4.0, rotations: dict | None = None, **directions) -> PoseDesign:
    """A design from keyword directions like ``upperarm01_L=(x, y, z)``, jittered."""
    dirs = {name.replace("_", "."): _jitter(_unit(*vec), rng, degrees) for name, vec in directions.items()}
    return PoseDesign(directions=dirs, rotations={k: np.asarray(v, dtype=float) for k, v in (rotations or {}).items()})


def _relaxed(rng: np.random.Generator, side: str) -> dict[str, tuple[float, float, float]]:
    """Directions of an arm hanging at the side (``side`` is "L" or "R")."""
    sign = 1.0 if side == "L" else -1.0
    return {f"upperarm01_{side}": (sign * 0.22, -1.0, rng.uniform(-0.05, 0.1)),
            f"lowerarm01_{side}": (sign * 0.12, -1.0, rng.uniform(0.15, 0.35))}


def hug(rng: np.random.Generator) -> Arrangement:
    """Face to face; A's arms over B's shoulders, B's arms around A's waist."""
    head_turn = {"neck01": (0.0, 0.45, 0.0)}
    a = _design(rng, rotations=head_turn, upperarm01_L=(0.6, 0.1, 0.8), lowerarm01_L=(-0.6, 0.05, 0.8),
                upperarm01_R=(-0.6, 0.1, 0.8), lowerarm01_R=(0.6, 0.05, 0.8))
    b = _design(rng, rotations=head_turn, upperarm01_L=(0.55, -0.55, 0.65), lowerarm01_L=(-0.6, -0.05, 0.8),
                upperarm01_R=(-0.55, -0.55, 0.65), lowerarm01_R=(0.6, -0.05, 0.8))
    return Arrangement(
        "hug", np.stack([adult_shape(rng), adult_shape(rng)]), (a, b),
        (rng.normal(0, 0.02), 0.31 + rng.normal(0, 0.015), np.pi + rng.normal(0, 0.05)),
        [("hand.L", "upper_back"), ("hand.R", "upper_back"), ("lower_back", "hand.L"),
         ("lower_back", "hand.R")],
        (ARM_L + ARM_R + SPINE, ARM_L + ARM_R + SPINE),
        taller_first=True,  # the taller one's arms go over the shoulders
    )


def handshake(rng: np.random.Generator) -> Arrangement:
    """Face to face at arm's length, right hands joined between them."""
    def shaker() -> PoseDesign:
        return _design(rng, upperarm01_R=(-0.08, -1.0, 0.45), lowerarm01_R=(0.35, 0.0, 1.0), **_relaxed(rng, "L"))
    return Arrangement(
        "handshake", np.stack([adult_shape(rng), adult_shape(rng)]), (shaker(), shaker()),
        (-0.1 + rng.normal(0, 0.02), 0.85 + rng.normal(0, 0.03), np.pi + rng.normal(0, 0.08)),
        [("hand.R", "hand.R")],
        (ARM_R, ARM_R),
    )


def hand_on_shoulder(rng: np.random.Generator) -> Arrangement:
    """Face to face; A's right hand rests on B's left shoulder."""
    a = _design(rng, upperarm01_R=(-0.05, -0.25, 1.0), lowerarm01_R=(0.05, 0.25, 1.0), **_relaxed(rng, "L"))
    b = _design(rng, **_relaxed(rng, "L"), **_relaxed(rng, "R"))
    return Arrangement(
        "hand_on_shoulder", np.stack([adult_shape(rng), adult_shape(rng)]), (a, b),
        (rng.normal(0, 0.02), 0.6 + rng.normal(0, 0.02), np.pi + rng.normal(0, 0.1)),
        [("hand.R", "shoulder.L")],
        (ARM_R, ["clavicle.L", "shoulder01.L"]),
    )


def arm_around_waist(rng: np.random.Generator) -> Arrangement:
    """Side by side, B at A's left; A's left arm behind B, hand on B's waist."""
    a = _design(rng, upperarm01_L=(0.3, -0.9, -0.35), lowerarm01_L=(1.0, -0.15, 0.15), **_relaxed(rng, "R"))
    b = _design(rng, **_relaxed(rng, "L"), upperarm01_R=(-0.1, -1.0, 0.2), lowerarm01_R=(-0.05, -1.0, 0.35))
    return Arrangement(
        "arm_around_waist", np.stack([adult_shape(rng), adult_shape(rng)]), (a, b),
        (0.42 + rng.normal(0, 0.02), rng.normal(0, 0.02), rng.normal(0, 0.08)),
        [("hand.L", "waist.L"), ("hand.L", "lower_back")],
        (ARM_L, ARM_R),
    )


def holding_hands(rng: np.random.Generator) -> Arrangement:
    """Side by side, B at A's left; A's left hand holds B's right hand."""
    a = _design(rng, upperarm01_L=(0.3, -1.0, 0.05), lowerarm01_L=(0.3, -1.0, 0.25), **_relaxed(rng, "R"))
    b = _design(rng, upperarm01_R=(-0.3, -1.0, 0.05), lowerarm01_R=(-0.3, -1.0, 0.25), **_relaxed(rng, "L"))
    return Arrangement(
        "holding_hands", np.stack([adult_shape(rng), adult_shape(rng)]), (a, b),
        (0.62 + rng.normal(0, 0.03), rng.normal(0, 0.03), rng.normal(0, 0.1)),
        [("hand.L", "hand.R")],
        (ARM_L, ARM_R),
    )


def child_and_adult(rng: np.random.Generator) -> Arrangement:
    """An adult (A) walks a child (B, at A's left) by the hand; the child reaches up."""
    a = _design(rng, upperarm01_L=(0.3, -1.0, 0.1), lowerarm01_L=(0.35, -1.0, 0.3), **_relaxed(rng, "R"))
    b = _design(rng, upperarm01_R=(-0.7, 0.25, 0.15), lowerarm01_R=(-0.6, 0.55, 0.2), **_relaxed(rng, "L"))
    return Arrangement(
        "child_and_adult", np.stack([adult_shape(rng), child_shape(rng)]), (a, b),
        (0.55 + rng.normal(0, 0.02), rng.normal(0, 0.03), rng.normal(0, 0.1)),
        [("hand.L", "hand.R")],
        (ARM_L, ARM_R),
    )


KINDS: dict[str, Callable[[np.random.Generator], Arrangement]] = {
    "hug": hug,
    "handshake": handshake,
    "hand_on_shoulder": hand_on_shoulder,
    "arm_around_waist": arm_around_waist,
    "holding_hands": holding_hands,
    "child_and_adult": child_and_adult,
}
