"""Regression tests of issue 13: files from elsewhere can't escape, execute code or silently lose data."""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from contactlab.annotate.signature import Correspondence, PairAnnotation
from contactlab.cli import main
from contactlab.errors import ContactLabError
from contactlab.io.store import Project

SIGNATURE = "interaction_contact_signature.json"


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("contactlab: error: ") and "Traceback" not in err, err
    return lines[0]


def _signature_doc(names: list[str]) -> dict:
    block = {"face_id": [[10, 20]], "vertex_id": [[5, 6]], "region_id": [[3, 40]]}
    return {name: {"bbxes": [[0, 0, 10, 10], [5, 5, 20, 20]], "license": {"original_url": f"http://x/{k}"},
                   "ci_sign": [{"person_ids": [0, 1], "smplx": block}]} for k, name in enumerate(names)}


def _with_images(folder: Path, names: list[str]) -> Path:
    """A FlickrCI3D folder: the signature file and images/<name>.png."""
    (folder / "images").mkdir(parents=True)
    for name in names:
        Image.new("RGB", (32, 24)).save(folder / "images" / f"{name}.png")
    (folder / SIGNATURE).write_text(json.dumps(_signature_doc(names)))
    return folder / SIGNATURE


# ---- 1. names are data, paths are ours


def test_export_never_writes_outside_out(tmp_path, anny):
    hostile = ["../../escape", "/tmp/contactlab-absolute-escape", "a/b", "..", "CON", "x" * 200, "ok"]
    folder = tmp_path / "deep" / "er" / "project"
    params = anny.neutral_params(1).to_dict()
    with Project.create(folder) as project:
        for name in hostile:
            item = project.add_item(name)
            project.add_person(item, box=[0, 0, 1, 1], idx=0)
            project.add_person(item, box=[0, 0, 1, 1], idx=1)
            pair = project.add_pair(item, PairAnnotation(0, 1, correspondences=(Correspondence(1, 2),)))
            project.add_fit(pair, {0: params, 1: params})
    out = tmp_path / "deep" / "er" / "out"
    assert main(["export", str(folder), str(out), "--format", "fits,meshes,summary,flickrci3d"]) == 0
    written = [p for p in tmp_path.rglob("*") if p.is_file() and folder not in p.parents]
    assert written and all(out in p.parents for p in written), [p for p in written if out not in p.parents]
    assert not Path("/tmp/contactlab-absolute-escape").exists() and not (tmp_path / "escape").exists()
    listed = [json.loads(line) for line in (out / "fits" / "fits.jsonl").read_text().splitlines()]
    assert sorted(row["image"] for row in listed) == sorted(hostile)  # the original names, unchanged
    assert all((out / row["file"]).is_file() for row in listed)
    meshes = [json.loads(line) for line in (out / "meshes" / "meshes.jsonl").read_text().splitlines()]
    assert sorted(row["image"] for row in meshes) == sorted(hostile)
    assert len({Path(row["files"][0]).parent for row in meshes}) == len(hostile)  # unique folders
    assert (out / "fits" / "ok" / "pair_0_1.npz").is_file()  # a plain name stays as it was


def test_copy_images_stays_in_the_project_and_never_replaces_another_image(tmp_path):
    source = _with_images(tmp_path / "src", ["we ird:name", "plain"])
    project = tmp_path / "project"
    (project / "images").mkdir(parents=True)
    other = project / "images" / "plain.png"
    Image.new("RGB", (5, 5), "red").save(other)  # a different image already has that name
    before = _digest(other)
    assert main(["import", str(project), str(source), "--format", "flickrci3d", "--copy-images"]) == 0
    assert _digest(other) == before
    with Project.open(project) as p:
        for item in p.items():
            path = p.image_path(item)
            assert path.is_file() and (project / "images") in path.resolve().parents
        assert p.item_by_name("plain").image == "images/plain-2.png"


