"""Images, OpenPose, COCO, classification and CHI3D import; contact maps, descriptions, summary export."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from PIL import Image

from contactlab.annotate.signature import Correspondence, PairAnnotation
from contactlab.cli import main
from contactlab.errors import ContactLabError
from contactlab.io.export import export_project
from contactlab.io.importer import import_source
from contactlab.io.store import Project


def _images(folder, names, size=(64, 48)):
    folder.mkdir(parents=True, exist_ok=True)
    for name in names:
        Image.new("RGB", size).save(folder / f"{name}.png")
    return folder


def _body25(x0, y0):
    points = []
    for k in range(25):
        points += [x0 + k, y0 + 2 * k, 0.9] if k % 5 else [0, 0, 0]
    return points


def test_images_folder_and_copy(tmp_path):
    images = _images(tmp_path / "imgs", ["a", "b"])
    assert main(["import", str(tmp_path / "p"), str(images), "--format", "images", "--copy-images"]) == 0
    with Project.open(tmp_path / "p") as project:
        items = project.items()
        assert [(i.name, i.width, i.height, i.image) for i in items] == [
            ("a", 64, 48, "images/a.png"), ("b", 64, 48, "images/b.png")]
        assert project.missing_images() == []


def test_openpose_folder_with_images(tmp_path):
    keypoints = tmp_path / "kp"
    keypoints.mkdir()
    people = [{"pose_keypoints_2d": _body25(10, 10), "face_keypoints_2d": [1, 2, 3]}, {"pose_keypoints_2d": []}]
    (keypoints / "a_keypoints.json").write_text(json.dumps({"version": 1.3, "people": people}))
    (keypoints / "missing.json").write_text(json.dumps({"version": 1.3, "people": []}))
    images = _images(tmp_path / "imgs", ["a", "c"])
    with Project.create(tmp_path / "p") as project:
        batch, _ = import_source(project, keypoints, "openpose", images=images)
        assert batch.missing_images == ["missing"]
        assert sorted(i.name for i in project.items()) == ["a", "c", "missing"]
        a = project.persons(project.item_by_name("a").id)
        assert len(a) == 2 and a[0].layout == "body25" and len(a[0].keypoints) == 25
        assert a[0].box == [11, 12, 34, 58] and a[0].extra["openpose"]["face_keypoints_2d"] == [1, 2, 3]
        assert a[1].keypoints is None


def test_openpose_matches_existing_boxes(tmp_path):
    (tmp_path / "kp").mkdir()
    (tmp_path / "kp" / "a.json").write_text(json.dumps({"people": [{"pose_keypoints_2d": _body25(100, 100)}]}))
    with Project.create(tmp_path / "p") as project:
        item = project.add_item("a")
        project.add_person(item, box=[0, 0, 5, 5])
        project.add_person(item, box=[100, 100, 124, 148])
        import_source(project, tmp_path / "kp", "openpose")
        persons = project.persons(item)
        assert [p.keypoints is not None for p in persons] == [False, True]
        assert persons[1].box == [100, 100, 124, 148]


def test_openpose_bad_point_count(tmp_path):
    path = tmp_path / "a.json"
    path.write_text(json.dumps({"people": [{"pose_keypoints_2d": [1.0] * 30}]}))
    with Project.create(tmp_path / "p") as project:
        with pytest.raises(ContactLabError, match=r"people\[0\].*pose_keypoints_2d.*25 points"):
            import_source(project, path, "openpose")


def _coco(tmp_path, **changes):
    data = {
        "images": [{"id": 7, "file_name": "a.png", "width": 64, "height": 48},
                   {"id": 8, "file_name": "b.png", "width": 64, "height": 48}],
        "annotations": [{"id": 1, "image_id": 7, "bbox": [1, 2, 10, 20], "keypoints": [5, 5, 2] * 17,
                         "num_keypoints": 17},
                        {"id": 2, "image_id": 7, "bbox": [30, 2, 10, 20]}],
    }
    data.update(changes)
    path = tmp_path / "coco.json"
    path.write_text(json.dumps(data))
    return path


def test_coco_keypoints(tmp_path):
    images = _images(tmp_path / "imgs", ["a"])
    with Project.create(tmp_path / "p") as project:
        batch, stats = import_source(project, _coco(tmp_path), "coco", images=images)
        assert batch.missing_images == ["b"] and stats == {"items": 2, "persons": 2, "pairs": 1}  # a: two persons, one pair
        persons = project.persons(project.item_by_name("a").id)
        assert persons[0].box == [1, 2, 11, 22] and persons[0].layout == "coco17"
        assert persons[0].keypoints[16] == [5, 5, 2] and persons[0].extra["coco"]["id"] == 1
        assert persons[1].keypoints is None


def test_coco_unknown_image_id(tmp_path):
    bad = _coco(tmp_path, annotations=[{"image_id": 99, "bbox": [0, 0, 1, 1]}])
    with Project.create(tmp_path / "p") as project:
        with pytest.raises(ContactLabError, match=r"annotations\[0\].*image_id.*not in 'images'"):
            import_source(project, bad, "coco")
        assert project.counts()["items"] == 0


CLASSIF = {
    "x": {"bbxes": [[0, 0, 1, 1], [1, 1, 2, 2], [2, 2, 3, 3]], "license": {"original_url": "u"},
          "ci_classif": [{"person_ids": [0, 1], "contact_type": 0}, {"person_ids": [2, 1], "contact_type": 1}]},
}


def test_classification_round_trip(tmp_path):
    path = tmp_path / "interaction_contact_classification.json"
    path.write_text(json.dumps(CLASSIF))
    assert main(["import", str(tmp_path / "p"), str(path), "--format", "flickrci3d-classification"]) == 0
    assert main(["export", str(tmp_path / "p"), str(tmp_path / "out"), "--format", "classification"]) == 0
    assert json.loads((tmp_path / "out" / path.name).read_text()) == CLASSIF
    bad = json.loads(json.dumps(CLASSIF))
    bad["x"]["ci_classif"][1]["contact_type"] = 5
    path.write_text(json.dumps(bad))
    with Project.open(tmp_path / "p") as project:
        with pytest.raises(ContactLabError, match="contact_type"):
            import_source(project, path, "flickrci3d-classification")


def test_classification_then_signature_merges_pairs(tmp_path):
    path = tmp_path / "c.json"
    path.write_text(json.dumps(CLASSIF))
    sig = {"x": {"bbxes": CLASSIF["x"]["bbxes"], "ci_sign": [
        {"person_ids": [1, 2], "smplx": {"face_id": [[1, 2]], "vertex_id": [[3, 4]], "region_id": [[5, 6]]}}]}}
    (tmp_path / "s.json").write_text(json.dumps(sig))
    with Project.create(tmp_path / "p") as project:
        import_source(project, path, "flickrci3d-classification")
        import_source(project, tmp_path / "s.json", "flickrci3d")
        pairs = project.pairs()
        assert len(pairs) == 2
        merged = pairs[1].annotation
        assert (merged.person_a, merged.person_b, merged.contact_class) == (1, 2, 2)
        assert merged.correspondences == (Correspondence(5, 6),)


def test_chi3d_signature(tmp_path):
    folder = tmp_path / "s02"
    folder.mkdir()
    data = {"Hug 1": {"fr_id": 120, "start_fr": 100, "end_fr": 150, "smplx_signature": {"region_id": [[1, 2], [3, 4]]}}}
    (folder / "interaction_contact_signature.json").write_text(json.dumps(data))
    with Project.create(tmp_path / "p") as project:
        batch, stats = import_source(project, tmp_path, "chi3d")
        assert stats["pairs"] == 1 and batch.missing_images == ["s02_Hug 1"]
        item = project.item_by_name("s02_Hug 1")
        assert item.extra["chi3d"]["fr_id"] == 120
        assert project.pairs(item.id)[0].annotation.region_pairs() == [(1, 2), (3, 4)]
    data["Hug 1"]["fr_id"] = "x"
    (folder / "interaction_contact_signature.json").write_text(json.dumps(data))
    with Project.create(tmp_path / "q") as project:
        with pytest.raises(ContactLabError, match="'Hug 1'.*fr_id"):
            import_source(project, tmp_path, "chi3d")


def test_contact_maps_descriptions_summary(tmp_path):
    with Project.create(tmp_path / "p") as project:
        item = project.add_item("img")
        for _ in range(3):
            project.add_person(item)
        first = project.add_pair(item, PairAnnotation(0, 1, description="Person A pushes person B",
                                                      correspondences=(Correspondence(3, 4), Correspondence(5, 6))))
        project.add_pair(item, PairAnnotation(2, 1, contact_class=0))
        project.review(first, "accepted")
        export_project(project, tmp_path / "out", ["contact-maps", "descriptions", "summary"])
    with np.load(tmp_path / "out" / "contact_maps.npz") as data:
        assert data["maps"].shape == (2, 75, 75)
        assert data["maps"][0].sum() == 2 and data["maps"][0][3, 4] and data["maps"][1].sum() == 0
        assert data["samples"].tolist() == ["img_0", "img_1"]
        assert data["person_ids"].tolist() == [[0, 1], [2, 1]]
    lines = [json.loads(line) for line in (tmp_path / "out" / "descriptions.jsonl").read_text().splitlines()]
    assert [(line["person_ids"], line["description"]) for line in lines] == [
        ([0, 1], "Person A pushes person B"), ([1, 0], "Person B pushes person A")]
    rows = list(csv.DictReader((tmp_path / "out" / "summary.csv").open()))
    assert [(r["pair"], r["contact_class"], r["review_status"]) for r in rows] == [
        ("0", "2", "accepted"), ("1", "0", "unreviewed")]


def test_export_rejects_unknown_format(tmp_path):
    Project.create(tmp_path / "p").close()
    assert main(["export", str(tmp_path / "p"), str(tmp_path / "o"), "--format", "flickrci3d,bogus"]) == 1


def test_fits_and_meshes_export(tmp_path, anny):
    import trimesh

    from contactlab.body.params import BodyParams

    params = anny.neutral_params(2)
    params = params.replace(transl=params.transl + torch_tensor([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]]))
    with Project.create(tmp_path / "p") as project:
        item = project.add_item("img")
        for _ in range(3):
            project.add_person(item)
        pair = project.add_pair(item, PairAnnotation(2, 0))
        first = project.add_fit(pair, {2: params.select(0), 0: params.select(1)}, {"pcc": 0.8})
        project.add_fit(pair, {2: params.select(1), 0: params.select(1)}, {"pcc": 0.1})
        project.add_fit(pair, {2: params.select(1), 0: params.select(1)}, kind="reference")
        project.set_fit_accepted(first)
    assert main(["export", str(tmp_path / "p"), str(tmp_path / "out"), "--format", "fits,meshes,summary"]) == 0
    fitted = BodyParams.load_npz(tmp_path / "out" / "fits" / "img" / "pair_2_0.npz")
    assert fitted.transl.tolist() == [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]]
    listing = json.loads((tmp_path / "out" / "fits" / "fits.jsonl").read_text())
    assert listing["fit_id"] == first and listing["metrics"] == {"pcc": 0.8}
    folder = tmp_path / "out" / "meshes" / "img" / "pair_2_0"
    a = trimesh.load(folder / "person_2.ply", process=False)
    b = trimesh.load(folder / "person_0.ply", process=False)
    assert a.faces.tolist() == anny.faces.tolist() and len(a.vertices) == anny.num_vertices
    assert np.allclose(b.vertices - a.vertices, [0.5, 0.0, 0.0], atol=1e-5)


def torch_tensor(values):
    import torch

    return torch.tensor(values)
