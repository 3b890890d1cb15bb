"""Synthetic two-person scenes in contact with ground truth (demo, test and benchmark data)."""

from __future__ import annotations

from contactlab.synth.kinds import KINDS
from contactlab.synth.project import write_scenes
from contactlab.synth.scene import Scene, generate_scene, generate_scenes

__all__ = ["KINDS", "Scene", "generate_scene", "generate_scenes", "write_scenes"]
