"""``contactlab fit`` and ``contactlab evaluate`` on a one-pair project."""

from __future__ import annotations

import json

import numpy as np

from contactlab.annotate.regions import load_region_scheme
from contactlab.annotate.signature import Correspondence, PairAnnotation
from contactlab.cli import main
from contactlab.io.store import Project
from fit_scene import make_scene


def _project(folder, anny):
    scheme = load_region_scheme("anny")
    regions = [scheme.region_vertices(r) for r in range(75)]
    scene = make_scene(anny, regions, scheme.vertex_region, seed=4)
    assert len(scene.region_pairs), "the test scene must have contact"
    project = Project.create(folder)
    item = project.add_item("scene_4", width=1280, height=960, extra={"camera": scene.camera.to_dict()})
    for idx in (0, 1):
        project.add_person(item, keypoints=scene.keypoints[idx].tolist(), layout="body25", idx=idx)
    faces = [(int(a), int(b)) for a, b in scene.facet_pairs]
    correspondences = [Correspondence(int(a), int(b)) for a, b in scene.region_pairs]
    correspondences += [Correspondence(int(scheme.face_region[fa]), int(scheme.face_region[fb]), face_a=fa, face_b=fb)
                        for fa, fb in faces]
    pair = project.add_pair(item, PairAnnotation(0, 1, correspondences=tuple(correspondences)))
    project.add_fit(pair, {0: scene.truth.select(0), 1: scene.truth.select(1)}, kind="reference")
    project.close()
    return pair


def test_fit_then_evaluate(tmp_path, anny, capsys):
    folder = tmp_path / "proj"
    pair = _project(folder, anny)
    assert main(["fit", str(folder), "--workers", "1"]) == 0
    project = Project.open(folder)
    fits = project.fits(pair, kind="fit")
    project.close()
    assert len(fits) == 1 and set(fits[0].params) == {"0", "1"}
    assert fits[0].metrics["iterations"] > 0
    out = tmp_path / "metrics.json"
    assert main(["evaluate", str(folder), "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["pairs"] == 1
    result = report["per_pair"]["scene_4_0"]
    assert {"pcc", "contact", "interpenetration", "mpjpe_mm", "pa_mpjpe_mm", "pair_pa_mpjpe_mm"} <= set(result)
    assert report["mean"]["pcc.0.1"] >= 50.0
    assert np.mean(result["pa_mpjpe_mm"]) < 150.0
    assert "mean of 1 pairs" in capsys.readouterr().out


def test_fit_unknown_item_is_a_clear_error(tmp_path, capsys):
    folder = tmp_path / "empty"
    Project.create(folder).close()
    assert main(["fit", str(folder), "--item", "nope"]) == 1
    assert "no item named 'nope'" in capsys.readouterr().err
