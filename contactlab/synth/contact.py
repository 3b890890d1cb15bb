"""The contact-making optimisation of a designed arrangement.

A short deterministic Adam run in 3D moves the designed bones of both
people (as small local rotations on top of the design) and B's horizontal
position, so that every target part pair touches while neither body enters
the other: the target distances (``fit.terms.region_pair_distance``) go to
zero, points of one body below the other's surface are pushed out, and a prior keeps the pose
near the design. Interpenetration is penalised with a fast local test (the
other body's nearest vertex and its normal); the winding-number test of
``body.proxy`` is the one the checks use.
"""

from __future__ import annotations

import contextlib
import dataclasses
from typing import Iterator

import numpy as np
import torch
from scipy import sparse
from scipy.spatial import cKDTree

from contactlab.body.params import BodyParams
from contactlab.fit.terms import region_pair_distance, subset_vertices
from contactlab.synth.parts import part_vertices

STEPS = 50
POSE_LR = 0.02
TRANSL_LR = 0.02
PRIOR_WEIGHT = 0.02
CONTACT_WEIGHT = 100.0
PENETRATION_WEIGHT = 1.0
TARGET_SUBSET = 250
# Every k-th vertex is tested for interpenetration during the optimisation.
PENETRATION_STRIDE = 3
NEAR_DISTANCE = 0.04
DONE_DISTANCE = 0.003
DONE_INSIDE = 10


@dataclasses.dataclass
class ContactResult:
    """Outcome of :func:`make_contact`.

    Attributes:
        params: optimised parameters of both people (world frame).
        target_distances: (T,) final distance of each target part pair, metres.
        steps: optimisation steps taken.
    """

    params: BodyParams
    target_distances: np.ndarray
    steps: int


def _free_mask(model, free_bones: tuple[list[str], list[str]]) -> torch.Tensor:
    mask = torch.zeros(2, len(model.pose_joint_names), 1)
    for person, bones in enumerate(free_bones):
        for bone in bones:
            mask[person, model.pose_joint_names.index(bone)] = 1.0
    return mask


def _target_sets(model, targets: list[tuple[str, str]], seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(subset_vertices(part_vertices(model, a), TARGET_SUBSET, seed),
             subset_vertices(part_vertices(model, b), TARGET_SUBSET, seed + 1)) for a, b in targets]


def vertex_normals(vertices: np.ndarray, incidence: sparse.csr_matrix, faces: np.ndarray) -> np.ndarray:
    """(V, 3) unit area-weighted vertex normals; ``incidence`` is :func:`face_incidence`."""
    tri = vertices[faces]
    normals = incidence @ np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)


def face_incidence(faces: np.ndarray, num_vertices: int) -> sparse.csr_matrix:
    """(V, F) sparse matrix with a one where a vertex is a corner of a face."""
    rows = faces.ravel()
    cols = np.repeat(np.arange(len(faces)), 3)
    return sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(num_vertices, len(faces)))


def penetration_loss(vertices: torch.Tensor, faces: np.ndarray, incidence: sparse.csr_matrix,
                     stride: int = PENETRATION_STRIDE) -> tuple[torch.Tensor, int]:
    """Depth of points of each body below the other's surface, summed; and their count.

    A point is below when it is within :data:`NEAR_DISTANCE` of the other body's
    nearest vertex and on the inner side of that vertex's normal: a cheap local
    stand-in for the winding-number test, good for the shallow overlaps here.
    """
    loss, count = vertices.new_zeros(()), 0
    for person in (0, 1):
        other = 1 - person
        points = vertices[person, ::stride]
        other_vertices = vertices[other].detach().numpy()
        tree = cKDTree(other_vertices)
        distance, nearest = tree.query(points.detach().numpy(), distance_upper_bound=NEAR_DISTANCE)
        close = np.flatnonzero(np.isfinite(distance))
        if len(close) == 0:
            continue
        index = torch.as_tensor(nearest[close])
        offset = points[torch.as_tensor(close)] - vertices[other, index]
        normals = torch.as_tensor(vertex_normals(other_vertices, incidence, faces)[nearest[close]], dtype=offset.dtype)
        depth = torch.relu(-(offset * normals).sum(-1))
        loss = loss + depth.sum()
        count += int((depth > 0).sum())
    return loss, count


@contextlib.contextmanager
def single_thread() -> Iterator[None]:
    """Run torch on one thread: these small ops are many times faster so on a busy machine."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def make_contact(model, start: BodyParams, targets: list[tuple[str, str]],
                 free_bones: tuple[list[str], list[str]], seed: int = 0, steps: int | None = None,
                 trace: list | None = None) -> ContactResult:
    """Optimise ``start`` (2 people, world frame) until the target parts touch.

    ``trace``, when given, receives (target distances, penetration, count) per step.
    """
    with single_thread():
        return _optimise(model, start, targets, free_bones, seed, STEPS if steps is None else steps, trace)


def _optimise(model, start: BodyParams, targets: list[tuple[str, str]], free_bones: tuple[list[str], list[str]],
              seed: int, steps: int, trace: list | None) -> ContactResult:
    faces = np.asarray(model.faces)
    incidence = face_incidence(faces, model.num_vertices)
    sets = _target_sets(model, targets, seed)
    mask = _free_mask(model, free_bones)
    pose_delta = torch.zeros_like(start.body_pose, requires_grad=True)
    b_shift = torch.zeros(2, requires_grad=True)
    optimiser = torch.optim.Adam([{"params": [pose_delta], "lr": POSE_LR},
                                  {"params": [b_shift], "lr": TRANSL_LR}], betas=(0.6, 0.99))
    schedule = torch.optim.lr_scheduler.LambdaLR(optimiser, lambda i: max(0.1, 1.0 - i / steps))
    step = 0
    for step in range(1, steps + 1):
        params = _apply(start, pose_delta * mask, b_shift)
        vertices = model.forward(params).vertices
        distances = torch.stack([region_pair_distance(vertices[0], vertices[1], ia, ib) for ia, ib in sets])
        penetration, inside_count = penetration_loss(vertices, faces, incidence)
        if trace is not None:
            trace.append((distances.detach().numpy().round(4), round(float(penetration.detach()), 4), inside_count))
        if distances.max().item() < DONE_DISTANCE and inside_count <= DONE_INSIDE:
            break
        loss = CONTACT_WEIGHT * distances.pow(2).sum() + PENETRATION_WEIGHT * penetration + PRIOR_WEIGHT * (pose_delta * mask).pow(2).sum()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()
    with torch.no_grad():
        params = _apply(start, pose_delta * mask, b_shift).detach()
        vertices = model.forward(params).vertices
        final = torch.stack([region_pair_distance(vertices[0], vertices[1], ia, ib) for ia, ib in sets])
    return ContactResult(params=params, target_distances=final.numpy(), steps=step)


def _apply(start: BodyParams, pose_delta: torch.Tensor, b_shift: torch.Tensor) -> BodyParams:
    """``start`` with local pose offsets and B moved horizontally by ``b_shift`` (x, z)."""
    zero = b_shift.new_zeros(1)
    shift = torch.stack([torch.zeros(3), torch.cat([b_shift[:1], zero, b_shift[1:]])])
    return start.replace(body_pose=start.body_pose + pose_delta, transl=start.transl + shift)
