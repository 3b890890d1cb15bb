"""A small real project for the app's tests: two images, persons, pairs and fits.

Written with the store's own API; the fits are Anny bodies standing in front
of the camera, so the scene view and the overlay have something to show.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from contactlab.annotate.signature import PairAnnotation

WIDTH, HEIGHT = 640, 480


def _fit_params(model, x_offsets: list[float]) -> dict[int, dict]:
    out = {}
    for idx, x in enumerate(x_offsets):
        params = model.neutral_params()
        params.global_orient[0] = torch_tensor([math.pi, 0.0, 0.0])
        params.transl[0] = torch_tensor([x, 0.0, 3.5])
        out[idx] = params.to_dict()
    return out


def torch_tensor(values):
    import torch

    return torch.tensor(values, dtype=torch.float32)


def _boxes(model, x_offsets: list[float]) -> list[list[float]]:
    """Each body's bounding box in the image, through the fitter's default camera."""
    from contactlab.fit.camera import Camera

    camera = Camera.default(WIDTH, HEIGHT)
    vertices = model.neutral_vertices() * np.array([1.0, -1.0, -1.0])  # rotated by pi about x
    out = []
    for x in x_offsets:
        points = vertices + np.array([x, 0.0, 3.5])
        u = camera.fx * points[:, 0] / points[:, 2] + camera.cx
        v = camera.fy * points[:, 1] / points[:, 2] + camera.cy
        out.append([float(u.min()), float(v.min()), float(u.max()), float(v.max())])
    return out


def build_project(folder: Path, model, num_items: int = 2, persons_per_item: int = 3):
    """A project at ``folder`` with ``num_items`` images of ``persons_per_item`` people, one pair each."""
    from PIL import Image

    from contactlab.io.store import Project

    project = Project.create(folder)
    (folder / "images").mkdir(exist_ok=True)
    rng = np.random.default_rng(0)
    for k in range(num_items):
        name = f"scene_{k:03d}.png"
        pixels = (rng.random((HEIGHT, WIDTH, 3)) * 60 + 80).astype(np.uint8)
        Image.fromarray(pixels).save(folder / "images" / name)
        item_id = project.add_item(name, f"images/{name}", WIDTH, HEIGHT)
        offsets = [(-0.45 + j * 0.5) for j in range(persons_per_item)]
        for box in _boxes(model, offsets):
            project.add_person(item_id, box=box)
        pair_id = project.add_pair(item_id, PairAnnotation(0, 1))
        project.add_fit(pair_id, _fit_params(model, offsets[:2]), kind="reference")
    return project
