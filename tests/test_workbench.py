"""The workbench without Qt or VTK: navigation, edits with undo that survives a
restart, the live fit with the real body model, suggestions and review decisions.

Everything here drives :mod:`contactlab.workbench` the way the window does,
through its methods and events, with no window at all.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from fit_scene import short_config

from contactlab.annotate.signature import Correspondence
from contactlab.io.store import Project
from contactlab.workbench.session import Session
from tests.app_fixtures import build_project

CORR = Correspondence(10, 20, None, None, None, None)


@pytest.fixture
def project(tmp_path, anny):
    project = build_project(tmp_path / "project", anny, num_items=3)
    yield project
    project.close()


def test_the_workbench_imports_no_qt_and_no_vtk():
    code = ("import sys; import contactlab.workbench.session, contactlab.workbench.live, contactlab.workbench.review, "
            "contactlab.workbench.jobs; print(sorted(m for m in ('PySide6', 'vtk', 'vtkmodules', 'pyvista', 'torch') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_navigation_items_pairs_filter_and_submit(project):
    session = Session(project)
    opened, pairs = [], []
    session.item_opened.connect(opened.append)
    session.pair_opened.connect(pairs.append)
    first, second, third = [i.id for i in project.items()]
    session.open_item(first)
    assert session.item.item.id == first and session.pair_key == project.pairs(first)[0].id
    session.step_item(1)
    session.step_item(1)
    assert opened == [first, second, third]
    session.step_item(1)  # wraps
    assert session.item.item.id == first
    session.step_item(-1)
    assert session.item.item.id == third
    session.submit_and_next()
    assert project.item(third).status == "annotated" and session.item.item.id == first
    session.set_item_filter("annotated")
    assert [i.id for i in session.listed_items()] == [third]
    session.set_item_filter("all")
    # two clicks on persons' boxes make a new pair, which opens
    session.choose_person(2)
    session.choose_person(0)
    new_pair = session.pair_key
    assert len(project.pairs(first)) == 2 and (session.editor.annotation.person_a, session.editor.annotation.person_b) == (2, 0)
    session.step_pair(1)
    assert session.pair_key != new_pair
    session.step_pair(-1)
    assert session.pair_key == new_pair and pairs[-1] == new_pair


def test_edits_and_undo_survive_a_restart(project):
    folder = project.folder
    session = Session(project)
    session.open_item(project.items()[0].id)
    editor, pair = session.editor, session.pair_key
    changes = []
    editor.changed.connect(lambda: changes.append(editor.annotation))
    editor.pick("a", 5, 7, CORR.region_a)  # facet mode: face 5, vertex 7
    editor.pick("b", 6, 8, CORR.region_b)
    editor.set_contact_class(1)
    editor.swap()
    stored = project.annotation(pair)
    assert (stored.person_a, stored.person_b, stored.contact_class) == (1, 0, 1)
    assert stored.correspondences[0].region_a == CORR.region_b  # swapped sides
    assert changes[-1] == stored
    assert session.history.undo_text(pair) == "swap persons A and B"
    assert [e.action for e in project.history(pair)][-3:] == [
        "app: add correspondence 1", "app: class: uncertain", "app: swap persons A and B"]  # no "redo" labels
    project.close()

    reopened = Project.open(folder)
    try:
        again = Session(reopened)
        again.open_item(reopened.pair(pair).item_id, pair)
        assert again.history.undo_text(pair) == "swap persons A and B"
        assert again.editor.undo()
        assert (again.editor.annotation.person_a, again.editor.annotation.contact_class) == (0, 1)
        assert again.editor.undo()
        assert reopened.annotation(pair).contact_class == 2
        assert again.history.redo_text(pair) == "class: uncertain"
        assert again.history.step_texts(pair) == ("add correspondence 1", "class: uncertain")  # one read of both
        assert again.editor.redo()
        assert reopened.annotation(pair).contact_class == 1
        again.editor.set_description("A touches B")  # a new edit clears what could be redone
        assert again.history.redo_text(pair) is None
        assert again.editor.undo() and reopened.annotation(pair).description == ""
        assert again.editor.undo() and reopened.annotation(pair).contact_class == 2
        assert again.editor.undo() and reopened.annotation(pair).correspondences == ()
        assert not again.editor.undo()  # the import's pair creation is never undone from the app
        assert len(reopened.pairs()) == 3
    finally:
        reopened.close()


def test_undo_is_per_pair(project):
    session = Session(project)
    first, second = project.items()[0].id, project.items()[1].id
    session.open_item(first)
    session.editor.set_contact_class(0)
    session.open_item(second)
    assert session.history.undo_text(session.pair_key) is None
    assert not session.editor.undo()
    assert project.annotation(project.pairs(first)[0].id).contact_class == 0


def test_live_fit_keep_undo_redo_and_revert(scene_project, anny):
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.workbench.live import LiveFitting

    session = Session(scene_project)
    fitting = LiveFitting(session, config=short_config())
    statuses, shown = [], []
    fitting.status.connect(statuses.append)
    session.bodies_changed.connect(lambda _frame: shown.append(session.pair_vertices()))
    session.open_item(scene_project.items()[0].id)
    pair = session.pair_key
    assert not fitting.refit()  # the model has not loaded: the fit waits for it
    assert "starts when it has loaded" in statuses[-1]
    session.set_model(anny, load_region_scheme("anny"))
    assert fitting.running  # started once loaded
    finished = []
    fitting.finished.connect(finished.append)
    assert fitting.live_fit.wait(lambda: bool(finished))
    candidate = finished[0]
    assert candidate.iterations == 18 and session.editor.candidate is candidate
    assert fitting.updates >= 1 and fitting.curves[pair]
    np.testing.assert_allclose(session.pair_vertices()[0], candidate.vertices[0])
    assert "Keep or Revert" in fitting.text
    assert fitting.keep()
    (fit,) = scene_project.fits(pair, "fit")
    assert fit.accepted and session.editor.candidate is None and "stored fit" in fitting.text
    assert session.editor.undo()  # the kept fit goes; the proposal is back
    assert scene_project.fits(pair, "fit") == [] and session.editor.candidate is candidate
    assert "Keep or Revert" in fitting.text
    assert session.editor.redo()
    assert [f.id for f in scene_project.fits(pair, "fit")] == [fit.id] and session.editor.candidate is None
    assert "stored fit" in fitting.text
    assert session.editor.undo() and session.editor.revert_fit()
    assert session.editor.candidate is None and scene_project.fits(pair, "fit") == []
    assert session.editor.undo() and session.editor.candidate is candidate  # revert undone
    fitting.shutdown()


def test_live_restarts_on_edits_and_drops_stale_results(scene_project, anny):
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.workbench.live import LiveFitting

    session = Session(scene_project)
    session.set_model(anny, load_region_scheme("anny"))
    fitting = LiveFitting(session, config=short_config(40, 10))
    fitting.model_ready(anny)
    session.open_item(scene_project.items()[0].id)
    fitting.set_live(True)
    editor = session.editor
    editor.delete_correspondence(0)  # an edit while Live is on starts a fit
    first = fitting.live_fit.generation
    assert fitting.running
    editor.delete_correspondence(0)  # an edit during the fit restarts it
    assert fitting.live_fit.generation == first + 1
    finished = []
    fitting.finished.connect(finished.append)
    assert fitting.live_fit.wait(lambda: bool(finished))
    assert finished[0].generation == first + 1 and finished[0].correspondences == editor.annotation.correspondences
    dropped = fitting.live_fit.dropped
    fitting.live_fit.worker.post_outcome("finished", first, finished[0])  # a late result of the older fit
    fitting.poll()
    assert fitting.live_fit.dropped == dropped + 1 and len(finished) == 1
    fitting.shutdown()


def test_live_fit_fits_the_whole_image_as_the_command_line_does(scene_project, anny):
    """A person in two pairs of the image gets one body; the kept fits are the ones `contactlab fit` stores."""
    import torch

    from contactlab.annotate.regions import load_region_scheme
    from contactlab.annotate.signature import PairAnnotation
    from contactlab.fit.jobs import image_job, run_job
    from contactlab.workbench.live import LiveFitting

    item = scene_project.items()[0]
    a, b = scene_project.persons(item.id)[:2]
    keypoints = np.asarray(a.keypoints, dtype=float)
    keypoints[:, 0] -= 120  # a third person beside A
    c = scene_project.add_person(item.id, keypoints=keypoints.tolist(), layout=a.layout)
    second = scene_project.add_pair(item.id, PairAnnotation(b.idx, c.idx))
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the fit worker and `contactlab fit --workers 1`
    try:
        expected = {f["pair_id"]: f["params"] for f in run_job(image_job(scene_project, item), anny,
                                                               short_config())["fits"]}
    finally:
        torch.set_num_threads(threads)
    session = Session(scene_project)
    session.set_model(anny, load_region_scheme("anny"))
    fitting = LiveFitting(session, config=short_config())
    fitting.model_ready(anny)
    session.open_item(item.id)
    first = session.pair_key
    assert first != second and fitting.refit()
    finished = []
    fitting.finished.connect(finished.append)
    assert fitting.live_fit.wait(lambda: bool(finished))
    candidate = finished[0]
    assert [f["pair_id"] for f in candidate.other_fits] == [second]
    for pid, params in candidate.params_by_person().items():
        for field in ("transl", "body_pose", "global_orient", "shape"):
            np.testing.assert_allclose(params[field], expected[first][pid][field], atol=1e-5)
    assert fitting.keep()
    stored = {pair: scene_project.current_fit(pair).params for pair in (first, second)}
    assert stored[first][str(b.idx)] == stored[second][str(b.idx)]  # one body for B in both pairs
    np.testing.assert_allclose(stored[second][str(c.idx)]["transl"], expected[second][c.idx]["transl"], atol=1e-5)
    fitting.shutdown()


def test_a_warm_started_live_fit_posts_its_start_then_its_steps(scene_project, anny):
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.workbench.live import LiveFitting

    pair = scene_project.pairs(scene_project.items()[0].id)[0].id
    scene_project.add_fit(pair, scene_project.reference_fit(pair).params, kind="fit")  # the fit Live starts from
    session = Session(scene_project)
    session.set_model(anny, load_region_scheme("anny"))
    fitting = LiveFitting(session, config=short_config(), process=False)
    fitting.model_ready(anny)
    session.open_item(scene_project.items()[0].id)
    stored = np.stack(session.pair_vertices())
    posted, worker = [], fitting.live_fit.worker
    post = worker.post_progress
    worker.post_progress = lambda progress: (posted.append(progress), post(progress))
    finished = []
    fitting.finished.connect(finished.append)
    assert fitting.refit() and fitting.live_fit.wait(lambda: bool(finished))
    assert (posted[0].iteration, posted[0].stage) == (0, "start")
    np.testing.assert_allclose(posted[0].vertices, stored, atol=1e-5)  # the stored fit, before any step
    assert [p.iteration for p in posted[1:]] == sorted(p.iteration for p in posted[1:]) and posted[1].iteration >= 1
    fitting.shutdown()


def test_suggestions_accept_and_dismiss(scene_project, anny):
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.workbench.session import Suggestions

    session = Session(scene_project)
    session.set_model(anny, load_region_scheme("anny"))
    suggestions = Suggestions(session)
    session.open_item(scene_project.items()[0].id)
    editor = session.editor
    while editor.annotation.correspondences:
        editor.delete_correspondence(0)
    count = suggestions.suggest()
    assert count >= 2 and editor.pending["a"] is not None
    first, second = suggestions.suggestions[:2]
    suggestions.dismiss()
    suggestions.accept()
    assert scene_project.annotation(session.pair_key).correspondences == (second.correspondence,)
    assert first.correspondence not in editor.annotation.correspondences
    assert editor.undo() and editor.annotation.correspondences == ()


def test_review_decisions_and_views_kept_per_fit(scene_project, anny):
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.workbench.jobs import InlineRunner
    from contactlab.workbench.review import Review

    session = Session(scene_project)
    session.set_model(anny, load_region_scheme("anny"))
    computed = []

    class CountingRunner(InlineRunner):
        def run(self, work, done, failed):
            computed.append(1)
            super().run(work, done, failed)

    review = Review(session, CountingRunner(), reviewer="alice")
    ready, messages = [], []
    review.ready.connect(lambda: ready.append(session.pair_key))
    session.message.connect(lambda text, _ms: messages.append(text))
    review.set_active(True)
    session.open_item(scene_project.items()[0].id)
    pair, item = session.pair_key, session.item.item.id
    assert set(review.views) == {"before", "after"} and ready == [pair]
    assert review.views["before"].label == "start from keypoints"
    np.testing.assert_allclose(session.pair_vertices()[0], review.views["after"].vertices[0])
    review.set_view(which="before")
    np.testing.assert_allclose(session.pair_vertices()[0], review.views["before"].vertices[0])
    assert review.shown_depths() is not None and len(review.shown_errors()) > 20
    assert not review.decide("send_back", "")  # a comment is needed
    assert scene_project.reviews(pair) == []
    assert review.decide("send_back", "left hand floats")
    (stored,) = scene_project.reviews(pair)
    assert (stored.status, stored.comment, stored.reviewer) == ("needs_changes", "left hand floats", "alice")
    assert scene_project.item(item).status == "in_progress"
    assert len(computed) == 1  # the same item opened again: its views were kept, not computed anew
    assert review.decide("accept")
    assert scene_project.item(item).status == "reviewed"
    assert messages[-1] == "Nothing left to review"
    review.set_active(False)
    assert session.shown is None


def three_pair_project(folder, anny):
    """One image of three persons with three fitted pairs, and a second item with one fitted pair."""
    from contactlab.annotate.signature import PairAnnotation

    project = build_project(folder, anny, num_items=2)
    first, second = [i.id for i in project.items()]
    project.add_pair(first, PairAnnotation(0, 2))
    project.add_pair(first, PairAnnotation(1, 2))
    for pair in project.pairs():
        params = project.reference_fit(project.pairs(pair.item_id)[0].id).params
        project.add_fit(pair.id, params, {"note": "own fit"}, kind="fit")
    return project, first, second


def test_review_decides_pairs_and_every_reader_agrees(tmp_path, anny):
    import csv

    from contactlab.cli import main
    from contactlab.workbench.jobs import InlineRunner
    from contactlab.workbench.review import Review, items_to_review, project_review

    project, first, second = three_pair_project(tmp_path / "p", anny)
    session = Session(project)
    review = Review(session, InlineRunner(), reviewer="bob")
    messages = []
    session.message.connect(lambda text, _ms: messages.append(text))
    review.set_active(True)
    session.open_item(first)
    pairs = [p.id for p in project.pairs(first)]
    assert session.pair_key == pairs[0]
    assert review.decide("accept")
    assert project.item(first).status == "todo"  # two pairs still wait: the item is not reviewed
    assert session.item.item.id == first and session.pair_key == pairs[1]  # the item's next pair is offered
    assert review.decide("send_back", "B's hand floats")
    assert session.pair_key == pairs[2]
    assert project.item(first).status == "todo"
    assert [i.id for i in items_to_review(project)] == [first, second]
    assert review.decide("accept")
    assert project.item(first).status == "in_progress"  # one pair was sent back: the annotator's turn
    assert session.item.item.id == second  # nothing waits in the first item any more
    state = project_review(project)
    assert [state.pairs[p] for p in pairs] == ["accepted", "sent_back", "accepted"]
    assert state.items == {first: "sent_back", second: "waiting"}
    assert "Nothing left to review" not in messages

    # the three readers agree: the workbench, `contactlab status` and the summary export
    project.close()
    assert main(["export", str(tmp_path / "p"), str(tmp_path / "out"), "--format", "summary"]) == 0
    rows = list(csv.DictReader((tmp_path / "out" / "summary.csv").open()))
    assert [r["pair_review"] for r in rows] == ["accepted", "sent_back", "accepted", "waiting"]
    assert {r["item"]: r["item_review"] for r in rows} == {"scene_000.png": "sent_back", "scene_001.png": "waiting"}
    assert [r["review_status"] for r in rows] == ["accepted", "needs_changes", "accepted", "unreviewed"]
    assert rows[0]["fit_kept"] == "0"  # a command-line fit, not kept by the annotator
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["status", str(tmp_path / "p")]) == 0
    text = out.getvalue()
    assert "review (per pair): 1 waiting, 1 sent_back, 2 accepted, 0 rejected, 0 not_fitted" in text
    assert "review (items): 1 waiting, 1 sent_back, 0 reviewed, 0 rejected, 0 open" in text

    with Project.open(tmp_path / "p") as again:
        session = Session(again)
        review = Review(session, InlineRunner(), reviewer="bob")
        review.set_active(True)
        session.open_item(second)
        assert review.decide("accept")
        assert again.item(second).status == "reviewed"
        assert review.session.item.item.id == second
        state = project_review(again)
        assert state.items == {first: "sent_back", second: "reviewed"}
        # the sent-back pair waits again once the annotator fits it anew
        again.add_fit(pairs[1], again.fits(pairs[1], "fit")[0].params, {"note": "refit"}, kind="fit")
        assert project_review(again).items[first] == "waiting"


def test_keyboard_flow_first_item_to_last(tmp_path, anny):
    """Every step by its action name (what a key runs), from the first item to the last, then review."""
    from contactlab.annotate.signature import PairAnnotation
    from contactlab.workbench.commands import COMMANDS, Workbench

    project = build_project(tmp_path / "p", anny, num_items=3)
    items = [i.id for i in project.items()]
    project.add_pair(items[0], PairAnnotation(0, 2))
    for pair in project.pairs():
        project.add_fit(pair.id, project.reference_fit(project.pairs(pair.item_id)[0].id).params, kind="fit")
    bench = Workbench.create(project, reviewer="carol")
    session, editor = bench.session, bench.editor
    session.open_item(items[0])
    first_pairs = [p.id for p in project.pairs(items[0])]
    bench.run("class_1")
    editor.set_description("A holds B's arm")  # typed into the description box
    bench.run("next_pair")
    assert session.pair_key == first_pairs[1]
    bench.run("class_0")
    bench.run("swap")
    bench.run("previous_pair")
    assert session.pair_key == first_pairs[0]
    bench.run("next_pair")
    bench.run("undo")  # the swap of the second pair
    assert (project.annotation(first_pairs[1]).person_a, project.annotation(first_pairs[1]).contact_class) == (0, 0)
    bench.run("redo")
    assert project.annotation(first_pairs[1]).person_a == 2
    bench.run("submit_next")
    assert session.item.item.id == items[1] and project.item(items[0]).status == "annotated"
    bench.run("previous_item")
    assert session.item.item.id == items[0]
    bench.run("next_item")
    bench.run("class_2")
    bench.run("submit_next")
    bench.run("submit_next")
    assert [project.item(i).status for i in items] == ["annotated"] * 3
    assert (project.annotation(first_pairs[0]).contact_class, project.annotation(first_pairs[0]).description) == (
        1, "A holds B's arm")

    bench.run("review_mode")
    assert bench.review.active
    session.open_item(session.walk_items()[0].id)
    assert session.item.item.id == items[0]
    assert bench.run("review_accept")
    assert session.pair_key == first_pairs[1]  # the item's next pair
    assert not bench.run("review_send_back", "")  # needs a comment
    assert bench.run("review_send_back", "wrong person A")
    assert session.item.item.id == items[1] and project.item(items[0]).status == "in_progress"
    assert bench.run("review_accept") and bench.run("review_reject")
    assert [project.item(i).status for i in items] == ["in_progress", "reviewed", "rejected"]
    assert [i.id for i in session.walk_items()] == [i.id for i in project.items()]  # nothing waits: walk all
    assert set(COMMANDS) >= {"next_pair", "previous_pair", "submit_next", "review_accept"}
    project.close()


def test_review_measures_of_a_fit_stored_without_them_are_made_once_and_kept_with_the_project(
        scene_project, anny, monkeypatch):
    """A fit stored before measures were kept: measured when first reviewed, stored; a new window reads them."""
    import contactlab.fit.measures as measures_module
    import contactlab.workbench.review as review_module
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.workbench.jobs import InlineRunner

    scheme = load_region_scheme("anny")
    pair_id = scene_project.pairs()[0].id
    fit_id = scene_project.add_fit(pair_id, scene_project.reference_fit(pair_id).params, {}, kind="fit")
    assert scene_project.fit_measures([fit_id]) == {}
    first = Session(scene_project)
    first.set_model(anny, scheme)
    review = review_module.Review(first, InlineRunner())
    review.set_active(True)
    first.open_item(scene_project.items()[0].id)
    measured = review.views
    assert set(measured) == {"before", "after"} and measured["before"].label == "start from keypoints"
    assert set(scene_project.fit_measures([fit_id])) == {(fit_id, "fit"), (fit_id, "start")}

    def never(*_args, **_kwargs):
        raise AssertionError("measured again")

    monkeypatch.setattr(measures_module, "measure", never)
    monkeypatch.setattr(measures_module, "measure_start", never)
    again = Session(scene_project)  # a new launch: nothing in memory
    again.set_model(anny, scheme)
    kept = review_module.Review(again, InlineRunner())
    kept.set_active(True)
    again.open_item(scene_project.items()[0].id)
    for which in ("before", "after"):
        assert kept.views[which].label == measured[which].label
        np.testing.assert_array_equal(kept.views[which].depths, measured[which].depths)
        np.testing.assert_allclose(kept.views[which].vertices, measured[which].vertices, atol=1e-6)
        assert review_module.metric_rows(kept.views[which].metrics) == review_module.metric_rows(measured[which].metrics)
    sources = []
    kept.source.connect(sources.append)
    again.editor.delete_correspondence(0)  # another annotation: the stored measures are of another state
    kept.refresh()
    assert "measured again" in sources[-1]


def test_fit_hint_commands_reach_the_next_fit_and_undo(scene_project):
    """flip_b / front_a store the hint as `contactlab fit-hint` does; the next fit's job reads it; undo, redo."""
    from contactlab.fit.jobs import HINT_KEY, pair_job
    from contactlab.workbench.commands import Workbench

    bench = Workbench.create(scene_project)
    bench.session.open_item(scene_project.items()[0].id)
    pair_id, ann = bench.session.pair_key, bench.editor.annotation

    def job():
        pair = scene_project.pair(pair_id)
        return pair_job(scene_project, scene_project.item(pair.item_id), pair)

    assert job().flip_facing == () and job().depth_order == ()
    assert bench.run("flip_b") and bench.run("front_a")
    assert scene_project.pair(pair_id).extra[HINT_KEY] == {"flip": [ann.person_b], "front": ann.person_a}
    assert job().flip_facing == (1,) and job().depth_order == ((0, 1),)
    assert bench.session.history.undo_text(pair_id) == "fit hint: A in front"
    assert bench.run("undo")
    assert job().flip_facing == (1,) and job().depth_order == ()
    assert bench.run("redo") and job().depth_order == ((0, 1),)
    assert bench.run("front_a") and bench.run("flip_b")  # both off: no hint left
    assert HINT_KEY not in scene_project.pair(pair_id).extra


def test_a_photo_credit_names_author_licence_and_address():
    from contactlab.workbench.session import photo_credit

    entry = {"original_url": "http://www.flickr.com/photos/1/2/", "original_user_nickname": "gina pina",
             "original_license_url": "http://creativecommons.org/licenses/by-sa/2.0/"}
    assert photo_credit(entry) == "Photo: gina pina, CC BY-SA 2.0, http://www.flickr.com/photos/1/2/"
    assert photo_credit({"original_license_url": "http://creativecommons.org/licenses/by/2.0/"}) is None
