"""Pairs as edits: the automatic pair of a two-person image, ``contactlab pair``, unset classes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contactlab.annotate.signature import UNSET_CLASS, Correspondence, PairAnnotation
from contactlab.cli import main
from contactlab.errors import ContactLabError
from contactlab.io.export import export_project
from contactlab.io.importer import import_source
from contactlab.io.pairing import auto_pair, two_person_pair
from contactlab.io.store import Project


def _openpose(folder, counts: dict[str, int]):
    folder.mkdir(parents=True, exist_ok=True)
    for name, count in counts.items():
        people = [{"pose_keypoints_2d": [10.0 + 40 * k, 20.0, 0.9] * 25} for k in range(count)]
        (folder / f"{name}.json").write_text(json.dumps({"people": people}))
    return folder


def test_two_person_rule():
    assert two_person_pair([3, 1], has_pairs=False) == (1, 3)
    assert two_person_pair([0, 1], has_pairs=True) is None
    assert two_person_pair([0], has_pairs=False) is None
    assert two_person_pair([0, 1, 2], has_pairs=False) is None


def test_import_pairs_two_person_images_only(tmp_path):
    source = _openpose(tmp_path / "kp", {"two": 2, "one": 1, "three": 3})
    with Project.create(tmp_path / "p") as project:
        _, stats = import_source(project, source, "openpose")
        assert stats["pairs"] == 1
        pairs = {project.item(p.item_id).name: p for p in project.pairs()}
        assert list(pairs) == ["two"]
        assert (pairs["two"].annotation.person_a, pairs["two"].annotation.person_b) == (0, 1)
        assert pairs["two"].annotation.contact_class == UNSET_CLASS
        # importing the two-person keypoints again adds no second pair
        _, stats = import_source(project, source / "two.json", "openpose")
        assert stats["pairs"] == 0 and len(project.pairs()) == 1


def test_import_counts_persons_already_stored(tmp_path):
    """Keypoints of one more person onto an image with one boxed person: two persons, one pair."""
    with Project.create(tmp_path / "p") as project:
        item = project.add_item("two")
        project.add_person(item, box=[500, 500, 600, 700])
        import_source(project, _openpose(tmp_path / "kp", {"two": 1}), "openpose")
        assert len(project.persons(item)) == 2
        assert [(p.annotation.person_a, p.annotation.person_b) for p in project.pairs(item)] == [(0, 1)]


def test_auto_pair_on_stored_item(tmp_path):
    with Project.create(tmp_path / "p") as project:
        item = project.add_item("x")
        project.add_person(item, box=[0, 0, 1, 1])
        assert auto_pair(project, item) is None
        project.add_person(item, box=[2, 2, 3, 3])
        pair_id = auto_pair(project, item)
        assert project.pair(pair_id).annotation.contact_class == UNSET_CLASS
        assert project.history(pair_id)[-1].action == "pair.add"
        assert auto_pair(project, item) is None  # it has its pair now


def _project_with_persons(tmp_path, count=3):
    project = Project.create(tmp_path / "p")
    item = project.add_item("img")
    for k in range(count):
        project.add_person(item, box=[10 * k, 0, 10 * k + 5, 20])
    project.close()
    return tmp_path / "p", item


def test_pair_cli_add_list_remove_and_undo(tmp_path, capsys):
    folder, item = _project_with_persons(tmp_path)
    assert main(["pair", "add", str(folder), "img", "0", "2"]) == 0
    assert main(["pair", "add", str(folder), "img", "1", "2", "--class", "1"]) == 0
    capsys.readouterr()
    assert main(["pair", "list", str(folder)]) == 0
    out = capsys.readouterr().out
    assert "unset" in out and "uncertain" in out and "2 pair(s)" in out
    with Project.open(folder) as project:
        project.add_correspondence(project.pairs(item)[0].id, Correspondence(3, 4))
    assert main(["pair", "list", str(folder), "--item", "img"]) == 0
    row = [line for line in capsys.readouterr().out.splitlines() if " unset " in line][0]
    assert row.split()[-2] == "1"  # one correspondence
    assert main(["pair", "remove", str(folder), "img", "2", "0"]) == 0  # either order names the pair
    with Project.open(folder) as project:
        assert [(p.annotation.person_a, p.annotation.person_b) for p in project.pairs(item)] == [(1, 2)]
        deleted = [e for e in project.history(entity="pair") if e.action == "pair.delete"][0]
        project.revert(deleted)  # undo brings the pair back with its correspondence
        restored = project.pair(deleted.entity_id)
        assert restored.annotation.correspondences == (Correspondence(3, 4),)


def test_pair_cli_errors(tmp_path, capsys):
    folder, _ = _project_with_persons(tmp_path, count=2)
    assert main(["pair", "add", str(folder), "img", "0", "7"]) == 1
    assert "no person 7" in capsys.readouterr().err
    assert main(["pair", "add", str(folder), "nope", "0", "1"]) == 1
    assert main(["pair", "remove", str(folder), "img", "0", "1"]) == 1
    assert main(["pair", "add", str(folder), "img", "0", "1"]) == 0
    assert main(["pair", "add", str(folder), "img", "1", "0"]) == 1
    assert "already has" in capsys.readouterr().err


def test_unset_pairs_are_not_exported_as_classes(tmp_path):
    folder, item = _project_with_persons(tmp_path)
    with Project.open(folder) as project:
        project.add_pair(item, PairAnnotation(0, 1, contact_class=UNSET_CLASS, correspondences=(Correspondence(1, 2),)))
        project.add_pair(item, PairAnnotation(1, 2, contact_class=2, correspondences=(Correspondence(5, 6),)))
        export_project(project, tmp_path / "out", ["flickrci3d", "classification", "contact-maps"])
    signature = json.loads((tmp_path / "out" / "interaction_contact_signature.json").read_text())
    assert [e["person_ids"] for e in signature["img"]["ci_sign"]] == [[1, 2]]
    classification = json.loads((tmp_path / "out" / "interaction_contact_classification.json").read_text())
    assert [e["person_ids"] for e in classification["img"]["ci_classif"]] == [[1, 2]]
    maps = np.load(tmp_path / "out" / "contact_maps.npz")
    assert maps["person_ids"].tolist() == [[1, 2]] and maps["contact_class"].tolist() == [2]


def test_contact_class_values():
    assert PairAnnotation(0, 1, contact_class=UNSET_CLASS).contact_class == -1
    with pytest.raises(ContactLabError, match="contact class"):
        PairAnnotation(0, 1, contact_class=3)
