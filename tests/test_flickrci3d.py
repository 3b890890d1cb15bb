"""FlickrCI3D import and export: the real sample, lossless round trips, bad files."""

from __future__ import annotations

import json
import math

import pytest

from contactlab.cli import main
from contactlab.errors import ContactLabError
from contactlab.io.export import export_project
from contactlab.io.importer import import_source
from contactlab.io.store import Project

SAMPLE = {
    "img_a": {
        "bbxes": [[1.5, 2.0, 30.25, 40.0], [10.0, 5.0, 50.0, 60.0], [0.0, 0.0, 3.0, 3.0]],
        "license": {"original_url": "u", "original_license_url": "l", "original_user_nickname": "n"},
        "ci_sign": [
            {"person_ids": [1, 0],
             "ghum": {"face_id": [[5, 6], [7, 8]], "vertex_id": [[1, 2], [3, 4]], "region_id": [[3, 4], [10, 11]]},
             "smplx": {"face_id": [[9, 10], [11, 12]], "vertex_id": [[5, 6], [7, 8]], "region_id": [[3, 5], [10, 11]]},
             "note": "kept"},
        ],
        "extra_key": [1, 2],
    },
}


def _write(tmp_path, data, name="interaction_contact_signature.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize("body_model", ["anny", "smplx"])
def test_round_trip_keeps_every_block(tmp_path, body_model):
    source = _write(tmp_path, SAMPLE)
    with Project.create(tmp_path / "p", body_model) as project:
        batch, stats = import_source(project, source, "flickrci3d")
        assert batch.missing_images == ["img_a"] and stats["pairs"] == 1
        pair = project.pairs()[0]
        assert [(c.region_a, c.region_b) for c in pair.annotation.correspondences] == [(3, 5), (10, 11)]
        assert pair.annotation.correspondences[0].facet_level == (body_model == "smplx")
        export_project(project, tmp_path / "out", ["flickrci3d"])
    written = json.loads((tmp_path / "out" / "interaction_contact_signature.json").read_text())
    entry = written["img_a"]["ci_sign"][0]
    if body_model == "anny":
        assert entry.pop("anny") == {"face_id": [[-1, -1]] * 2, "vertex_id": [[-1, -1]] * 2,
                                     "region_id": [[3, 5], [10, 11]]}
    assert written == SAMPLE
    with Project.create(tmp_path / "p2", body_model) as again:
        import_source(again, tmp_path / "out" / "interaction_contact_signature.json", "flickrci3d")
        assert again.pairs()[0].annotation == Project.open(tmp_path / "p").pairs()[0].annotation


def test_real_sample_imports_and_exports_losslessly(tmp_path, shared_dir, store_location, capsys):
    folder = shared_dir / "fixtures" / "flickrci3d-signatures-sample"
    original = json.loads((folder / "interaction_contact_signature.json").read_text())
    project_dir = store_location
    assert main(["import", str(project_dir), str(folder / "interaction_contact_signature.json"),
                 "--format", "flickrci3d"]) == 0
    capsys.readouterr()
    assert main(["import", str(project_dir), str(folder / "keypoints"), "--format", "openpose"]) == 0
    assert "missing" not in capsys.readouterr().err  # the items keep the images the signature import found
    assert main(["export", str(project_dir), str(tmp_path / "out"), "--format", "flickrci3d,classification"]) == 0
    written = json.loads((tmp_path / "out" / "interaction_contact_signature.json").read_text())
    for name, entry in original.items():
        for before, after in zip(entry["ci_sign"], written[name]["ci_sign"]):
            assert after.pop("anny")["region_id"] == before["smplx"]["region_id"]
    assert written == original
    with Project.open(project_dir) as project:
        assert project.missing_images() == []  # the sample's images/ folder is found beside the signature
        assert all(project.image_path(item).is_file() for item in project.items())
        persons = project.persons(project.item_by_name("girls_250416").id)
        assert len(persons) == 30 and sum(p.keypoints is not None for p in persons) >= 20
        assert all(len(p.keypoints) == 25 for p in persons if p.keypoints)


def test_cli_status_counts(tmp_path, capsys):
    source = _write(tmp_path, SAMPLE)
    assert main(["import", str(tmp_path / "p"), str(source), "--format", "flickrci3d"]) == 0
    assert main(["status", str(tmp_path / "p")]) == 0
    out = capsys.readouterr().out
    assert "items: 1 (1 without image file)" in out and "annotated: 1" in out and "pairs: 1" in out


def _broken(mutate):
    data = json.loads(json.dumps(SAMPLE))
    mutate(data)
    return data


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d["img_a"]["ci_sign"][0].update(person_ids=[0, 7]), "out of range 0..2"),
    (lambda d: d["img_a"]["ci_sign"][0]["smplx"].update(region_id=[[3, 75], [1, 1]]), "out of range 0..74"),
    (lambda d: d["img_a"]["ci_sign"][0]["smplx"].update(face_id=[[3, 99999], [1, 1]]), "out of range"),
    (lambda d: d["img_a"]["ci_sign"][0]["smplx"].update(region_id=[[3, 4]]), "different lengths"),
    (lambda d: d["img_a"]["ci_sign"][0].update(person_ids="0,1"), "must be a list"),
    (lambda d: d["img_a"]["bbxes"][0].__setitem__(2, "x"), "must be a number"),
    (lambda d: d["img_a"]["bbxes"][0].__setitem__(2, math.nan), "NaN"),
    (lambda d: d["img_a"].pop("bbxes"), "missing field"),
])
def test_malformed_files_are_rejected_and_leave_nothing(tmp_path, mutate, message):
    source = tmp_path / "bad.json"
    source.write_text(json.dumps(_broken(mutate)))
    with Project.create(tmp_path / "p") as project:
        with pytest.raises(ContactLabError, match=message) as info:
            import_source(project, source, "flickrci3d")
        assert str(source) in str(info.value)
        assert project.counts()["items"] == 0


