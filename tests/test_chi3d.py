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


# ------------------------------------------------------------------ per-frame bodies and videos

BODY_FRAMES = 6


def write_bodies_and_video(root, subject: str = "s04", frames: int = BODY_FRAMES, video_frames: int = BODY_FRAMES,
                           orient_joint_axis: bool = True):
    """A subject with one action, its SMPL-X parameters per frame and one camera's video."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    from contactlab.video.frames import write_video

    folder = root / subject
    folder.mkdir(parents=True)
    action = {"Hug 3": {"fr_id": 3, "start_fr": 2, "end_fr": 4, "smplx_signature": {"region_id": [[5, 6]]}}}
    (folder / "interaction_contact_signature.json").write_text(json.dumps(action))
    rng = np.random.default_rng(0)

    def rotations(*shape):
        return Rotation.from_rotvec(rng.normal(0, 0.3, (int(np.prod(shape)), 3))).as_matrix().reshape(*shape, 3, 3)

    orient = rotations(2, frames, 1) if orient_joint_axis else rotations(2, frames)
    bodies = {"transl": rng.normal(0, 1, (2, frames, 3)).tolist(), "global_orient": orient.tolist(),
              "body_pose": rotations(2, frames, 21).tolist(), "betas": rng.normal(0, 1, (2, frames, 10)).tolist(),
              "jaw_pose": rotations(2, frames, 1).tolist(), "expression": rng.normal(0, 1, (2, frames, 10)).tolist()}
    (folder / "smplx").mkdir()
    (folder / "smplx" / "Hug 3.json").write_text(json.dumps(bodies))
    video = folder / "videos" / "50591643" / "Hug 3.mp4"
    write_video(video, [np.full((48, 64, 3), 20 * k, np.uint8) for k in range(video_frames)], fps=50)
    return bodies, video


@pytest.mark.parametrize("orient_joint_axis", [True, False], ids=["orient (2,T,1,3,3)", "orient (2,T,3,3)"])
def test_chi3d_bodies_become_reference_fits_and_the_video_the_item_video(tmp_path, orient_joint_axis):
    import numpy as np

    from contactlab.video.item import video_frames

    bodies, video = write_bodies_and_video(tmp_path / "in", orient_joint_axis=orient_joint_axis)
    project_dir = tmp_path / "proj"
    Project.create(project_dir, body_model="smplx").close()
    assert main(["import", str(project_dir), str(tmp_path / "in"), "--format", "chi3d"]) == 0
    with Project.open(project_dir) as project:
        item = project.item_by_name("s04_Hug 3")
        pair = project.pairs(item.id)[0]
        references = project.fits(pair.id, "reference")
        assert [f.metrics["frame"] for f in references] == list(range(BODY_FRAMES))
        third = project.reference_fit(pair.id, 3)
        assert np.allclose(third.params["1"]["transl"], bodies["transl"][1][3])
        assert project.current_fit(pair.id, 3) is None  # references are never the current fit
        assert (item.width, item.height) == (64, 48) and item.extra["video"]["frames"] == BODY_FRAMES
        with video_frames(project, item) as frames:
            assert frames.count == BODY_FRAMES
    # a second import replaces the imported references instead of adding more
    assert main(["import", str(project_dir), str(tmp_path / "in"), "--format", "chi3d"]) == 0
    with Project.open(project_dir) as project:
        assert len(project.fits(project.pairs()[0].id, "reference")) == BODY_FRAMES
    assert main(["export", str(project_dir), str(tmp_path / "out"), "--format", "chi3d"]) == 0
    back = load(tmp_path / "out" / "s04" / "smplx" / "Hug 3.json")
    assert set(back) == set(bodies)
    for key, value in bodies.items():
        assert np.asarray(back[key]).shape == np.asarray(value).shape, key
        assert np.allclose(np.asarray(back[key]), np.asarray(value), atol=1e-9), key
    copied = tmp_path / "out" / "s04" / "videos" / "50591643" / "Hug 3.mp4"
    assert copied.read_bytes() == video.read_bytes() and not copied.is_symlink()


def test_chi3d_export_copies_or_links_the_videos_and_the_round_trip_keeps_them(tmp_path, monkeypatch, capsys):
    """The exported folder imports again with the same video (relative import paths too); ``--link-videos``
    links instead of copying; a video gone since the import is one error naming it, nothing written."""
    _, video = write_bodies_and_video(tmp_path / "in")
    project_dir = tmp_path / "proj"
    Project.create(project_dir, body_model="smplx").close()
    monkeypatch.chdir(tmp_path)
    assert main(["import", "proj", "in", "--format", "chi3d"]) == 0  # relative to the working folder
    assert main(["export", "proj", "out", "--format", "chi3d", "--link-videos"]) == 0
    linked = tmp_path / "out" / "s04" / "videos" / "50591643" / "Hug 3.mp4"
    assert linked.is_symlink() and linked.resolve() == video.resolve()
    assert main(["export", "proj", "copy", "--format", "chi3d"]) == 0
    copied = tmp_path / "copy" / "s04" / "videos" / "50591643" / "Hug 3.mp4"
    assert copied.read_bytes() == video.read_bytes() and not copied.is_symlink()
    again = tmp_path / "again"
    Project.create(again, body_model="smplx").close()
    assert main(["import", str(again), str(tmp_path / "copy"), "--format", "chi3d"]) == 0
    with Project.open(project_dir) as first, Project.open(again) as second:
        one, two = first.item_by_name("s04_Hug 3"), second.item_by_name("s04_Hug 3")
        assert two.extra["chi3d"]["videos"] == {"50591643": str(copied)}
        assert {k: v for k, v in two.extra["video"].items() if k != "source"} == \
            {k: v for k, v in one.extra["video"].items() if k != "source"}
        assert (two.width, two.height) == (one.width, one.height)
    video.unlink()
    capsys.readouterr()
    assert main(["export", "proj", "gone", "--format", "chi3d"]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and str(video) in err
    assert not (tmp_path / "gone").exists() or not any((tmp_path / "gone").rglob("*.json"))


def test_chi3d_bodies_in_an_anny_project_are_kept_but_never_posed(tmp_path):
    write_bodies_and_video(tmp_path / "in")
    project_dir = tmp_path / "proj"
    Project.create(project_dir).close()
    assert main(["import", str(project_dir), str(tmp_path / "in"), "--format", "chi3d"]) == 0
    with Project.open(project_dir) as project:
        pair = project.pairs()[0]
        assert len(project.fits(pair.id, "reference")) == BODY_FRAMES
        assert project.reference_fit(pair.id, 3) is None  # SMPL-X bodies cannot be posed by Anny
    assert main(["export", str(project_dir), str(tmp_path / "out"), "--format", "chi3d"]) == 0
    assert (tmp_path / "out" / "s04" / "smplx" / "Hug 3.json").is_file()


@pytest.mark.parametrize("damage", ["frame count", "truncated", "span past the end"])
def test_bad_chi3d_video_is_one_error_naming_it_and_nothing_is_written(tmp_path, damage, capsys):
    from contactlab.io.importer import import_source

    frames = {"frame count": BODY_FRAMES + 2, "truncated": BODY_FRAMES, "span past the end": BODY_FRAMES}[damage]
    _, video = write_bodies_and_video(tmp_path / "in", video_frames=frames)
    if damage == "truncated":
        data = video.read_bytes()
        video.write_bytes(data[: len(data) // 2])
    if damage == "span past the end":
        path = tmp_path / "in" / "s04" / "interaction_contact_signature.json"
        actions = load(path)
        actions["Hug 3"]["end_fr"] = BODY_FRAMES + 3
        path.write_text(json.dumps(actions))
    with Project.create(tmp_path / "proj") as project:
        with pytest.raises(ContactLabError) as error:
            import_source(project, tmp_path / "in", "chi3d")
        assert error.value.file == str(video)
        assert project.items() == [] and project.all_fits("reference") == []
