"""Where the real sample's reprojection error sits, per keypoint: the issue-10 keypoint diagnosis.

    python benchmarks/bench_keypoints.py [--keypoints openpose,vitpose]

Fits the FlickrCI3D sample from keypoints only as ``bench_real.py`` does,
then prints for each BODY_25 keypoint over the persons with it confident
(>= 0.5): the mean distance (% of the person's box height) and the median
residual (model minus detection) along the fitted body's mid-hip-to-neck
axis ("up") and away from its midline ("out"), without girls_250416_1 (cut
by the frame); then detection / model length ratios of the limbs and torso.
A consistent sign (a median far from 0, a ratio far from 1) is a mapping
bias; a large mean with a small median is scatter. Needs ../shared/fixtures.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

from bench_real import CONFIDENT, SAMPLE, fit_and_evaluate, fitted_pairs, imported_project, print_rows

from contactlab.body.keypoints import BODY25

INDEX = {name: i for i, name in enumerate(BODY25)}
SEGMENTS = [("shoulder", "elbow"), ("elbow", "wrist"), ("hip", "knee"), ("knee", "ankle"), ("shoulder", "hip")]
CUT_BY_FRAME = "girls_250416_1"


def fitted_keypoints(project_dir: Path, model) -> list[dict]:
    """Per person of every fitted pair: name, (25, 3) detections, (25, 2) projected model keypoints, box height."""
    people = []
    for item, persons, camera, pair, _fit, ids, vertices in fitted_pairs(project_dir, model):
        for p, pid in enumerate(ids):
            person = persons[pid]
            with torch.no_grad():
                projected = camera.project(model.keypoints(vertices[p:p + 1], "body25"))[0].numpy()
            people.append({"name": f"{item.name}_{pair.ord}", "detected": np.asarray(person.keypoints, float),
                           "model": projected, "height": person.box[3] - person.box[1]})
    return people


def _axes(model_points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit image vectors of the fitted body: up (mid-hip to neck) and its left (orthogonal to up)."""
    up = model_points[INDEX["neck"]] - model_points[INDEX["mid_hip"]]
    up = up / np.linalg.norm(up)
    left = sum(model_points[INDEX[f"left_{j}"]] - model_points[INDEX[f"right_{j}"]] for j in ("hip", "shoulder"))
    left = left - up * (left @ up)
    return up, left / max(np.linalg.norm(left), 1e-9)


def joint_table(people: list[dict]) -> None:
    print(f"{'keypoint':16s} {'n':>3s} {'mean %':>7s} {'up %':>6s} {'out %':>6s}  (medians without {CUT_BY_FRAME})")
    for name, k in INDEX.items():
        side = -1.0 if name.startswith("right") else 1.0
        dist, up_out = [], []
        for person in people:
            if person["detected"][k, 2] < CONFIDENT:
                continue
            residual = 100 * (person["model"][k] - person["detected"][k, :2]) / person["height"]
            dist.append(np.linalg.norm(residual))
            if CUT_BY_FRAME not in person["name"]:
                up, left = _axes(person["model"])
                up_out.append((residual @ up, side * (residual @ left)))
        if dist:
            med = np.median(up_out, axis=0) if up_out else (np.nan, np.nan)
            print(f"{name:16s} {len(dist):3d} {np.mean(dist):7.2f} {med[0]:6.2f} {med[1]:6.2f}")


def segment_table(people: list[dict]) -> None:
    for a, b in SEGMENTS:
        ratios = []
        for person in people:
            if CUT_BY_FRAME in person["name"]:
                continue
            det, fit = person["detected"], person["model"]
            for side in ("left", "right"):
                i, j = INDEX[f"{side}_{a}"], INDEX[f"{side}_{b}"]
                length = np.linalg.norm(det[i, :2] - det[j, :2])
                if det[i, 2] >= CONFIDENT and det[j, 2] >= CONFIDENT and length > 0.05 * person["height"]:
                    ratios.append(length / np.linalg.norm(fit[i] - fit[j]))
        if ratios:
            print(f"{a}-{b}: detection / model length median {np.median(ratios):.3f}, "
                  f"{int((np.asarray(ratios) > 1).sum())} of {len(ratios)} above 1")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--keypoints", default="openpose,vitpose")
    args = parser.parse_args()
    if not SAMPLE.is_dir():
        raise SystemExit(f"{SAMPLE} is not present")
    torch.set_num_threads(1)
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.body import load_body_model

    model, scheme = load_body_model("anny"), load_region_scheme("anny")
    for keypoints in (k for k in args.keypoints.split(",") if k):
        with tempfile.TemporaryDirectory() as tmp:
            project = imported_project(Path(tmp), keypoints)
            rows, wall = fit_and_evaluate(project, model, scheme)
            print_rows(f"{keypoints}: fit from keypoints only", rows, wall)
            people = fitted_keypoints(project, model)
        joint_table(people)
        segment_table(people)


if __name__ == "__main__":
    sys.exit(main())