def test_truncated_json_names_the_position(tmp_path):
    source = tmp_path / "t.json"
    source.write_text(json.dumps(SAMPLE)[:120])
    with Project.create(tmp_path / "p") as project:
        with pytest.raises(ContactLabError, match="not valid JSON.*line 1"):
            import_source(project, source, "flickrci3d")
    assert main(["import", str(tmp_path / "p"), str(source), "--format", "flickrci3d"]) == 1


def test_bad_file_after_good_entries_leaves_no_half_import(tmp_path):
    data = {"good": SAMPLE["img_a"], "bad": _broken(lambda d: d["img_a"]["ci_sign"][0].update(person_ids=[0, 0]))["img_a"]}
    source = _write(tmp_path, data, "two.json")
    with Project.create(tmp_path / "p") as project:
        with pytest.raises(ContactLabError, match="'bad ci_sign\\[0\\]'.*both 0"):
            import_source(project, source, "flickrci3d")
        assert project.counts()["items"] == 0 and project.history() == []


def test_failed_first_import_leaves_no_project(tmp_path):
    source = tmp_path / "bad.json"
    source.write_text("{")
    assert main(["import", str(tmp_path / "new"), str(source), "--format", "flickrci3d"]) == 1
    assert not (tmp_path / "new").exists()


def test_failed_first_import_leaves_an_empty_server_database(tmp_path, pg_server):
    from contactlab.io.store.postgres import PostgresDatabase

    source = tmp_path / "bad.json"
    source.write_text("{")
    url = pg_server.create_database()
    assert main(["import", url, str(source), "--format", "flickrci3d"]) == 1
    db = PostgresDatabase(url)
    assert db.is_empty() and db.schema_version() == 0
    db.close()
    assert main(["import", url, str(source), "--format", "flickrci3d", "--copy-images"]) == 1


def test_reimport_keeps_a_reviewed_status(tmp_path):
    source = _write(tmp_path, SAMPLE)
    with Project.create(tmp_path / "p") as project:
        import_source(project, source, "flickrci3d")
        item = project.items()[0]
        project.set_item_status(item.id, "reviewed")
        import_source(project, source, "flickrci3d")
        assert project.items()[0].status == "reviewed" and len(project.pairs()) == 1


def test_images_beside_the_file_are_found_with_their_size(tmp_path):
    from PIL import Image

    (tmp_path / "images").mkdir()
    Image.new("RGB", (80, 60)).save(tmp_path / "images" / "img_a.jpg")
    source = _write(tmp_path, SAMPLE)
    assert main(["import", str(tmp_path / "proj"), str(source), "--format", "flickrci3d"]) == 0
    with Project.open(tmp_path / "proj") as project:
        item = project.items()[0]
        assert (item.image, item.width, item.height) == ("../images/img_a.jpg", 80, 60)
        assert project.missing_images() == []
