"""Stage 2's keypoint pull and the limb keypoints near a person's annotated contact
(``StageConfig.contact_limb_keypoints``, ``FitConfig.contact_limb_radius``)."""

from __future__ import annotations

import numpy as np
import torch

from contactlab.body.keypoints import BODY25
from contactlab.fit import terms
from contactlab.fit.camera import Camera
from contactlab.fit.config import FitConfig
from contactlab.fit.fitter import Fitter
from contactlab.fit.problem import FitProblem

I = {name: i for i, name in enumerate(BODY25)}


def test_keypoint_loss_scale_lowers_one_keypoint_and_keeps_the_others():
    projected = torch.tensor([[[10.0, 0.0], [0.0, 20.0], [5.0, 5.0]]])
    target = torch.tensor([[[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [5.0, 5.0, 1.0]]])
    box = torch.tensor([512.0])
    full = terms.keypoint_loss(projected, target, box, 512.0, 100.0)
    halved = terms.keypoint_loss(projected, target, box, 512.0, 100.0, torch.tensor([[1.0, 0.5, 1.0]]))
    dropped = terms.keypoint_loss(projected, target, box, 512.0, 100.0, torch.tensor([[1.0, 0.0, 1.0]]))
    cost = [terms.gmof(torch.tensor(r), 100.0) / 3 / 100.0**2 for r in (10.0, 20.0)]
    assert torch.isclose(full, cost[0] + cost[1])
    assert torch.isclose(halved, cost[0] + 0.5 * cost[1]) and torch.isclose(dropped, cost[0])


def test_keypoints_near_marks_limb_keypoints_only():
    names = ["nose", "left_wrist", "right_wrist", "left_hip", "left_knee"]
    keypoints = np.array([[0, 0, 0], [1, 0, 0], [-1, 0, 0], [1.02, 0, 0], [1, -0.08, 0]], dtype=float)
    vertices = np.array([[1.05, 0, 0], [0, 0, 0], [-1, 3, 0]])
    near = terms.keypoints_near(keypoints, names, vertices, np.array([0]), 0.1)
    assert near.tolist() == [False, True, False, False, True]  # the hip is near too, but is no limb keypoint
    assert not terms.keypoints_near(keypoints, names, vertices, np.array([], dtype=int), 0.1).any()


def test_the_fitter_weights_the_limb_keypoints_near_each_persons_contact(anny):
    """A's right palm touches B's left front knee: A's right wrist and B's left knee are the contact
    limbs; with the stage's share 0.25 they weigh a quarter in the keypoint term, nothing else moves."""
    import dataclasses

    from contactlab.annotate.regions import load_region_scheme

    names = load_region_scheme("anny").names
    palm, knee = names.index("right palm"), names.index("left front knee")
    kp = np.zeros((25, 3))
    kp[:, :2] = np.random.default_rng(0).uniform(100, 300, (25, 2))
    kp[:, 2] = 0.9
    problem = FitProblem(keypoints=[kp, kp.copy()], camera=Camera.default(400, 400), region_pairs=[[palm, knee]],
                         init_params=anny.neutral_params(2))
    config = FitConfig()
    config.stages = [dataclasses.replace(s, contact_limb_keypoints=0.25) for s in config.stages]
    fitter = Fitter(anny, problem, config)
    table = fitter._contact_limbs.numpy()
    assert np.flatnonzero(table[0]).tolist() == [I["right_wrist"]]
    assert np.flatnonzero(table[1]).tolist() == [I["left_knee"]]
    with torch.no_grad():
        vertices = anny.forward(problem.init_params).vertices
        scaled = fitter._keypoint_term(vertices)
        fitter.config.stages = FitConfig().stages
        plain = fitter._keypoint_term(vertices)
        projected = problem.camera.project(anny.keypoints(vertices, "body25"))
        target = torch.stack(fitter._targets)
        scale = torch.ones(2, 25)
        scale[0, I["right_wrist"]] = scale[1, I["left_knee"]] = 0.25
        expected = 2 * terms.keypoint_loss(projected, target, fitter._box_sizes, 512.0, 100.0, scale)
    assert scaled < plain and torch.isclose(scaled, expected)
