"""Teams: migrate between back ends, annotators by name, assignment, double annotation, agreement, adjudication."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contactlab.annotate.agreement import (
    SurfaceDistances, cohen_kappa, level_maps, match_facets, pair_agreement,
)
from contactlab.annotate.signature import Correspondence, PairAnnotation
from contactlab.cli import main
from contactlab.errors import ContactLabError
from contactlab.io.store import Project, team
from contactlab.io.store.copying import copy_project, table_rows


def _fill(project: Project, items: int = 6) -> list[int]:
    """A small project with everything a copy must keep: persons, pairs, fits, reviews, history."""
    from contactlab.body.params import BodyParams
    import torch

    params = BodyParams("anny", "1", torch.zeros(1, 3), torch.ones(1, 3), torch.zeros(1, 4, 3), torch.full((1, 6), 0.5))
    pairs = []
    for k in range(items):
        item = project.add_item(f"img{k}", f"images/img{k}.png", 640, 480, extra={"licence": "CC BY 2.0"})
        project.add_person(item, box=[0, 0, 10, 10], keypoints=[[1.0, 2.0, 0.9]] * 25, layout="body25")
        project.add_person(item, box=[5, 5, 20, 20])
        pair = project.add_pair(item, PairAnnotation(0, 1, contact_class=2, description=f"A hugs B {k}"))
        project.add_correspondence(pair, Correspondence(3, 4, 10 + k, 20, 1, 2))
        project.add_correspondence(pair, Correspondence(5, 6))
        pairs.append(pair)
    fit = project.add_fit(pairs[0], {0: params, 1: params}, {"pcc": 0.5})
    project.set_fit_accepted(fit)
    project.add_fit(pairs[1], {0: params, 1: params}, kind="reference")
    project.review(pairs[0], "needs_changes", "left hand", reviewer="rev")
    project.set_item_status(project.pair(pairs[0]).item_id, "annotated")
    done, _ = project.undo_stack(pairs[2])
    project.revert(done[-1])
    return pairs


def test_migrate_sqlite_to_postgresql_and_back_is_lossless(tmp_path, pg_server, capsys):
    first, url, back = tmp_path / "first", pg_server.create_database(), tmp_path / "back"
    with Project.create(first, actor="alice") as project:
        pairs = _fill(project)
        team.assign(project, ["alice", "bob"], overlap=0.5, seed=1)
        double = team.double_annotated(project)[0]
        team.update_for(project, double.pair.id, lambda a: a.with_correspondence(Correspondence(9, 9)),
                        annotator=double.second)
    assert main(["migrate", str(first), url]) == 0
    assert main(["migrate", url, str(back)]) == 0
    assert "copied" in capsys.readouterr().out
    with Project.open(first) as a, Project.open(url) as b, Project.open(back) as c:
        rows_a, rows_b, rows_c = table_rows(a), table_rows(b), table_rows(c)
        assert rows_a == rows_b == rows_c
        assert len(rows_a["history"]) > 30 and len(rows_a["pair_versions"]) >= 1 and rows_a["fits"]
        assert c.image_path(c.items()[0]) == a.image_path(a.items()[0])
        # history ids are kept: undo in the copy acts on the same edit
        done, _ = b.undo_stack(pairs[3])
        b.revert(done[-1])
        assert len(b.annotation(pairs[3]).correspondences) == 1
        # new rows continue after the copied ids
        new_item = b.add_item("new")
        assert new_item == max(i.id for i in a.items()) + 1
    assert main(["migrate", str(first), str(back)]) == 1  # never into an existing project


def test_migrate_into_another_programs_database_writes_nothing(tmp_path, pg_server):
    import psycopg

    url = pg_server.create_database()
    with psycopg.connect(url, autocommit=True) as connection:
        connection.execute("CREATE TABLE items (id int)")
    with Project.create(tmp_path / "p") as project:
        _fill(project, items=3)
    assert main(["migrate", str(tmp_path / "p"), url]) == 1
    with psycopg.connect(url) as connection:
        tables = [r[0] for r in connection.execute("SELECT tablename FROM pg_tables WHERE schemaname = 'public'")]
    assert tables == ["items"]


def test_every_edit_is_attributed(store_location, tmp_path, monkeypatch):
    (tmp_path / "imgs").mkdir()
    from PIL import Image

    Image.new("RGB", (8, 6)).save(tmp_path / "imgs" / "a.png")
    assert main(["import", store_location, str(tmp_path / "imgs"), "--format", "images", "--user", "carol"]) == 0
    monkeypatch.setenv("CONTACTLAB_USER", "dave")
    assert main(["assign", store_location, "--annotators", "carol,dave", "--overlap", "0"]) == 0
    with Project.open(store_location) as project:
        actors = [(e.action, e.actor) for e in project.history()]
        assert actors == [("import", "carol"), ("assign", "dave")]
        assert project.actor == "dave"
    with pytest.raises(SystemExit):
        main(["status", store_location, "--user", "x"])  # status edits nothing: no --user


def test_assign_splits_items_with_overlap(store_location):
    with Project.create(store_location, actor="lead") as project:
        pairs = _fill(project, items=20)
        counts = team.assign(project, ["a", "b", "c"], overlap=0.3, seed=7)
        assert counts["items"] == 20 and counts["double"] == 6
        roles = team.assignments(project)
        assert len(roles) == 20
        assert sum("second" in r.values() for r in roles.values()) == 6
        assert all(list(r.values()).count("primary") == 1 for r in roles.values())
        partners = {tuple(sorted(r)) for r in roles.values() if len(r) == 2}
        assert partners == {("a", "b"), ("a", "c"), ("b", "c")}
        assert sum(counts[n] for n in "abc") == 26
        assert {i.id for i in team.my_items(project, "a")} == {i for i, r in roles.items() if "a" in r}
        # a second assign leaves assigned items alone; the same seed gives the same split
        assert team.assign(project, ["d"], overlap=0)["items"] == 0
        assert len(team.double_annotated(project)) == 6
    with pytest.raises(ContactLabError, match="at least two"):
        with Project.open(store_location) as project:
            team.assign(project, ["solo"], overlap=0.5)
    assert pairs


def test_second_annotator_edits_their_own_version_and_adjudication(store_location):
    with Project.create(store_location, actor="lead") as project:
        _fill(project, items=3)
        team.assign(project, ["ann", "ben"], overlap=1.0, seed=0)
        double = team.double_annotated(project)[0]
        pair_id, first, second = double.pair.id, double.first, double.second
        assert double.second_annotation.correspondences == double.first_annotation.correspondences
        team.update_for(project, pair_id, lambda a: a.with_correspondence(Correspondence(40, 41)), annotator=second)
        team.update_for(project, pair_id, lambda a: a.replace(contact_class=1), annotator=first)
        assert len(project.annotation(pair_id).correspondences) == 2  # the pair is the first annotator's
        mine = team.annotation_for(project, pair_id, second)
        assert Correspondence(40, 41) in mine.correspondences and mine.contact_class == 2
        entry = project.history(entity="version")[-1]
        assert entry.actor == "lead" and entry.action == "version.update"
        done, _ = team.undo_stack_for(project, pair_id, second)
        assert [e.action for e in done] == ["version.add", "version.update"]
        assert team.undo_stack_for(project, pair_id, first)[0][-1].action == "pair.update"
        project.revert(entry)  # version edits undo like any other
        assert Correspondence(40, 41) not in team.annotation_for(project, pair_id, second).correspondences
        project.apply(entry)
        team.adjudicate(project, pair_id, "merge")
        merged = project.annotation(pair_id)
        assert Correspondence(40, 41) in merged.correspondences and merged.contact_class == 1
        assert project.pair(pair_id).review_status == "accepted"
        team.adjudicate(project, pair_id, "second")
        assert project.annotation(pair_id).contact_class == 2
        team.adjudicate(project, pair_id, "send-back", "talk to each other")
        assert project.reviews(pair_id)[-1].comment == "talk to each other"
        assert project.pair(pair_id).review_status == "needs_changes"
        with pytest.raises(ContactLabError, match="not double-annotated"):
            team.adjudicate(project, 9999, "first")


def test_cohen_kappa_and_map_scores():
    # 10 pairs: a textbook table, observed 0.7, expected 0.5*0.6+0.5*0.4 = 0.5 -> kappa 0.4
    first = [1] * 5 + [0] * 5
    second = [1, 1, 1, 1, 0, 0, 0, 0, 1, 1]
    assert cohen_kappa(first, second) == pytest.approx(0.4)
    assert cohen_kappa([2, 2], [2, 2]) == 1.0
    a = PairAnnotation(0, 1, correspondences=(Correspondence(0, 1), Correspondence(2, 3)))
    b = PairAnnotation(0, 1, correspondences=(Correspondence(0, 1), Correspondence(4, 5)))
    scores = pair_agreement(a, b)["regions"]
    assert scores["75"]["f1"] == pytest.approx(0.5) and scores["75"]["iou"] == pytest.approx(1 / 3)
    assert scores["9"]["f1"] >= scores["75"]["f1"]  # neighbouring regions merge at coarse levels
    assert pair_agreement(a, b.swapped())["regions"]["75"]["f1"] == pytest.approx(0.5)  # B's A and B exchanged
    maps = level_maps(a.contact_map())
    assert [maps[k].shape for k in ("75", "37", "17", "9")] == [(75, 75), (37, 37), (17, 17), (9, 9)]
    assert maps["37"].sum() >= 1


def test_facets_match_within_the_tolerance_on_the_surface():
    # a strip of unit-spaced triangles along x: face k's centre is near x = k / 2
    n = 40
    vertices = np.array([[x * 0.01, y * 0.01, 0.0] for x in range(n) for y in (0, 1)])
    faces = []
    for x in range(n - 1):
        v = 2 * x
        faces += [[v, v + 2, v + 1], [v + 1, v + 2, v + 3]]
    distances = SurfaceDistances(vertices, np.array(faces), tolerance=0.05)
    assert distances.distance(0, 1) < 0.01 and distances.distance(0, 70) == float("inf")
    first = np.array([[0, 10], [30, 40]])
    assert match_facets(first, np.array([[1, 11], [30, 75]]), distances) == 1
    assert match_facets(first, np.array([[2, 12], [31, 41]]), distances) == 2
    assert match_facets(first, np.array([[60, 10]]), distances) == 0


def test_agreement_command(store_location, tmp_path, capsys):
    with Project.create(store_location, actor="lead") as project:
        _fill(project, items=4)
        team.assign(project, ["ann", "ben"], overlap=1.0, seed=0)
        doubles = team.double_annotated(project)
        team.update_for(project, doubles[0].pair.id, lambda a: a.replace(contact_class=1), annotator=doubles[0].second)
    out = tmp_path / "agreement.json"
    assert main(["agreement", store_location, "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "overall" in text and "ann" in text and "ben" in text
    report = json.loads(out.read_text())
    overall = report["overall"]
    assert overall["pairs"] == 4
    assert overall["contact_class"]["agreement"] == pytest.approx(0.75)
    assert overall["regions"]["75"]["f1"] == 1.0 and overall["facets"]["f1"] == 1.0
    assert set(report["per_annotator"]) == {"ann", "ben"}
    assert report["per_pair"][0]["contact_class"] == [2, 1]


def test_a_watcher_sees_edits_by_others(store_location):
    import threading
    import time

    from contactlab.io.store.watch import ChangeWatcher, touched

    with Project.create(store_location, actor="ann") as mine:
        pairs = _fill(mine, items=3)
        watcher = ChangeWatcher(mine)
        mine.set_comment(pairs[0], "my own edit")
        assert watcher.poll() == []  # own edits are not news
        with Project.open(store_location, actor="ben") as theirs:
            def edit() -> None:
                time.sleep(0.3)
                theirs.add_correspondence(pairs[1], Correspondence(7, 8))

            thread = threading.Thread(target=edit)
            start = time.monotonic()
            thread.start()
            seen = []
            while not seen and time.monotonic() - start < 10:
                seen = watcher.wait(2.0)
            thread.join()
        assert [(e.actor, e.action) for e in seen] == [("ben", "pair.add_correspondence")]
        items, changed = touched(mine, seen)
        assert changed == {pairs[1]} and items == {mine.pair(pairs[1]).item_id}
        watcher.close()


def test_a_watcher_sees_a_history_row_that_commits_after_a_newer_one(pg_server):
    """Edits of different pairs commit side by side on PostgreSQL: a lower history id may appear later."""
    from contactlab.io.store.postgres import connect
    from contactlab.io.store.watch import ChangeWatcher

    url = pg_server.create_database()
    with Project.create(url, actor="ann") as mine:
        pairs = _fill(mine, items=3)
        watcher = ChangeWatcher(mine)
        slow = connect(url)  # a transaction that wrote its history row and has not committed yet
        slow.execute("BEGIN")
        slow.execute("INSERT INTO history (time, actor, action, entity, entity_id, before, after, ref)"
                     " VALUES (0, 'ben', 'pair.update', 'pair', %s, 'null', 'null', NULL)", (pairs[0],))
        with Project.open(url, actor="cat") as theirs:
            theirs.set_comment(pairs[1], "quick")
        assert [e.actor for e in watcher.poll()] == ["cat"]
        slow.execute("COMMIT")
        assert [(e.actor, e.entity_id) for e in watcher.poll()] == [("ben", pairs[0])]
        assert watcher.poll() == []
        slow.close()
        watcher.close()
