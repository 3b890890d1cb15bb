"""The window's team side without Qt, on both back ends: who edits, edits by others redrawn, "my items",
agreement and adjudication of a double-annotated pair, and the window's jobs on a server project."""

from __future__ import annotations

import time

import pytest

from contactlab.annotate.signature import Correspondence, PairAnnotation
from contactlab.errors import ContactLabError
from contactlab.io.store import Project, team
from contactlab.workbench.commands import Workbench


def _team_project(location: str, items: int = 4) -> list[int]:
    """Items of two persons and one pair each, split between ann and ben, every item double-annotated."""
    with Project.create(location, actor="lead") as project:
        pairs = []
        for k in range(items):
            item = project.add_item(f"img{k}", None, 640, 480)
            project.add_person(item, box=[0, 0, 10, 10])
            project.add_person(item, box=[20, 0, 30, 10])
            pairs.append(project.add_pair(item, PairAnnotation(0, 1, contact_class=2,
                                                               correspondences=(Correspondence(3, 4),))))
        team.assign(project, ["ann", "ben"], overlap=1.0, seed=0)
    return pairs


def _roles(project: Project, pair_id: int) -> tuple[str, str]:
    double = team.double_annotated(project, pair_id)[0]
    return double.first, double.second


def _poll_until(session, wanted, timeout_s: float = 10.0):
    """Poll the session for edits by others until ``wanted()`` holds (the server's notification is asynchronous)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        session.poll_changes()
        if wanted():
            return True
        time.sleep(0.05)
    return False


def test_the_window_edits_as_its_user_and_a_second_annotator_edits_their_version(store_location):
    pairs = _team_project(store_location)
    with Project.open(store_location, actor="lead") as lead:
        first, second = _roles(lead, pairs[0])
    with Project.open(store_location, actor="nobody") as project:
        bench = Workbench.create(project)
        s, editor = bench.session, bench.editor
        s.set_user(second)
        s.open_item(project.pair(pairs[0]).item_id, pairs[0])
        editor.add_correspondence(Correspondence(10, 11))
        editor.set_contact_class(1)
        assert project.history()[-1].actor == second and project.history()[-1].entity == "version"
        assert Correspondence(10, 11) not in project.annotation(pairs[0]).correspondences  # the pair is the first's
        assert team.annotation_for(project, pairs[0], second).contact_class == 1
        assert s.history.undo_text(pairs[0]) == "class: uncertain"
        assert editor.undo() and team.annotation_for(project, pairs[0], second).contact_class == 2
        s.set_user(first)  # the primary annotator edits the pair itself
        assert editor.annotation.correspondences == (Correspondence(3, 4),)
        assert s.history.undo_text(pairs[0]) is None  # the second's steps are not the first's to undo
        editor.add_correspondence(Correspondence(20, 21))
        assert Correspondence(20, 21) in project.annotation(pairs[0]).correspondences
        assert project.history()[-1].actor == first and project.history()[-1].entity == "pair"
        with pytest.raises(ContactLabError, match="empty"):
            s.set_user("  ")


def test_the_session_redraws_edits_by_others_and_two_people_compose(store_location):
    pairs = _team_project(store_location, items=2)
    with Project.open(store_location, actor="lead") as mine, Project.open(store_location, actor="lead") as theirs:
        first, _ = _roles(mine, pairs[0])
        bench = Workbench.create(mine)
        s, editor = bench.session, bench.editor
        s.set_user(first)
        s.item_scope = "all items"
        s.open_item(mine.pair(pairs[0]).item_id, pairs[0])
        redrawn, listed, refreshed, told = [], [], [], []
        editor.changed.connect(lambda: redrawn.append(editor.annotation))
        s.items_changed.connect(lambda: listed.append(1))
        s.item_refreshed.connect(refreshed.append)
        s.changed_elsewhere.connect(lambda items, pairs_: told.append(pairs_))
        assert s.poll_changes() == (set(), set())  # the first poll starts watching
        theirs.actor = first  # the same annotator in a second window
        editor.add_correspondence(Correspondence(5, 6))  # this window's own edit is not news
        theirs.add_correspondence(pairs[0], Correspondence(7, 8))
        assert _poll_until(s, lambda: bool(redrawn))
        assert editor.annotation.correspondences == (Correspondence(3, 4), Correspondence(5, 6), Correspondence(7, 8))
        assert listed and told[-1] == {pairs[0]} and refreshed == [mine.pair(pairs[0]).item_id]
        # another item's status: the list refreshes, the open pair is left alone
        before = len(redrawn)
        theirs.set_item_status(theirs.pair(pairs[1]).item_id, "annotated")
        assert _poll_until(s, lambda: any(i.status == "annotated" for i in s.listed_items()) and len(listed) > 1)
        assert len(redrawn) == before
        # a person added elsewhere to the open item: its persons are read again
        theirs.add_person(mine.pair(pairs[0]).item_id, box=[40, 0, 50, 10])
        assert _poll_until(s, lambda: len(s.item.persons) == 3)
        if s.watcher is not None:
            s.watcher.close()


def test_my_items_by_default_all_on_request_and_for_reviewers(store_location):
    _team_project(store_location, items=6)
    with Project.open(store_location, actor="ann") as project:
        project.set_item_status(project.items()[0].id, "annotated")
        with project._tx(write=True) as cur:  # ann keeps two items: the others go to ben alone
            cur.execute("DELETE FROM assignments WHERE annotator = 'ann' AND item_id NOT IN (?, ?)",
                        tuple(i.id for i in project.items()[:2]))
        s = Workbench.create(project).session
        mine = [i.id for i in s.listed_items()]
        assert mine == [i.id for i in project.items()[:2]]
        s.set_item_filter("annotated")
        assert [i.id for i in s.listed_items()] == mine[:1]
        s.set_item_filter("all")
        s.set_item_scope("all items")
        assert len(s.listed_items()) == 6
        s.set_item_scope("my items")
        s.set_user("rev")  # nothing assigned to the reviewer: every item
        assert len(s.listed_items()) == 6
        s.set_user("ann")
        bench = Workbench.create(project)
        bench.session.queue = lambda: []  # review mode walks its queue and lists every item
        assert len(bench.session.listed_items()) == 6
        with pytest.raises(ValueError):
            s.set_item_scope("theirs")


def test_agreement_and_adjudication_of_the_open_pair(store_location):
    pairs = _team_project(store_location, items=2)
    with Project.open(store_location, actor="rev") as project:
        first, second = _roles(project, pairs[0])
        team.update_for(project, pairs[0], lambda a: a.with_correspondence(Correspondence(40, 41)).replace(
            contact_class=1), annotator=second)
        bench = Workbench.create(project)
        s, adjudication = bench.session, bench.adjudication
        figures = []
        adjudication.agreement.connect(figures.append)
        s.open_item(project.pair(pairs[0]).item_id, pairs[0])
        assert adjudication.double is not None and adjudication.names == (first, second)
        got = figures[-1]
        assert got["contact_class"] == [2, 1] and got["regions"]["75"]["f1"] == pytest.approx(2 / 3)
        assert [(m.correspondence, m.who) for m in adjudication.marks()] == [
            (Correspondence(3, 4), "both"), (Correspondence(40, 41), "second")]
        assert not adjudication.decide("send-back", "")  # a comment is needed
        assert adjudication.decide("second")
        assert project.annotation(pairs[0]).contact_class == 1
        assert Correspondence(40, 41) in s.editor.annotation.correspondences  # the window shows the result
        assert project.pair(pairs[0]).review_status == "accepted"
        assert [e.action for e in project.history()[-2:]] == ["pair.save", "pair.review"]
        assert project.history()[-1].actor == "rev"
        assert adjudication.decide("send-back", "talk it over")
        assert project.pair(pairs[0]).review_status == "needs_changes"
        s.open_item(project.pair(pairs[1]).item_id, pairs[1])
        assert adjudication.double is not None and adjudication.decide("merge")
        with project._tx(write=True) as cur:
            cur.execute("DELETE FROM pair_versions WHERE pair_id = ?", (pairs[1],))
        adjudication.refresh()
        assert adjudication.double is None and not adjudication.decide("first")


def test_agreement_matches_facets_on_the_surface(tmp_path):
    """Facets a few millimetres apart match (the body model's surface distances, loaded off the caller's thread)."""
    location = str(tmp_path / "proj")
    pairs = _team_project(location, items=1)
    with Project.open(location, actor="rev") as project:
        first, second = _roles(project, pairs[0])
        project.save_annotation(pairs[0], project.annotation(pairs[0]).replace(
            correspondences=(Correspondence(3, 4, 100, 200),)))
        team.update_for(project, pairs[0], lambda a: a.replace(correspondences=(Correspondence(3, 4, 100, 200),)),
                        annotator=second)
        bench = Workbench.create(project)
        bench.session.open_item(project.pair(pairs[0]).item_id, pairs[0])
        facets = bench.adjudication.figures["facets"]
        assert facets == {"matched": 1, "first": 1, "second": 1, "f1": 1.0}


def test_the_window_jobs_take_a_server_project(store_location, tmp_path):
    """Import, export and relink from the window (workbench.jobs) on the project's location, folder or URL."""
    from PIL import Image

    from contactlab.workbench.jobs import run_export, run_import, run_relink

    Project.create(store_location).close()
    images = tmp_path / "imgs"
    images.mkdir()
    for name in ("a", "b"):
        Image.new("RGB", (8, 6)).save(images / f"{name}.png")
    with Project.open(store_location) as project:
        location = project.location
    seen = []
    stats, missing = run_import(location, images, "images", None, False, lambda *a: seen.append(a))
    assert stats["items"] == 2 and missing == [] and seen
    written = run_export(location, tmp_path / "out", ["summary"], "obj", lambda *a: None)
    from pathlib import Path

    assert written and all(Path(p).is_file() for p in written)
    moved = tmp_path / "moved"
    images.rename(moved)
    result = run_relink(location, moved)
    assert sorted(result.relinked) == ["a", "b"] and result.still_missing == []
