"""``contactlab fit`` on the real FlickrCI3D sample (../shared), and the fit's command-line edges.

Floors are loose (benchmarks/bench_real.py prints the real figures); the
sample test fits one image whose person 5 is in two pairs.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from contactlab.annotate.signature import Correspondence, PairAnnotation
from contactlab.cli import main
from contactlab.io.store import Project

SAMPLE = "fixtures/flickrci3d-signatures-sample"


@pytest.fixture(scope="module")
def sample_project(shared_dir, tmp_path_factory):
    sample = shared_dir / SAMPLE
    folder = tmp_path_factory.mktemp("real") / "proj"
    assert main(["import", str(folder), str(sample / "interaction_contact_signature.json"), "--format", "flickrci3d"]) == 0
    assert main(["import", str(folder), str(sample / "keypoints"), "--format", "openpose"]) == 0
    assert main(["fit", str(folder), "--item", "girls_250416", "--workers", "1"]) == 0
    return folder


def test_one_body_per_person_across_the_pairs_of_an_image(sample_project):
    with Project.open(sample_project) as project:
        item = project.item_by_name("girls_250416")
        fits = {tuple(sorted(int(k) for k in f.params)): f for f in
                (project.current_fit(p.id) for p in project.pairs(item.id))}
    assert set(fits) == {(5, 6), (2, 3), (5, 7)}
    assert fits[(5, 6)].params["5"] == fits[(5, 7)].params["5"]  # person 5: one body in both pairs


def test_real_image_meets_loose_floors(sample_project, anny):
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.body.posing import posed_vertices, stored_params
    from contactlab.fit import metrics

    scheme = load_region_scheme("anny")
    regions = [scheme.region_vertices(r) for r in range(75)]
    distances, deepest, reprojection = [], [], []
    with Project.open(sample_project) as project:
        item = project.item_by_name("girls_250416")
        persons = {p.idx: p for p in project.persons(item.id)}
        for pair in project.pairs(item.id):
            ann, fit = pair.annotation, project.current_fit(pair.id)
            vertices = posed_vertices(anny, stored_params(fit.params, (ann.person_a, ann.person_b), anny))
            pairs = np.asarray(ann.region_pairs())
            distances += list(metrics.region_distances(vertices[0], vertices[1], pairs, regions))
            depths = metrics.outside_contact(metrics.penetration_depths(vertices, anny.faces), pairs, scheme.vertex_region)
            deepest.append(depths.max())
            for p, pid in enumerate((ann.person_a, ann.person_b)):
                box = persons[pid].box
                reprojection.append(fit.metrics["reprojection_px"][p] / (box[3] - box[1]))
    assert (np.asarray(distances) < 0.05).mean() >= 0.85, distances
    assert max(deepest) < 0.02, deepest
    assert np.mean(reprojection) < 0.06, reprojection


def _tiny_project(folder, keypoints_b):
    kp = np.zeros((25, 3))
    kp[:, :2] = np.random.default_rng(0).uniform(100, 300, (25, 2))
    kp[:, 2] = 0.9
    project = Project.create(folder)
    item = project.add_item("img", width=400, height=400)
    project.add_person(item, keypoints=kp.tolist(), layout="body25", idx=0)
    project.add_person(item, keypoints=keypoints_b, layout="body25", idx=1)
    pair = project.add_pair(item, PairAnnotation(0, 1, correspondences=(Correspondence(3, 4),)))
    project.close()
    return pair


def test_pair_whose_person_has_no_keypoints_is_skipped_by_name(tmp_path, capsys):
    folder = tmp_path / "p"
    _tiny_project(folder, None)
    assert main(["fit", str(folder), "--workers", "1"]) == 0
    captured = capsys.readouterr()
    assert "img_0: skipped, person 1 has no keypoints" in captured.err
    assert "stored 0 fits" in captured.out


def test_fit_hint_is_stored_with_the_pair_and_used_by_later_fits(tmp_path, capsys, anny):
    from contactlab.fit.jobs import image_jobs, job_problem, pair_job

    folder = tmp_path / "p"
    kp = np.zeros((25, 3))
    kp[:, :2], kp[:, 2] = 200.0, 0.9
    pair_id = _tiny_project(folder, kp.tolist())
    assert main(["fit-hint", str(folder), "img_0", "--flip", "1", "--front", "1"]) == 0
    with Project.open(folder) as project:
        pair = project.pair(pair_id)
        assert pair.extra["fit_hint"] == {"flip": [1], "front": 1}
        job = pair_job(project, project.item(pair.item_id), pair)
        image = image_jobs(project, project.items())[0]
    assert job.flip_facing == (1,) and job.depth_order == ((1, 0),)
    assert image.flip_facing == (1,) and image.depth_order == ((1, 0),)
    problem = job_problem(image, anny)
    assert problem.flip_facing == (1,) and problem.depth_order == ((1, 0),)
    assert main(["fit-hint", str(folder), "img_0", "--flip", "7"]) == 1
    assert "person 7 is not in pair img_0" in capsys.readouterr().err
    assert main(["fit-hint", str(folder), "img_0", "--clear"]) == 0
    with Project.open(folder) as project:
        assert "fit_hint" not in project.pair(pair_id).extra
    assert main(["fit-hint", str(folder), "nope_3", "--front", "0"]) == 1
