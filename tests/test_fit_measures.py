"""A fit's review measures: made with the fit (``contactlab fit``), kept with the project by fit id on both
back ends, read by the first review anywhere; older fits are measured when first reviewed."""

from __future__ import annotations

import numpy as np
import pytest

from contactlab.fit.measures import FitMeasures, measure_state
from contactlab.io.store import Project
from fit_scene import short_config


@pytest.fixture
def scene_at(store_location, scene, tmp_path, monkeypatch):
    """The synthetic handshake in a new project on each back end (a server project's images go to the cwd)."""
    from contactlab.synth.project import write_scene

    monkeypatch.chdir(tmp_path)
    project = Project.create(store_location)
    write_scene(project, scene)
    yield project
    project.close()


def _never(*_args, **_kwargs):
    raise AssertionError("measured again")


def test_measures_keep_metrics_depths_and_keypoints_through_json():
    depths = np.zeros((2, 6))
    depths[0, 2], depths[1, 5] = 0.0123456789, 0.002
    made = FitMeasures({"pcc": {0.05: 50.0}, "reprojection_px": [float("nan"), 2.5]}, depths,
                       [np.array([[1.0, 2.0]]), np.array([[3.0, 4.0]])], params={"0": {"x": [1]}})
    back = FitMeasures.from_json(made.to_json())
    assert back.metrics == {"pcc": {"0.05": 50.0}, "reprojection_px": [None, 2.5]}
    np.testing.assert_allclose(back.depths, depths, atol=1e-6)
    assert back.depths.shape == (2, 6) and back.params == {"0": {"x": [1]}}
    np.testing.assert_array_equal(back.projected[1], [[3.0, 4.0]])
    assert FitMeasures.from_json(dict(made.to_json(), version=0)) is None  # another version: measured again
    assert FitMeasures.from_json({"version": 1}) is None


def test_measures_are_kept_by_fit_id_replaced_copied_and_go_with_their_fit(scene_at, tmp_path):
    from contactlab.io.store.copying import copy_project

    project = scene_at
    pair_id = project.pairs()[0].id
    fit_id = project.add_fit(pair_id, project.reference_fit(pair_id).params, {}, kind="fit")
    project.store_fit_measures(fit_id, "fit", "state-1", {"version": 1, "a": 1})
    project.store_fit_measures(fit_id, "fit", "state-2", {"version": 1, "a": 2})  # replaces
    project.store_fit_measures(fit_id, "start", "state-2", {"version": 1, "b": 3})
    assert project.fit_measures([fit_id, 999]) == {(fit_id, "fit"): ("state-2", {"version": 1, "a": 2}),
                                                  (fit_id, "start"): ("state-2", {"version": 1, "b": 3})}
    history = len(project.history())
    project.store_fit_measures(999, "fit", "s", {})  # no such fit: nothing stored
    assert project.fit_measures([999]) == {} and len(project.history()) == history  # derived data: no history
    with Project.create(tmp_path / "copy") as copy:
        copy_project(project, copy)
        assert copy.fit_measures([fit_id]) == project.fit_measures([fit_id])
    entry = next(e for e in reversed(project.history(entity="fit", entity_id=fit_id)) if e.action == "fit.add")
    project.revert(entry)  # the fit undone: its measures go with it
    assert project.fit_measures([fit_id]) == {}


def test_a_project_of_schema_3_gets_the_measures_table(store_location):
    from contactlab.io.store import SCHEMA_VERSION
    from contactlab.io.store.schema import migrate
    from test_store import _database

    db = _database(store_location)
    migrate(db, store_location, initial_meta={"body_model": "anny", "created": "0"}, target=3)
    db.close()
    with Project.open(store_location) as project:
        assert project.schema_version == SCHEMA_VERSION == 4
        assert project.fit_measures([1]) == {}


