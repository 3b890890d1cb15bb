"""The project store on both back ends (SQLite folder, PostgreSQL URL): edits, history and undo, schema migrations, reopening."""

from __future__ import annotations


import pytest

from contactlab.annotate.signature import Correspondence, PairAnnotation
from contactlab.errors import ContactLabError
from contactlab.io import store
from contactlab.io.store import Project
from contactlab.io.store.connection import Database, connect
from contactlab.io.store.postgres import PostgresDatabase, is_url
from contactlab.io.store.schema import migrate


@pytest.fixture
def project(store_location):
    with Project.create(store_location, actor="tester") as p:
        yield p


def _database(location: str) -> Database:
    """The bare database of a location (a new folder's file, or the URL's database)."""
    if is_url(location):
        return PostgresDatabase(location)
    from pathlib import Path

    Path(location).mkdir(parents=True, exist_ok=True)
    return Database(connect(Path(location) / store.DB_NAME))


def _pair(project: Project) -> int:
    item = project.add_item("img", "images/img.png", 640, 480)
    project.add_person(item, box=[0, 0, 10, 10])
    project.add_person(item, box=[5, 5, 20, 20])
    return project.add_pair(item, PairAnnotation(0, 1, description="person A hugs person B"))


def test_create_open_and_wal(tmp_path):
    Project.create(tmp_path / "p").close()
    with Project.open(tmp_path / "p") as p:
        assert p.body_model == "anny"
        assert p.schema_version == store.SCHEMA_VERSION
        assert p._run("PRAGMA journal_mode").fetchone()[0] == "wal"
    with pytest.raises(ContactLabError, match="already exists"):
        Project.create(tmp_path / "p")
    with pytest.raises(ContactLabError, match="not a ContactLab project"):
        Project.open(tmp_path / "nothing")


def test_create_and_open_on_a_server(pg_server):
    url = pg_server.create_database()
    Project.create(url, body_model="anny").close()
    with Project.open(url) as p:
        assert p.body_model == "anny" and p.is_server
        assert p.schema_version == store.SCHEMA_VERSION
    with pytest.raises(ContactLabError, match="already exists"):
        Project.create(url)
    with pytest.raises(ContactLabError, match="not a ContactLab project"):
        Project.open(pg_server.create_database())


def test_edits_persist_across_reopen(project, store_location):
    pair_id = _pair(project)
    project.add_correspondence(pair_id, Correspondence(3, 4, 10, 20, 1, 2))
    project.set_contact_class(pair_id, 1)
    project.close()
    with Project.open(store_location) as again:
        annotation = again.annotation(pair_id)
        assert annotation.contact_class == 1
        assert annotation.correspondences == (Correspondence(3, 4, 10, 20, 1, 2),)
        assert annotation.description == "person A hugs person B"


def test_history_rebuilds_undo_stack_after_restart(project, store_location):
    pair_id = _pair(project)
    project.add_correspondence(pair_id, Correspondence(1, 2))
    project.add_correspondence(pair_id, Correspondence(5, 6, 7, 8))
    project.close()
    with Project.open(store_location) as again:
        done, undone = again.undo_stack(pair_id)
        assert [e.action for e in done] == ["pair.add", "pair.add_correspondence", "pair.add_correspondence"]
        assert undone == []
        again.revert(done[-1])
        assert again.annotation(pair_id).correspondences == (Correspondence(1, 2),)
    with Project.open(store_location) as third:
        done, undone = third.undo_stack(pair_id)
        assert len(done) == 2 and len(undone) == 1
        third.apply(undone[-1])
        assert len(third.annotation(pair_id).correspondences) == 2
        assert third.history(pair_id)[-1].actor == "tester" or third.history(pair_id)[-1].action == "redo"


def test_revert_refuses_when_changed_since(project):
    pair_id = _pair(project)
    first = project.add_correspondence(pair_id, Correspondence(1, 2))
    project.add_correspondence(pair_id, Correspondence(3, 4))
    with pytest.raises(ContactLabError, match="changed since"):
        project.revert(first)


def test_undo_of_pair_creation_deletes_it(project):
    pair_id = _pair(project)
    done, _ = project.undo_stack(pair_id)
    project.revert(done[0])
    with pytest.raises(ContactLabError, match="no pair"):
        project.pair(pair_id)
    project.apply(done[0])
    assert project.pair(pair_id).annotation.person_b == 1


