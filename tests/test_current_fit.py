"""One rule for a pair's current fit: every reader agrees (store, window, review, export, fit, evaluate).

The scenario of the workbench issue: an annotator keeps fit 1 in the app, then
``contactlab fit`` adds fit 2; fit 1 stays current everywhere.
"""

from __future__ import annotations

import json

import numpy as np

from contactlab.annotate.signature import Correspondence, PairAnnotation
from contactlab.cli import main
from contactlab.io.store import Project, current_fit


def _params(anny, shift: float) -> dict:
    data = anny.neutral_params(1).to_dict()
    data["transl"] = [[shift, 0.0, 3.0]]
    return data


def _project(folder, anny):
    project = Project.create(folder)
    item = project.add_item("two", width=640, height=480)
    keypoints = np.tile([320.0, 240.0, 0.9], (25, 1)).tolist()
    for idx in (0, 1):
        project.add_person(item, box=[0, 0, 100, 200], keypoints=keypoints, layout="body25", idx=idx)
    pair = project.add_pair(item, PairAnnotation(0, 1, correspondences=(Correspondence(1, 2),)))
    kept = project.add_fit(pair, {0: _params(anny, -0.3), 1: _params(anny, 0.3)}, accepted=True)
    newer = project.add_fit(pair, {0: _params(anny, -0.5), 1: _params(anny, 0.5)})
    project.add_fit(pair, {0: _params(anny, 0.0), 1: _params(anny, 0.1)}, kind="reference")
    return project, item, pair, kept, newer


def test_rule_order():
    class F:
        def __init__(self, id_, kind="fit", accepted=False, frame=None):
            self.id, self.kind, self.accepted = id_, kind, accepted
            self.metrics = {} if frame is None else {"frame": frame}

    assert current_fit([]) is None
    assert current_fit([F(1, "reference")]) is None
    assert current_fit([F(1), F(2)]).id == 2
    assert current_fit([F(1, accepted=True), F(2), F(3, "reference")]).id == 1
    # a video's frames: the same rule among the fits of that frame only
    frames = [F(1), F(2, frame=4, accepted=True), F(3, frame=4), F(4, frame=5)]
    assert current_fit(frames).id == 1 and current_fit(frames, 4).id == 2 and current_fit(frames, 5).id == 4
    assert current_fit(frames, 6) is None


def test_every_reader_agrees(tmp_path, anny):
    from contactlab.workbench.session import shown_fit
    from contactlab.fit.jobs import pair_job

    folder = tmp_path / "proj"
    project, item, pair, kept, newer = _project(folder, anny)
    try:
        assert project.current_fit(pair).id == kept
        assert shown_fit(project, pair).id == kept
        job = pair_job(project, project.item(item), project.pair(pair))
        assert job.init_params[0]["transl"] == [[-0.3, 0.0, 3.0]]
        assert project.reference_fit(pair).kind == "reference"
    finally:
        project.close()

    out = tmp_path / "out"
    assert main(["export", str(folder), str(out), "--format", "fits,summary"]) == 0
    rows = [json.loads(line) for line in (out / "fits" / "fits.jsonl").read_text().splitlines()]
    assert [row["fit_id"] for row in rows] == [kept]
    assert f",{kept}," in (out / "summary.csv").read_text()

    report = tmp_path / "metrics.json"
    assert main(["evaluate", str(folder), "--json", str(report)]) == 0
    assert json.loads(report.read_text())["per_pair"]["two_0"]["fit_id"] == kept


def test_without_a_kept_fit_the_newest_is_current(tmp_path, anny):
    project, item, pair, kept, newer = _project(tmp_path / "proj", anny)
    try:
        project.set_fit_accepted(kept, False)
        assert project.current_fit(pair).id == newer
    finally:
        project.close()
