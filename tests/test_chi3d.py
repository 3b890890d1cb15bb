"""CHI3D in and out: actions with their frames, contact span, signature and cameras (issue 16)."""

from __future__ import annotations

import json

import pytest

from contactlab.cli import main
from contactlab.errors import ContactLabError
from contactlab.io.store import Project


def camera(offset: float) -> dict:
    return {"extrinsics": {"R": [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, offset]], "T": [[0.1, 1.5, 4.0 + offset]]},
            "intrinsics_w_distortion": {"f": [[1145.5, 1144.8]], "c": [[514.9, 501.9]],
                                        "k": [[-0.198, 0.240, -0.0016]], "p": [[-0.0002, -0.0001]]},
            "intrinsics_wo_distortion": {"f": [[1145.0, 1144.0]], "c": [[512.5, 515.4]]}}


def write_subject(root, subject: str = "s03") -> dict:
    """A CHI3D-shaped subject folder: two actions (one with facets), two cameras each."""
    folder = root / subject
    actions = {
        "Hug 1": {"fr_id": 120, "start_fr": 100, "end_fr": 150,
                  "smplx_signature": {"region_id": [[1, 2], [3, 4], [3, 4]]}},
        "Push 2": {"fr_id": 40, "start_fr": 35, "end_fr": 52, "note": "kept",
                   "smplx_signature": {"region_id": [[10, 11]], "face_id": [[100, 2000]], "vertex_id": [[5, 900]]}},
    }
    folder.mkdir(parents=True)
    (folder / "interaction_contact_signature.json").write_text(json.dumps(actions))
    cameras = {}
    for k, name in enumerate(("50591643", "58860488")):
        for action in actions:
            path = folder / "camera_parameters" / name / f"{action}.json"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(camera(k)))
            cameras[(name, action)] = camera(k)
    return {"actions": actions, "cameras": cameras}


def load(path):
    return json.loads(path.read_text())


@pytest.mark.parametrize("body_model", ["anny", "smplx"])
def test_chi3d_round_trip_keeps_every_field(tmp_path, body_model):
    written = write_subject(tmp_path / "in")
    project = tmp_path / "proj"
    Project.create(project, body_model=body_model).close()
    assert main(["import", str(project), str(tmp_path / "in"), "--format", "chi3d"]) == 0
    with Project.open(project) as opened:
        item = opened.item_by_name("s03_Hug 1")
        assert set(item.extra["chi3d"]["cameras"]) == {"50591643", "58860488"}
        pair = opened.pairs(item.id)[0]
        assert pair.extra["spans"] == [{"start": 100, "end": 150, "signature": [[1, 2], [3, 4]]}]
    assert main(["export", str(project), str(tmp_path / "out"), "--format", "chi3d"]) == 0
    out = tmp_path / "out" / "s03"
    assert load(out / "interaction_contact_signature.json") == written["actions"]
    for (name, action), data in written["cameras"].items():
        assert load(out / "camera_parameters" / name / f"{action}.json") == data


def test_edited_span_and_signature_are_exported(tmp_path):
    from contactlab.video.spans import Span

    write_subject(tmp_path / "in")
    project = tmp_path / "proj"
    Project.create(project).close()
    assert main(["import", str(project), str(tmp_path / "in"), "--format", "chi3d"]) == 0
    with Project.open(project) as opened:
        pair = opened.pairs(opened.item_by_name("s03_Hug 1").id)[0]
        opened.set_pair_extra(pair.id, "spans", [Span(90, 160, ((1, 2),)).to_dict()])
        opened.remove_correspondence(pair.id, 2)
    assert main(["export", str(project), str(tmp_path / "out"), "--format", "chi3d"]) == 0
    hug = load(tmp_path / "out" / "s03" / "interaction_contact_signature.json")["Hug 1"]
    assert (hug["fr_id"], hug["start_fr"], hug["end_fr"]) == (120, 90, 160)
    assert hug["smplx_signature"] == {"region_id": [[1, 2], [3, 4]]}


@pytest.mark.parametrize("damage", ["missing block", "short distortion", "not a number"])
def test_bad_camera_file_is_one_error_naming_it_and_nothing_is_written(tmp_path, damage):
    from contactlab.io.importer import import_source

    write_subject(tmp_path / "in")
    path = tmp_path / "in" / "s03" / "camera_parameters" / "58860488" / "Push 2.json"
    data = camera(1)
    if damage == "missing block":
        del data["intrinsics_wo_distortion"]
    elif damage == "short distortion":
        data["intrinsics_w_distortion"]["k"] = [[0.1, 0.2]]
    else:
        data["extrinsics"]["T"] = [[0.1, "x", 3.0]]
    path.write_text(json.dumps(data))
    with Project.create(tmp_path / "proj") as project:
        with pytest.raises(ContactLabError) as error:
            import_source(project, tmp_path / "in", "chi3d")
        assert error.value.file == str(path)
        assert project.items() == []


def test_span_end_before_start_is_refused(tmp_path):
    from contactlab.io.importer import import_source

    folder = tmp_path / "s01"
    folder.mkdir()
    (folder / "interaction_contact_signature.json").write_text(json.dumps(
        {"Hug 1": {"fr_id": 5, "start_fr": 9, "end_fr": 3, "smplx_signature": {"region_id": [[1, 2]]}}}))
    with Project.create(tmp_path / "proj") as project:
        with pytest.raises(ContactLabError, match="end_fr 3 is before start_fr 9"):
            import_source(project, tmp_path, "chi3d")