def test_contactlab_fit_measures_each_fit_and_the_first_review_reads_them(scene_at, anny, monkeypatch):
    """run_job (the workers' and the Ray tasks' step) measures; store_result keeps the measures with the fit;
    review mode, in a new process with nothing cached, computes nothing and shows the same as a fresh measure."""
    import contactlab.fit.measures as measures_module
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.body.proxy import load_proxy
    from contactlab.cli.fit import store_result
    from contactlab.fit.jobs import image_job, pair_job, run_job
    from contactlab.workbench.review import metric_rows, review_fits

    project = scene_at
    item, pair = project.items()[0], project.pairs()[0]
    result = run_job(image_job(project, item), anny, short_config())
    (made,) = result["fits"]
    assert set(made["measures"]) == {"fit", "start"}  # the first fit: its start from the keypoints too
    assert store_result(project, result) == 1
    fit = project.current_fit(pair.id)
    reference = project.reference_fit(pair.id)
    job = pair_job(project, item, pair)
    stored = project.fit_measures([fit.id])
    assert {state for state, _ in stored.values()} == {measure_state(anny.name, job, reference.id)}

    scheme, proxy = load_region_scheme("anny"), load_proxy(anny)
    fresh, vertices = measures_module.measure(anny, scheme, proxy, job, fit.params, reference)
    fresh = FitMeasures.from_json(fresh.to_json())
    monkeypatch.setattr(measures_module, "measure", _never)
    monkeypatch.setattr(measures_module, "measure_start", _never)
    views = review_fits(project, anny, scheme, proxy, pair.id)
    assert views["after"].label == f"fit {fit.id}" and views["before"].label == "start from keypoints"
    assert metric_rows(views["after"].metrics) == metric_rows(fresh.metrics)
    assert views["after"].metrics["pair_pa_mpjpe_mm"] == pytest.approx(fresh.metrics["pair_pa_mpjpe_mm"])
    np.testing.assert_allclose(views["after"].depths, fresh.depths, atol=1e-6)
    np.testing.assert_allclose(views["after"].vertices, vertices.numpy(), atol=1e-6)
    for (projected, target), expected in zip(views["after"].keypoints, fresh.projected):
        np.testing.assert_allclose(projected, expected, atol=1e-3)
        assert target.shape[1] == 3


def test_a_read_only_project_reviews_without_storing(scene_at, anny, monkeypatch):
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.body.proxy import load_proxy
    from contactlab.workbench.review import review_fits

    project = scene_at
    pair_id = project.pairs()[0].id
    fit_id = project.add_fit(pair_id, project.reference_fit(pair_id).params, {}, kind="fit")
    monkeypatch.setattr(project, "read_only", True)
    views = review_fits(project, anny, load_region_scheme("anny"), load_proxy(anny), pair_id)
    assert views["after"].label == f"fit {fit_id}" and project.fit_measures([fit_id]) == {}


def test_pa_mpjpe_aligns_rotation_translation_and_scale_but_not_a_mirror_image():
    """The synthetic scenes' PA-MPJPE: a fit of the right pose at the wrong size, place and orientation
    scores 0; a left-right mirror image (which no rotation reaches) does not; the alignment is the best one."""
    from scipy.spatial.transform import Rotation

    from contactlab.fit import metrics

    rng = np.random.default_rng(3)
    truth = rng.normal(0.0, 0.3, (17, 3))
    moved = 0.6 * truth @ Rotation.from_rotvec([0.4, 2.5, -0.3]).as_matrix().T + [0.2, -1.0, 4.0]
    assert metrics.pa_mpjpe(moved, truth) == pytest.approx(0.0, abs=1e-6)
    mirrored = truth * [-1.0, 1.0, 1.0]
    assert metrics.pa_mpjpe(mirrored, truth) > 50.0
    noisy = moved + rng.normal(0.0, 0.02, moved.shape)
    per_joint = metrics.pa_mpjpe_per_joint(noisy, truth)
    assert per_joint.shape == (17,) and per_joint.mean() == pytest.approx(metrics.pa_mpjpe(noisy, truth))
    aligned = metrics.procrustes_align(noisy, truth)
    best = ((aligned - truth) ** 2).sum()
    centre = aligned.mean(0)
    for _ in range(20):  # no nearby similarity transform fits better (least squares)
        turn = Rotation.from_rotvec(rng.normal(0.0, 0.02, 3)).as_matrix()
        other = (aligned - centre) @ turn.T * rng.uniform(0.98, 1.02) + centre + rng.normal(0.0, 0.002, 3)
        assert ((other - truth) ** 2).sum() >= best - 1e-12
