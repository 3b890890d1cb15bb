"""Persons, keypoints and pairs edited in the workbench (no Qt): each edit is stored, in the history,
undone and redone with the pair's other steps (also with no pair open and after a restart), and the
next fit's job reads the edited keypoints from the store."""

from __future__ import annotations

import pytest

from contactlab.annotate.signature import UNSET_CLASS, Correspondence, PairAnnotation
from contactlab.io.store import Project
from contactlab.workbench.session import Session

KEYPOINTS = [[100.0 + 5 * j, 50.0 + 10 * j, 0.9] for j in range(25)]


@pytest.fixture
def project(tmp_path):
    project = Project.create(tmp_path / "project")
    item_id = project.add_item("photo.png", None, 640, 480)
    for k in range(3):
        project.add_person(item_id, box=[10.0 + 200 * k, 20.0, 150.0 + 200 * k, 400.0],
                           keypoints=[[x + 200 * k, y, c] for x, y, c in KEYPOINTS], layout="body25",
                           source="openpose")
    project.add_pair(item_id, PairAnnotation(0, 1))
    yield project
    project.close()


def open_session(project) -> Session:
    session = Session(project)
    session.open_item(project.items()[0].id)
    return session


def app_rows(project, entity: str) -> list[str]:
    return [e.action for e in project.history(entity=entity) if e.action.startswith("app: ")]


def test_draw_move_resize_and_delete_a_box_undoably(project):
    session = open_session(project)
    item_id = session.item.item.id
    changed = []
    session.persons_changed.connect(lambda: changed.append(len(session.item.persons)))
    assert session.persons.add_person((500, 300, 420, 100)) == 3  # dragged up-left: normalised
    assert project.persons(item_id)[-1].box == [420.0, 100.0, 500.0, 300.0]
    assert project.persons(item_id)[-1].source == "annotator" and changed[-1] == 4
    assert session.persons.add_person((5, 5, 6, 6)) is None  # a slip, not a person
    assert session.persons.set_box(3, (430, 110, 510, 310))
    assert session.persons.set_box(3, (430, 110, 530, 350))
    assert session.persons.delete_person(3)
    assert [p.idx for p in project.persons(item_id)] == [0, 1, 2]
    assert app_rows(project, "person") == ["app: add person #3", "app: move box of #3", "app: resize box of #3",
                                           "app: delete person #3"]
    history = session.history
    assert history.undo_text(session.pair_key) == "delete person #3"
    assert session.editor.undo()
    assert project.persons(item_id)[-1].box == [430.0, 110.0, 530.0, 350.0]
    assert session.item.person(3) is not None  # the session read the item again
    assert session.editor.undo() and project.persons(item_id)[-1].box == [430.0, 110.0, 510.0, 310.0]
    assert session.editor.redo() and project.persons(item_id)[-1].box == [430.0, 110.0, 530.0, 350.0]


def test_a_person_in_a_pair_is_not_deleted(project):
    session = open_session(project)
    messages = []
    session.message.connect(lambda text, _ms: messages.append(text))
    assert not session.persons.delete_person(0)
    assert len(project.persons(session.item.item.id)) == 3 and "delete the pair first" in messages[-1]


def test_keypoint_moved_and_hidden_undoably_and_read_by_the_next_fit(project):
    from contactlab.fit.jobs import pair_job

    session = open_session(project)
    pair = project.pair(session.pair_key)
    assert session.persons.move_keypoint(1, 4, 333.5, 222.25)
    assert session.persons.hide_keypoint(1, 7)
    person = project.persons(pair.item_id)[1]
    assert person.keypoints[4] == [333.5, 222.25, 1.0] and person.keypoints[7][2] == 0.0
    assert person.keypoints[5] == [325.0, 100.0, 0.9]  # the others untouched
    job = pair_job(project, project.item(pair.item_id), pair)  # what `contactlab fit` and the window fit
    assert job.keypoints[1][4] == [333.5, 222.25, 1.0] and job.keypoints[1][7][2] == 0.0
    assert session.editor.undo()  # keypoint 7 visible again
    assert project.persons(pair.item_id)[1].keypoints[7] == [100.0 + 35 + 200, 120.0, 0.9]
    assert session.editor.undo()
    assert project.persons(pair.item_id)[1].keypoints[4] == [320.0, 90.0, 0.9]
    assert session.history.undo_text(session.pair_key) is None


def test_pairs_created_and_deleted_undoably_with_the_class_unset(project):
    session = open_session(project)
    item_id = session.item.item.id
    first = session.pair_key
    session.choose_person(2)
    session.choose_person(0)  # two boxes: a new pair, open, class unset
    new = session.pair_key
    assert new != first and project.annotation(new).contact_class == UNSET_CLASS
    assert (session.editor.annotation.person_a, session.editor.annotation.person_b) == (2, 0)
    session.editor.add_correspondence(Correspondence(10, 20, None, None, None, None))
    assert session.persons.add_pair(0, 2) == new  # the same persons: the pair opens, nothing new
    assert len(project.pairs(item_id)) == 2
    assert session.persons.delete_pair()
    assert [p.id for p in project.pairs(item_id)] == [first] and session.pair_key == first
    assert session.history.undo_text(first) == "delete pair #2-#0"
    assert session.editor.undo()  # the pair is back, with its correspondence, and open
    assert session.pair_key == new and len(project.annotation(new).correspondences) == 1
    assert session.editor.undo() and session.editor.undo()  # the correspondence, then the pair itself
    assert [p.id for p in project.pairs(item_id)] == [first] and session.pair_key == first
    assert session.editor.redo() and session.pair_key == new
    assert app_rows(project, "pair")[:2] == ["app: add pair #2-#0", "app: add correspondence 1"]


def test_item_steps_undo_with_no_pair_open_and_after_a_restart(project, tmp_path):
    session = open_session(project)
    item_id = session.item.item.id
    session.persons.delete_pair()
    assert session.pair_key is None and project.pairs(item_id) == []
    session.persons.add_person((300, 300, 380, 420))
    folder = project.folder
    project.close()
    with Project.open(folder) as again:
        restarted = open_session(again)
        assert restarted.pair_key is None
        assert restarted.history.undo_text(None) == "add person #3"
        assert restarted.editor.undo() and len(again.persons(item_id)) == 3
        assert restarted.editor.undo() and len(again.pairs(item_id)) == 1
        assert restarted.pair_key == again.pairs(item_id)[0].id
        assert restarted.history.undo_text(restarted.pair_key) is None