def test_coco_file_name_outside_the_image_folder_is_refused(tmp_path, capsys):
    images = tmp_path / "imgs"
    images.mkdir()
    coco = {"images": [{"id": 1, "file_name": "/etc/hostname"}], "annotations": []}
    (tmp_path / "k.json").write_text(json.dumps(coco))
    assert main(["import", str(tmp_path / "p"), str(tmp_path / "k.json"), "--format", "coco",
                 "--images", str(images), "--copy-images"]) == 1
    line = _one_error_line(capsys)
    assert "images[0]" in line and "file_name" in line and "outside" in line
    assert not (tmp_path / "p").exists()


# ---- 2. no code from data


class _Exploit:
    """Unpickling this creates ``marker``: proof that code from the file ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def test_regions_import_refuses_a_pickle_before_reading_it(tmp_path, capsys):
    marker = tmp_path / "code-ran"
    path = tmp_path / "regions.pkl"
    path.write_bytes(pickle.dumps({3: [0, 1], "x": _Exploit(marker)}))
    assert main(["regions", "import", str(path), "--model-path", str(tmp_path / "no-model")]) == 1
    assert "pickle files are not read" in _one_error_line(capsys)
    assert not marker.exists()


@pytest.fixture(scope="module")
def fake_smplx(tmp_path_factory):
    from test_body import write_fake_smplx

    return write_fake_smplx(tmp_path_factory.mktemp("smplx"))


def test_smplx_npz_with_a_pickled_entry_is_read_without_unpickling(fake_smplx, tmp_path):
    from contactlab.body.smplx import SmplxBody

    marker = tmp_path / "code-ran"
    arrays = dict(np.load(fake_smplx))
    crafted = tmp_path / "SMPLX_NEUTRAL.npz"
    np.savez(crafted, **arrays, joint2num=np.array([_Exploit(marker)], dtype=object))
    body = SmplxBody(crafted)
    assert body.num_vertices == len(arrays["v_template"]) and not marker.exists()


def test_smplx_pkl_needs_trust_model_file(fake_smplx, tmp_path, capsys):
    from contactlab.body import smplx as smplx_module

    marker = tmp_path / "code-ran"
    crafted = tmp_path / "evil" / "SMPLX_NEUTRAL.pkl"
    crafted.parent.mkdir()
    crafted.write_bytes(pickle.dumps({"x": _Exploit(marker)}))
    with pytest.raises(ContactLabError, match="--trust-model-file") as info:
        smplx_module.SmplxBody(crafted.parent)
    assert info.value.file == str(crafted) and not marker.exists()
    assert main(["body", "export", str(tmp_path / "m.ply"), "--model", "smplx", "--model-path", str(crafted)]) == 1
    assert "--trust-model-file" in _one_error_line(capsys) and not marker.exists()

    good = tmp_path / "good" / "SMPLX_NEUTRAL.pkl"
    good.parent.mkdir()
    good.write_bytes(pickle.dumps(dict(np.load(fake_smplx))))
    assert main(["body", "export", str(tmp_path / "m.ply"), "--model", "smplx", "--model-path", str(good.parent),
                 "--trust-model-file"]) == 0
    captured = capsys.readouterr()
    assert "can run any code" in captured.err and (tmp_path / "m.ply").is_file()


# ---- 3. a failed import removes only what it created


def test_failed_first_import_removes_its_new_project(tmp_path, monkeypatch, capsys):
    source = _with_images(tmp_path / "src", ["a"])

    def fail(self, batch, progress=None):
        raise ContactLabError("the disk gave up", file=self.db_path)

    monkeypatch.setattr(Project, "import_batch", fail)
    assert main(["import", str(tmp_path / "new" / "p"), str(source), "--format", "flickrci3d", "--copy-images"]) == 1
    assert "the disk gave up" in _one_error_line(capsys)
    assert not (tmp_path / "new").exists()


def test_failed_first_import_keeps_what_another_process_wrote(tmp_path, monkeypatch, capsys):
    source = _with_images(tmp_path / "src", ["a"])
    folder = tmp_path / "p"
    original = Project.import_batch

    def other_writer_then_fail(self, batch, progress=None):
        with Project.open(self.folder) as other:  # another process imports into the new project meanwhile
            other.add_item("theirs")
        raise ContactLabError("the disk gave up", file=self.db_path)

    monkeypatch.setattr(Project, "import_batch", other_writer_then_fail)
    assert main(["import", str(folder), str(source), "--format", "flickrci3d"]) == 1
    _one_error_line(capsys)
    monkeypatch.setattr(Project, "import_batch", original)
    with Project.open(folder) as project:
        assert [item.name for item in project.items()] == ["theirs"]


# ---- 4. re-import never replaces a working image path with a missing one


def test_reimporting_an_export_without_images_keeps_the_image_paths(tmp_path):
    source = _with_images(tmp_path / "src", ["a", "b"])
    folder = tmp_path / "p"
    assert main(["import", str(folder), str(source), "--format", "flickrci3d"]) == 0
    with Project.open(folder) as project:
        before = {item.name: item.image for item in project.items()}
    assert main(["export", str(folder), str(tmp_path / "out"), "--format", "flickrci3d"]) == 0
    assert main(["import", str(folder), str(tmp_path / "out" / SIGNATURE), "--format", "flickrci3d"]) == 0
    with Project.open(folder) as project:
        assert {item.name: item.image for item in project.items()} == before
        assert project.missing_images() == []


# ---- 5. duplicates are errors or explicit merges


def test_reimporting_the_same_keypoints_adds_no_person(tmp_path):
    keypoints = tmp_path / "kp"
    keypoints.mkdir()
    people = [{"pose_keypoints_2d": [10.0 + k, 20.0, 0.9] * 25} for k in range(3)]
    (keypoints / "a.json").write_text(json.dumps({"people": people}))
    coco = {"images": [{"id": 1, "file_name": "b.png"}],
            "annotations": [{"image_id": 1, "keypoints": [5.0 + k, 6.0, 2] * 17, "bbox": [k, 0, 10, 10]}
                            for k in range(2)]}
    (tmp_path / "coco.json").write_text(json.dumps(coco))
    folder = str(tmp_path / "p")
    for _ in range(3):
        assert main(["import", folder, str(keypoints), "--format", "openpose"]) == 0
        assert main(["import", folder, str(tmp_path / "coco.json"), "--format", "coco"]) == 0
    with Project.open(folder) as project:
        assert len(project.persons(project.item_by_name("a").id)) == 3
        assert len(project.persons(project.item_by_name("b").id)) == 2


# ---- 6. integrity


def _damage(db: Path) -> None:
    """Overwrite the b-tree pages of the database (not its header) with garbage."""
    data = bytearray(db.read_bytes())
    page = 4096
    for start in range(page, len(data), page * 2):
        data[start:start + 64] = b"\xde\xad\xbe\xef" * 16
    db.write_bytes(bytes(data))


def test_damaged_database_is_reported_and_never_written(tmp_path, capsys):
    source = _with_images(tmp_path / "src", [f"img{k}" for k in range(40)])
    folder = tmp_path / "p"
    assert main(["import", str(folder), str(source), "--format", "flickrci3d"]) == 0
    capsys.readouterr()
    db = folder / "contactlab.db"
    _damage(db)
    damaged = _digest(db)
    for argv in (["status", str(folder)], ["export", str(folder), str(tmp_path / "out"), "--format", "summary"],
                 ["import", str(folder), str(source), "--format", "flickrci3d"], ["check", str(folder)],
                 ["backup", str(folder), str(tmp_path / "b.db")]):
        assert main(argv) == 1, argv
        line = _one_error_line(capsys)
        assert str(db) in line and "damaged" in line, line
    assert _digest(db) == damaged and not (tmp_path / "out").exists() and not (tmp_path / "b.db").exists()


def test_check_and_backup_of_a_sound_project_while_another_connection_writes(tmp_path, capsys):
    folder = tmp_path / "p"
    with Project.create(folder) as project:
        for k in range(50):
            project.add_item(f"i{k}")
        writer = sqlite3.connect(folder / "contactlab.db")
        writer.execute("BEGIN IMMEDIATE")  # an open write transaction elsewhere (the app, mid-edit)
        writer.execute("INSERT INTO meta (key, value) VALUES ('other', 'uncommitted')")
        assert main(["check", str(folder)]) == 0
        assert "ok (50 items" in capsys.readouterr().out
        assert main(["backup", str(folder), str(tmp_path / "copy.db")]) == 0
        writer.execute("ROLLBACK")
        writer.close()
    copy = sqlite3.connect(tmp_path / "copy.db")
    assert copy.execute("SELECT COUNT(*) FROM items").fetchone()[0] == 50
    assert copy.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    copy.close()
    assert main(["backup", str(folder), str(tmp_path / "copy.db")]) == 1  # never over an existing file
    assert "already exists" in _one_error_line(capsys)


# ---- 7. one line, exit 1, nothing left behind


def test_deep_json_long_names_huge_sizes_and_nul_bytes(tmp_path, capsys):
    cases = {
        "deep.json": '{"a": ' + "[" * 5000 + "]" * 5000 + "}",
        "long.json": json.dumps(_signature_doc(["n" * 300])),
        "nul.json": json.dumps(_signature_doc(["a\x00b"])),
    }
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
        assert main(["import", str(tmp_path / "new"), str(tmp_path / name), "--format", "flickrci3d"]) == 1
        assert name in _one_error_line(capsys)
    coco = {"images": [{"id": 1, "file_name": "a.png", "width": 2 ** 63}], "annotations": []}
    (tmp_path / "wide.json").write_text(json.dumps(coco))
    assert main(["import", str(tmp_path / "new"), str(tmp_path / "wide.json"), "--format", "coco"]) == 1
    assert "width" in _one_error_line(capsys)
    assert not (tmp_path / "new").exists()


def test_full_disk_names_the_cause(tmp_path, monkeypatch, capsys):
    from contactlab.io.store import connection as connection_module

    folder = tmp_path / "p"
    Project.create(folder).close()
    before = _digest(folder / "contactlab.db")
    real_connect = connection_module.connect

    def small_disk(path, *, read_only=False):
        connection = real_connect(path, read_only=read_only)
        pages = connection.execute("PRAGMA page_count").fetchone()[0]
        connection.execute(f"PRAGMA max_page_count = {pages}")  # SQLite's "database or disk is full"
        return connection

    monkeypatch.setattr("contactlab.io.store.project.connect", small_disk)
    source = tmp_path / SIGNATURE
    source.write_text(json.dumps(_signature_doc([f"i{k}" for k in range(300)])))
    assert main(["import", str(folder), str(source), "--format", "flickrci3d"]) == 1
    line = _one_error_line(capsys)
    assert "full" in line and "rollback" not in line
    assert _digest(folder / "contactlab.db") == before


def test_unwritable_or_blocked_out(tmp_path, capsys):
    folder = tmp_path / "p"
    with Project.create(folder) as project:
        project.add_item("a")
    blocker = tmp_path / "blocker"
    blocker.write_text("a file where a folder should be")
    for out in (blocker, blocker / "sub"):
        assert main(["export", str(folder), str(out), "--format", "summary"]) == 1
        assert str(blocker) in _one_error_line(capsys)
    (tmp_path / "out" / "fits").mkdir(parents=True)
    (tmp_path / "out" / "fits" / "fits.jsonl").mkdir()  # a folder in the way of a file
    assert main(["export", str(folder), str(tmp_path / "out"), "--format", "fits"]) == 1
    assert "fits.jsonl" in _one_error_line(capsys)
    if os.geteuid() != 0:  # root may write anywhere
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        assert main(["export", str(folder), str(locked), "--format", "summary"]) == 1
        assert str(locked) in _one_error_line(capsys)


def test_schema_version_minus_one_is_refused(tmp_path, capsys):
    folder = tmp_path / "p"
    Project.create(folder).close()
    connection = sqlite3.connect(folder / "contactlab.db")
    connection.execute("PRAGMA user_version = -1")
    connection.close()
    assert main(["status", str(folder)]) == 1
    assert "schema version -1" in _one_error_line(capsys)


# ---- 8. read-only projects, leftover temporary files


def test_read_only_project_can_be_browsed_and_exported(tmp_path, monkeypatch, capsys):
    source = _with_images(tmp_path / "src", ["a", "b"])
    folder = tmp_path / "p"
    assert main(["import", str(folder), str(source), "--format", "flickrci3d"]) == 0
    capsys.readouterr()
    before = _digest(folder / "contactlab.db")
    if os.geteuid() == 0:  # root ignores permissions: make the store see the folder as others would
        monkeypatch.setattr("contactlab.io.store.project.writable", lambda path: False)
    mode = folder.stat().st_mode
    os.chmod(folder / "contactlab.db", 0o444)
    os.chmod(folder, 0o555)
    try:
        assert main(["status", str(folder)]) == 0
        assert "items: 2" in capsys.readouterr().out
        assert main(["export", str(folder), str(tmp_path / "out"), "--format", "flickrci3d,summary"]) == 0
        capsys.readouterr()
        assert main(["import", str(folder), str(source), "--format", "flickrci3d"]) == 1
        assert "read-only" in _one_error_line(capsys)
        with Project.open(folder) as project:
            assert project.read_only and len(project.items()) == 2
            with pytest.raises(ContactLabError, match="read-only"):
                project.add_item("c")
    finally:
        os.chmod(folder, mode)
        os.chmod(folder / "contactlab.db", 0o644)
    assert _digest(folder / "contactlab.db") == before


def test_temporaries_of_killed_writers_are_cleaned_on_the_next_run(tmp_path):
    folder = tmp_path / "p"
    with Project.create(folder) as project:
        project.add_item("a")
    out = tmp_path / "out"
    out.mkdir()
    dead = out / ".summary.csv.999999999.abcd.tmp"  # left by a killed export (no such process)
    dead.write_text("half")
    alive = out / f".summary.csv.{os.getpid()}.efgh.tmp"  # a live writer's: left alone
    alive.write_text("in progress")
    assert main(["export", str(folder), str(out), "--format", "summary"]) == 0
    assert not dead.exists() and alive.exists() and (out / "summary.csv").is_file()


def test_streamed_json_reads_and_refuses_like_the_whole_file_reader(tmp_path, monkeypatch):
    """The signature importer parses one image at a time; pieces of 7 characters show the seams."""
    from contactlab.io.formats import jsonfile

    monkeypatch.setattr(jsonfile, "STREAM_CHUNK", 7)
    doc = {"a": {"x": [1, 2, 3], "y": "s\u00e9"}, "b": 12345678, "c": [], "d": {"k": 1.5}}
    texts = [json.dumps(doc), json.dumps(doc, indent=2), "{}", " { } ", json.dumps(doc)[:-1], json.dumps(doc) + "x",
             '{"a":1,"a":2}', '{"a": NaN}', '{"a" 1}', '{"a":1 "b":2}', '{"a":{"b":1,"b":2}}', ""]
    path = tmp_path / "f.json"
    for text in texts:
        path.write_text(text)
        try:
            expected = list(jsonfile.load_json(path).items())
        except ContactLabError as exc:
            with pytest.raises(ContactLabError) as info:
                list(jsonfile.iter_json_object(path))
            assert str(info.value) == str(exc)
        else:
            assert list(jsonfile.iter_json_object(path)) == expected
    path.write_text("[1]")
    with pytest.raises(ContactLabError, match="must be an object, got a list"):
        list(jsonfile.iter_json_object(path))
