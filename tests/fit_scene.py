"""A small two-person scene with ground truth for the fitter's tests.

Regions here are a stand-in partition (each vertex joins the nearest of 75
farthest-point seeds on the neutral mesh), so the tests do not depend on the
region scheme. Person B is placed to the right of A and slid along x until the
two bodies touch, so the true contact is known from the geometry.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

from contactlab.body.keypoints import BODY25
from contactlab.fit.camera import Camera
from contactlab.fit.init import orientation_from_yaw
from contactlab.fit.problem import FitProblem
from contactlab.fit import metrics


def stand_in_regions(model, count: int = 75) -> tuple[list[np.ndarray], np.ndarray]:
    """(region vertex lists, vertex_region) of a farthest-point partition of the neutral mesh."""
    v = model.neutral_vertices()
    seeds = [int(np.argmax(v[:, 1]))]
    dist = np.linalg.norm(v - v[seeds[0]], axis=1)
    for _ in range(count - 1):
        seeds.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.linalg.norm(v - v[seeds[-1]], axis=1))
    labels = np.argmin(np.linalg.norm(v[:, None] - v[seeds][None], axis=-1), axis=1)
    return [np.flatnonzero(labels == r) for r in range(count)], labels


@dataclasses.dataclass
class Scene:
    truth: object  # BodyParams
    vertices: torch.Tensor
    camera: Camera
    keypoints: list[np.ndarray]
    region_pairs: np.ndarray
    facet_pairs: np.ndarray


def make_scene(model, regions, vertex_region, seed: int = 0, layout: str = "body25") -> Scene:
    rng = np.random.default_rng(seed)
    camera = Camera.default(1280, 960)
    truth = model.neutral_params(2)
    for p, (x, yaw) in enumerate(((-0.3, 0.4), (0.3, -0.4))):
        truth.global_orient[p] = orientation_from_yaw(yaw + rng.normal(0, 0.1)).float()
        truth.transl[p] = torch.tensor([x, -0.1 + rng.normal(0, 0.05), 3.2 + rng.normal(0, 0.1)])
        truth.body_pose[p] = torch.as_tensor(rng.normal(0, 0.08, (33, 3)), dtype=torch.float32)
        truth.shape[p] = torch.as_tensor(rng.uniform(0.35, 0.65, 6), dtype=torch.float32)
    _touch(model, truth)
    with torch.no_grad():
        vertices = model.forward(truth).vertices
        keypoints = camera.project(model.keypoints(vertices, layout))
    kp = [np.concatenate([keypoints[p].numpy(), np.ones((keypoints.shape[1], 1))], 1) for p in range(2)]
    predicted = metrics.predicted_contact(vertices[0], vertices[1], vertex_region, vertex_region, len(regions), 0.03)
    region_pairs = np.argwhere(predicted)
    facet_pairs = _touching_facets(model, vertices, rng)
    return Scene(truth, vertices, camera, kp, region_pairs, facet_pairs)


def _touch(model, params) -> None:
    """Slide B along x towards A until the bodies are 5 mm apart, then back
    off until no vertex of either body is inside the other's proxy."""
    from scipy.spatial import cKDTree

    from contactlab.body.proxy import load_proxy

    for _ in range(8):
        with torch.no_grad():
            v = model.forward(params).vertices.numpy()
        gap, _ = cKDTree(v[0]).query(v[1])
        params.transl[1, 0] -= float(gap.min()) - 0.005
    from contactlab.fit.terms import penetration_loss

    proxy = load_proxy(model)
    faces = proxy.faces_tensor()
    for _ in range(60):
        with torch.no_grad():
            posed = proxy.posed(model.forward(params).vertices)
            _, count = penetration_loss(posed[0], posed[1], faces, 0.1)
        if count == 0:
            return
        params.transl[1, 0] += 0.005


def _touching_facets(model, vertices, rng, count: int = 3) -> np.ndarray:
    from scipy.spatial import cKDTree

    f = model.faces
    ca = vertices[0].numpy()[f].mean(1)
    cb = vertices[1].numpy()[f].mean(1)
    dist, nearest = cKDTree(cb).query(ca)
    order = np.argsort(dist)[: 50]
    chosen = rng.choice(order, size=count, replace=False)
    return np.stack([chosen, nearest[chosen]], 1)


def perturbed_problem(scene: Scene, model, seed: int = 0, layout: str = "body25", noise: float = 1.0) -> FitProblem:
    """The scene as a FitProblem starting from the truth perturbed by ``noise``."""
    rng = np.random.default_rng(1000 + seed)
    start = scene.truth.detach()
    start.transl += torch.as_tensor(rng.normal(0, 0.1 * noise, (2, 3)), dtype=torch.float32)
    start.body_pose += torch.as_tensor(rng.normal(0, 0.1 * noise, (2, 33, 3)), dtype=torch.float32)
    start.global_orient += torch.as_tensor(rng.normal(0, 0.1 * noise, (2, 3)), dtype=torch.float32)
    start.shape = torch.full_like(start.shape, 0.5)
    return FitProblem(keypoints=scene.keypoints, camera=scene.camera, layout=layout, region_pairs=scene.region_pairs,
                      facet_pairs=scene.facet_pairs, init_params=start)


def short_config(stage1: int = 12, stage2: int = 6):
    """The default FitConfig with its two stages cut to ``stage1`` and ``stage2`` steps (fast tests)."""
    from contactlab.fit.config import FitConfig

    config = FitConfig()
    first, second = config.stages
    config.stages = [dataclasses.replace(first, max_steps=stage1, min_steps=stage1),
                     dataclasses.replace(second, max_steps=stage2, min_steps=stage2)]
    return config