def test_invalid_edits_are_refused_and_leave_nothing(project):
    pair_id = _pair(project)
    before = len(project.history())
    with pytest.raises(ContactLabError, match="out of range"):
        project.add_correspondence(pair_id, Correspondence(1, 2, 99999, 3))
    with pytest.raises(ContactLabError, match="region id"):
        Correspondence(75, 1)
    with pytest.raises(ContactLabError, match="not 0, 1 or 2"):
        project.set_contact_class(pair_id, 3)
    with pytest.raises(ContactLabError, match="not one of"):
        project.review(pair_id, "great")
    assert len(project.history()) == before
    assert project.annotation(pair_id).correspondences == ()


def test_review_and_item_status(project):
    pair_id = _pair(project)
    project.review(pair_id, "needs_changes", "left hand is wrong", reviewer="rev")
    project.review(pair_id, "accepted")
    assert project.pair(pair_id).review_status == "accepted"
    assert [r.status for r in project.reviews(pair_id)] == ["needs_changes", "accepted"]
    item_id = project.pair(pair_id).item_id
    project.set_item_status(item_id, "reviewed")
    assert project.counts()["items_by_status"] == {"reviewed": 1}


def test_fits_keep_kind_and_acceptance(project):
    from contactlab.body.params import BodyParams
    import torch

    pair_id = _pair(project)
    params = BodyParams("anny", "1", torch.zeros(1, 3), torch.ones(1, 3), torch.zeros(1, 4, 3), torch.full((1, 6), 0.5))
    fit_id = project.add_fit(pair_id, {0: params, 1: params}, {"pcc": 0.5})
    project.add_fit(pair_id, {0: params, 1: params}, kind="reference")
    project.set_fit_accepted(fit_id)
    fits = project.fits(pair_id, kind="fit")
    assert len(fits) == 1 and fits[0].accepted and fits[0].metrics == {"pcc": 0.5}
    assert BodyParams.from_dict(fits[0].params["1"]).transl.tolist() == [[1.0, 1.0, 1.0]]
    assert [f.kind for f in project.fits(pair_id)] == ["fit", "reference"]
    nan = params.replace(transl=torch.full((1, 3), float("nan")))
    with pytest.raises(ContactLabError, match="NaN"):
        project.add_fit(pair_id, {0: nan, 1: params})


def test_migration_from_version_1(store_location):
    db = _database(store_location)
    migrate(db, store_location, initial_meta={"body_model": "anny", "created": "0"}, target=1)
    with db.transaction(write=True) as cur:
        cur.execute("INSERT INTO items (name, status, extra, created, updated) VALUES ('x', 'todo', '{}', 0, 0)")
        cur.execute("INSERT INTO pairs (item_id, person_a, person_b, created, updated) VALUES (1, 0, 1, 0, 0)")
    assert db.schema_version() == 1
    db.close()
    with Project.open(store_location) as p:
        assert p.schema_version == store.SCHEMA_VERSION
        assert p.pairs()[0].review_status == "unreviewed"
        assert p.fits(1) == []


def test_newer_schema_is_refused(store_location):
    Project.create(store_location).close()
    db = _database(store_location)
    with db.transaction(write=True) as cur:
        db.set_schema_version(cur, store.SCHEMA_VERSION + 1)
    db.close()
    with pytest.raises(ContactLabError, match="newer ContactLab"):
        Project.open(store_location)
    db = _database(store_location)
    assert db.schema_version() == store.SCHEMA_VERSION + 1  # nothing written
    db.close()


def test_one_project_shared_by_threads(project):
    import threading

    pair_id = _pair(project)
    errors = []

    def edit(region: int) -> None:
        try:
            for k in range(30):
                project.add_correspondence(pair_id, Correspondence(region, k))
                project.items()
                project.history(pair_id)
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=edit, args=(r,)) for r in (1, 2, 3)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert errors == []
    assert len(project.annotation(pair_id).correspondences) == 90


def test_history_keeps_only_changed_keys_and_undo_keeps_the_rest(project):
    pair_id = _pair(project)
    project.review(pair_id, "accepted")
    with project._tx(write=True) as cur:  # an imported pair's kept blocks
        cur.execute("UPDATE pairs SET extra = ? WHERE id = ?", ('{"blocks": {"ghum": {"region_id": [[1, 2]]}}}', pair_id))
    entry = project.add_correspondence(pair_id, Correspondence(1, 2))
    assert set(entry.before) == set(entry.after) == {"annotation"}
    assert project.history(pair_id)[-1].after == entry.after
    project.revert(entry)
    pair = project.pair(pair_id)
    assert pair.annotation.correspondences == () and pair.review_status == "accepted"
    assert pair.extra == {"blocks": {"ghum": {"region_id": [[1, 2]]}}}
