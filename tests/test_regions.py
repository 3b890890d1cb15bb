"""The 75-region scheme: Anny's committed table, its generator, loaders, CLI."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from contactlab.annotate import regions as rg
from contactlab.annotate.regions import NUM_REGIONS, RegionScheme, load_region_scheme
from contactlab.errors import ContactLabError

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
SAMPLE = SHARED / "fixtures/flickrci3d-signatures-sample/interaction_contact_signature.json"
MAX_AREA_RATIO = 5.0


@pytest.fixture(scope="module")
def scheme() -> RegionScheme:
    return load_region_scheme("anny")


@pytest.fixture(scope="module")
def body_data():
    from contactlab.annotate.build_regions import load_anny_data

    return load_anny_data()


@pytest.fixture(scope="module")
def geometry(body_data):
    from contactlab.annotate.build_regions import MeshGeometry

    return MeshGeometry.of(body_data.faces, body_data.vertices)


# -- constants of the scheme -------------------------------------------------------


def test_names_are_75_unique_and_mirror_is_an_involution(scheme):
    assert NUM_REGIONS == 75 and scheme.num_regions == 75
    assert len(scheme.names) == 75 and len(set(scheme.names)) == 75
    mirror = scheme.mirror
    assert np.array_equal(mirror[mirror], np.arange(75))
    assert np.flatnonzero(mirror == np.arange(75)).tolist() == [50]
    assert scheme.names[50] == "front pelvis"


def test_left_regions_mirror_to_right_regions(scheme):
    left = [i for i, n in enumerate(scheme.names) if n.startswith("left ")]
    right = [i for i, n in enumerate(scheme.names) if n.startswith("right ")]
    assert len(left) == 37 and len(right) == 37
    for region in left:
        partner = scheme.mirror[region]
        assert scheme.names[partner] == "right " + scheme.names[region][len("left "):]


@pytest.mark.parametrize(
    "region, name",
    [(66, "left front skull"), (51, "right front skull"), (50, "front pelvis"), (72, "left palm"),
     (23, "right palm"), (17, "left back of hand"), (9, "right butt"), (44, "right front elbow"),
     (24, "right back elbow"), (64, "left front knee"), (12, "right back knee"), (56, "left back shin (calf)")],
)
def test_ids_follow_the_flickrci3d_reading(scheme, region, name):
    assert scheme.names[region] == name


def test_ids_agree_with_the_shared_reading_of_the_csv(scheme):
    table = SHARED / "docs/regions-ci3d75.csv"
    if not table.exists():
        pytest.skip("shared notes absent")
    import csv

    with open(table, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 75
    for row in rows:
        read = row["name_as_read"]
        ours = scheme.names[int(row["region_id"])]
        side = "left" if "left" in read else "right" if "right" in read else None
        if side is None:
            assert ours == read
        else:
            assert ours.startswith(side)
        for word in ("skull", "neck", "shoulder", "chest", "belly", "butt", "elbow", "forearm", "knee",
                     "palm", "finger", "foot", "thigh", "upper arm"):
            if word in read:
                assert word in ours.replace("sole", "foot").replace("fingers", "finger"), (read, ours)


def test_levels_are_consistent_and_mirror_consistent(scheme):
    levels = scheme.levels
    assert set(levels) == {"75", "37", "17", "9"}
    for key, level in levels.items():
        assert len(level.names) == int(key) == len(level.members)
        assert len(set(level.names)) == int(key)
        members = sorted(m for group in level.members for m in group)
        assert members == list(range(75)), key
        for coarse, group in enumerate(level.members):
            assert all(level.fine_to_coarse[m] == coarse for m in group)
            mirrored = {int(level.fine_to_coarse[scheme.mirror[m]]) for m in group}
            assert len(mirrored) == 1, (key, level.names[coarse])
            partner = mirrored.pop()
            assert sorted(scheme.mirror[group]) == sorted(level.members[partner])


def test_region_colors_are_distinct(scheme):
    for key in ("75", "37", "17", "9"):
        colors = scheme.region_colors(key)
        assert colors.dtype == np.uint8 and colors.shape == (int(key), 3)
        assert len({tuple(c) for c in colors}) == int(key)
    with pytest.raises(ContactLabError):
        scheme.region_colors("12")


# -- Anny's table --------------------------------------------------------------


def test_every_face_and_vertex_has_one_region(scheme, body_data):
    assert scheme.model == "anny"
    assert scheme.num_faces == len(body_data.faces) == 27420
    assert scheme.num_vertices == len(body_data.vertices) == 13718
    assert scheme.face_region.min() >= 0 and scheme.face_region.max() < 75
    faces = np.concatenate([scheme.region_faces(r) for r in range(75)])
    assert np.array_equal(np.sort(faces), np.arange(scheme.num_faces))
    vertices = np.concatenate([scheme.region_vertices(r) for r in range(75)])
    assert np.array_equal(np.sort(vertices), np.arange(scheme.num_vertices))
    assert all(len(scheme.region_faces(r)) > 0 and len(scheme.region_vertices(r)) > 0 for r in range(75))
    with pytest.raises(ContactLabError):
        scheme.region_faces(75)


def test_each_region_is_one_connected_patch(scheme, geometry):
    from contactlab.annotate.build_regions import pieces_per_region

    pieces = pieces_per_region(geometry, scheme.face_region)
    assert pieces.tolist() == [1] * 75, {r: int(p) for r, p in enumerate(pieces) if p != 1}


def test_face_and_vertex_mirrors_are_exact(scheme, body_data):
    face_mirror, vertex_mirror = scheme.face_mirror, scheme.vertex_mirror
    assert np.array_equal(face_mirror[face_mirror], np.arange(scheme.num_faces))
    assert np.array_equal(vertex_mirror[vertex_mirror], np.arange(scheme.num_vertices))
    assert np.array_equal(scheme.face_region[face_mirror], scheme.mirror[scheme.face_region])
    off_midline = vertex_mirror != np.arange(scheme.num_vertices)
    assert np.array_equal(scheme.vertex_region[vertex_mirror][off_midline],
                          scheme.mirror[scheme.vertex_region][off_midline])
    # The mirror maps agree with the geometry: mirrored positions within 1 mm.
    v = body_data.vertices
    assert np.abs(v[vertex_mirror] * [-1, 1, 1] - v).max() < 1e-3
    # Faces whose mirrored vertices make no face (a quad split along the other diagonal) take the
    # nearest mirrored centroid when the table is made; which of a few sub-mm small faces (region
    # 66, 51: 12 faces) is nearest depends on the model's float bits on the machine: 5 mm there.
    centroids = v[body_data.faces].mean(axis=1)
    error = np.abs(centroids[face_mirror] * [-1, 1, 1] - centroids).max(axis=1)
    assert (error < 1e-3).mean() > 0.999 and error.max() < 5e-3


def test_left_regions_lie_on_the_left(scheme, geometry):
    x = geometry.centroids[:, 0]
    for left, right, area in rg.SIDED_PAIRS:
        assert x[scheme.region_faces(left)].min() > -1e-3, area
        assert x[scheme.region_faces(right)].max() < 1e-3, area


def test_areas_are_balanced(scheme, geometry):
    from contactlab.annotate.build_regions import region_areas

    areas = region_areas(geometry, scheme.face_region)
    assert areas.max() / areas.min() < MAX_AREA_RATIO


def test_regions_sit_on_their_body_areas(scheme, body_data, geometry):
    """Coarse anatomical sanity: heights and depths of a few regions' centres."""
    c = geometry.centroids
    joints = body_data.joints

    def centre(region: int) -> np.ndarray:
        ids = scheme.region_faces(region)
        return np.average(c[ids], axis=0, weights=geometry.areas[ids])

    assert centre(66)[1] > joints["neck03"][1] and centre(39)[1] > joints["neck03"][1]  # skull above neck
    assert centre(66)[2] > centre(39)[2]  # front skull in front of the back skull
    assert centre(59)[1] > centre(61)[1] > centre(0)[1] > centre(74)[1]  # chest above belly
    assert centre(59)[2] > centre(41)[2]  # chest in front of the back
    assert centre(71)[1] < centre(48)[1] < centre(35)[1]  # butt below lower and middle back
    for palm, side in ((72, "L"), (23, "R")):  # palms at the hands, not the forearms
        wrist, elbow = joints[f"wrist.{side}"], joints[f"lowerarm01.{side}"]
        assert np.linalg.norm(centre(palm) - wrist) < 0.3 * np.linalg.norm(elbow - wrist)
    assert centre(64)[2] > centre(30)[2]  # front knee in front of the back knee
    assert abs(centre(64)[1] - joints["lowerleg01.L"][1]) < 0.08
    assert centre(67)[1] < centre(1)[1]  # sole below the top of the foot
    assert abs(centre(50)[0]) < 1e-9  # front pelvis centred on the midline


def test_generator_reproduces_the_committed_table(scheme, start_torch_threads):
    # The table was generated with torch's default thread count; the last bits of the
    # model's forward pass (and so a few border faces) depend on it.
    from contactlab.annotate.build_regions import build_scheme, load_anny_data

    # On another CPU (AVX-512) the same code moves a few border faces too: 2 regions and 12 face
    # mirrors of 27 420 faces differed there. More than 0.1 % would be a change of the generator.
    fresh = build_scheme(load_anny_data())
    for name in ("face_region", "vertex_region", "face_mirror", "vertex_mirror"):
        differ = np.flatnonzero(getattr(fresh, name) != getattr(scheme, name))
        assert len(differ) <= 0.001 * len(getattr(scheme, name)), (name, differ[:20])


def test_table_bytes_are_deterministic(scheme, tmp_path):
    first, second = tmp_path / "a.npz", tmp_path / "b.npz"
    rg.save_table(first, rg.scheme_arrays(scheme))
    rg.save_table(second, rg.scheme_arrays(scheme))
    assert first.read_bytes() == second.read_bytes() == rg.table_path("anny").read_bytes()


def test_unknown_model_has_no_table():
    with pytest.raises(ContactLabError, match="contact_regions.json"):
        load_region_scheme("smplx")


# -- export through the CLI ------------------------------------------------------


def test_cli_export_writes_the_json_schema(tmp_path, scheme):
    from contactlab.cli import main

    out = tmp_path / "regions.json"
    assert main(["regions", "export", str(out)]) == 0
    data = json.loads(out.read_text())
    assert set(data) == {"model", "faces", "face_region", "face_mirror", "regions", "levels"}
    assert data["model"] == "anny" and data["faces"] == scheme.num_faces
    assert data["face_region"] == scheme.face_region.tolist()
    assert data["face_mirror"] == scheme.face_mirror.tolist()
    assert [r["id"] for r in data["regions"]] == list(range(75))
    assert all(set(r) == {"id", "name", "mirror"} for r in data["regions"])
    assert data["regions"][50] == {"id": 50, "name": "front pelvis", "mirror": 50}
    assert set(data["levels"]) == {"37", "17", "9"}
    for key, coarse in data["levels"].items():
        assert len(coarse) == int(key)
        assert all(set(c) == {"id", "name", "members"} for c in coarse)
        assert sorted(m for c in coarse for m in c["members"]) == list(range(75))


# -- loaders for other topologies ---------------------------------------------------

# An octahedron, symmetric about x = 0: faces 0-3 have x > 0 (+x vertex 0).
OCTA_VERTICES = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)
OCTA_FACES = np.array([[0, 2, 4], [0, 4, 3], [0, 3, 5], [0, 5, 2], [1, 4, 2], [1, 3, 4], [1, 5, 3], [1, 2, 5]])


def _write_json(path: Path, mapping: dict, topology: str = "smplx") -> Path:
    data = {f"rid_to_{topology}_fids": mapping, "rid_to_color": {str(k): [0, 0, 0] for k in mapping}}
    path.write_text(json.dumps(data))
    return path


def test_contact_regions_json_loader(tmp_path):
    path = _write_json(tmp_path / "contact_regions.json", {"59": [0, 1], "61": [2, 3], "7": [4], "58": [5, 6, 7]})
    scheme = RegionScheme.from_contact_regions_json(path, "smplx", faces=OCTA_FACES, vertices=OCTA_VERTICES)
    assert scheme.model == "smplx" and scheme.num_faces == 8 and scheme.num_vertices == 6
    assert scheme.face_region.tolist() == [59, 59, 61, 61, 7, 58, 58, 58]
    assert scheme.region_faces(61).tolist() == [2, 3]
    assert scheme.vertex_region[0] in (59, 61) and scheme.vertex_region[1] in (7, 58)
    mirrored = scheme.face_mirror
    assert np.array_equal(mirrored[mirrored], np.arange(8))
    assert mirrored[0] == 4  # {0, 2, 4} mirrors to {1, 2, 4}
    assert scheme.vertex_mirror.tolist() == [1, 0, 2, 3, 4, 5]


def test_contact_regions_json_as_lists_indexed_by_region(tmp_path):
    fids = [[] for _ in range(75)]
    fids[66], fids[51], fids[50] = [0, 1, 2, 3], [4, 5, 6], [7]
    path = tmp_path / "contact_regions.json"
    path.write_text(json.dumps({"rid_to_smplx_fids": fids, "rid_to_color": [[0, 0, 0]] * 75}))
    scheme = RegionScheme.from_contact_regions_json(path, faces=OCTA_FACES)
    assert scheme.face_region.tolist() == [66, 66, 66, 66, 51, 51, 51, 50]
    fids[74] = [8]
    path.write_text(json.dumps({"rid_to_smplx_fids": fids}))
    with pytest.raises(ContactLabError, match="region 74: facet id 8 out of range"):
        RegionScheme.from_contact_regions_json(path, faces=OCTA_FACES)
    fids[74] = []
    path.write_text(json.dumps({"rid_to_smplx_fids": fids + [[0]]}))
    with pytest.raises(ContactLabError, match="region id 75 out of range"):
        RegionScheme.from_contact_regions_json(path, faces=OCTA_FACES)


def test_contact_regions_json_fill_missing_faces_from_neighbours(tmp_path):
    path = _write_json(tmp_path / "cr.json", {"17": [0, 1, 2, 3], "27": [4, 5]})  # faces 6, 7 unlisted
    with pytest.raises(ContactLabError, match="2 of 8 faces belong to no region.*fill_missing"):
        RegionScheme.from_contact_regions_json(path, faces=OCTA_FACES)
    scheme = RegionScheme.from_contact_regions_json(path, faces=OCTA_FACES, fill_missing=True)
    # Face 6 {1, 5, 3} touches faces 2 (17), 5 (27), 7 (none): a tie, lowest id wins; face 7 then follows.
    assert scheme.face_region.tolist()[:6] == [17, 17, 17, 17, 27, 27]
    assert scheme.face_region[6] == 17 and scheme.face_region[7] in (17, 27)
    assert any("in no region" in note for note in scheme.notes)


def test_asymmetric_vertices_give_no_mirror_and_a_note(tmp_path):
    path = _write_json(tmp_path / "cr.json", {"0": list(range(8))})
    skewed = OCTA_VERTICES + [0.3, 0.0, 0.0]
    scheme = RegionScheme.from_contact_regions_json(path, faces=OCTA_FACES, vertices=skewed)
    assert not scheme.has_mirror
    assert any("not left/right symmetric" in note for note in scheme.notes)


def test_contact_regions_json_ghum_block_and_no_vertices(tmp_path):
    path = _write_json(tmp_path / "cr.json", {str(r): [r % 8] for r in range(8)}, topology="ghum")
    scheme = RegionScheme.from_contact_regions_json(path, "ghum", faces=OCTA_FACES)
    assert scheme.face_region.tolist() == list(range(8))
    assert not scheme.has_mirror
    assert scheme.face_mirror is None and scheme.vertex_mirror is None
    assert scheme.to_export_dict()["face_mirror"] is None
    assert any("regions without any face" in note for note in scheme.notes)


@pytest.mark.parametrize(
    "mapping, message",
    [
        ({"75": list(range(8))}, "region id 75 out of range"),
        ({"-1": list(range(8))}, "region id -1 out of range"),
        ({"3": list(range(7)) + [8]}, "region 3: facet id 8 out of range"),
        ({"3": list(range(6))}, "2 of 8 faces belong to no region"),
        ({"x": list(range(8))}, "not a number"),
        ({"3": ["a"]}, "not integers"),
    ],
)
def test_contact_regions_json_errors_name_file_and_field(tmp_path, mapping, message):
    path = _write_json(tmp_path / "bad.json", mapping)
    with pytest.raises(ContactLabError, match=message) as info:
        RegionScheme.from_contact_regions_json(path, "smplx", faces=OCTA_FACES)
    assert info.value.file == str(path) and info.value.field == "rid_to_smplx_fids"


def test_contact_regions_json_missing_block_and_bad_file(tmp_path):
    path = _write_json(tmp_path / "cr.json", {"3": list(range(8))}, topology="ghum")
    with pytest.raises(ContactLabError) as info:
        RegionScheme.from_contact_regions_json(path, "smplx", faces=OCTA_FACES)
    assert info.value.field == "rid_to_smplx_fids" and "missing" in info.value.message
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(ContactLabError, match="not a readable JSON") as info:
        RegionScheme.from_contact_regions_json(broken, faces=OCTA_FACES)
    assert info.value.file == str(broken)
    with pytest.raises(ContactLabError, match="not found"):
        RegionScheme.from_contact_regions_json(tmp_path / "absent.json", faces=OCTA_FACES)


def test_vertex_map_loader_majority_vote(tmp_path):
    path = tmp_path / "regions.npz"
    # +x vertex 0 and the top vertex 2 are region 17, the rest 27.
    np.savez(path, **{"17": np.array([0, 2]), "27": np.array([1, 3, 4, 5])})
    scheme = RegionScheme.from_vertex_map(path, OCTA_FACES, vertices=OCTA_VERTICES)
    assert scheme.vertex_region.tolist() == [17, 27, 17, 27, 27, 27]
    # Faces with two region-17 vertices ({0, 2, 4}, {0, 5, 2}) are 17; the others are 27.
    assert scheme.face_region.tolist() == [17, 27, 27, 17, 27, 27, 27, 27]
    assert scheme.has_mirror


@pytest.mark.parametrize(
    "mapping, message",
    [
        ({80: [0, 1, 2, 3, 4, 5]}, "region id 80 out of range"),
        ({3: [0, 1, 2, 3, 4, 9]}, "region 3: vertex id 9 out of range"),
        ({3: [0]}, "4 of 8 faces have no vertex in any region"),
        ("not a mapping", "must map region ids"),
    ],
)
def test_vertex_map_errors_name_the_file(tmp_path, mapping, message):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(mapping))
    with pytest.raises(ContactLabError, match=message) as info:
        RegionScheme.from_vertex_map(path, OCTA_FACES)
    assert info.value.file == str(path)


def test_vertex_map_unlisted_vertices_take_their_faces_region(tmp_path):
    path = tmp_path / "partial.json"
    path.write_text(json.dumps({"5": [0, 2, 3], "9": [1]}))  # vertices 4 and 5 unlisted
    scheme = RegionScheme.from_vertex_map(path, OCTA_FACES)
    assert scheme.vertex_region[:4].tolist() == [5, 9, 5, 5]
    assert scheme.face_region[:4].tolist() == [5, 5, 5, 5]  # faces around vertex 0
    assert scheme.vertex_region[4] == 5 and scheme.vertex_region[5] == 5
    assert any("in no region" in note for note in scheme.notes)


def test_vertex_map_pickle_is_never_unpickled(tmp_path):
    marker = tmp_path / "ran"

    class Exploit:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    path = tmp_path / "regions.pkl"
    with open(path, "wb") as fh:
        pickle.dump({17: [0, 2], "x": Exploit()}, fh)
    with pytest.raises(ContactLabError, match="pickle files are not read") as info:
        RegionScheme.from_vertex_map(path, OCTA_FACES)
    assert info.value.file == str(path) and not marker.exists()
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"\x00\x01 definitely not an npz")
    with pytest.raises(ContactLabError, match="not a readable .npz"):
        RegionScheme.from_vertex_map(garbage, OCTA_FACES)


# -- real data -------------------------------------------------------------------


def test_flickrci3d_sample_region_ids_are_in_range(scheme):
    if not SAMPLE.exists():
        pytest.skip("shared FlickrCI3D sample absent")
    data = json.loads(SAMPLE.read_text())
    seen = set()
    for image, entry in data.items():
        for pair in entry["ci_sign"]:
            for topology in ("smplx", "ghum"):
                for a, b in pair[topology]["region_id"]:
                    seen.update((a, b))
    assert seen and min(seen) >= 0 and max(seen) < NUM_REGIONS
    assert all(scheme.names[r] for r in seen)


def test_cli_stats_reports_ratio_and_connectivity(capsys, body_data):
    from contactlab.cli import main

    assert main(["regions", "stats"]) == 0
    out = capsys.readouterr().out
    assert "every region is one connected patch" in out
    ratio = float(out.split("max/min area ratio ")[1].split()[0])
    assert 1.0 < ratio < MAX_AREA_RATIO
    assert out.count("\n") >= 77  # header, 75 regions, summary lines


def test_cli_render_draws_both_views_in_region_colours(tmp_path, body_data):
    from PIL import Image

    from contactlab.cli import main

    out = tmp_path / "regions.png"
    assert main(["regions", "render", str(out), "--size", "300", "--no-labels"]) == 0
    image = np.asarray(Image.open(out).convert("RGB"))
    assert image.shape[0] == 300 and image.shape[1] > image.shape[0]
    # Shading changes each colour a little, so count coarse colour bins: each
    # view (front, back) must show many regions' colours, not one body colour.
    half = image.shape[1] // 2
    for part in (image[:, :half], image[:, half:]):
        distinct = np.unique(part.reshape(-1, 3) // 32, axis=0)
        assert len(distinct) > 30


def test_face_mirror_falls_back_to_the_nearest_mirrored_centroid():
    # Two quads either side of x = 0, both cut along the same diagonal direction,
    # so no triangle has a mirrored vertex set.
    vertices = np.array([[-1, 0, 0], [0, 0, 0], [1, 0, 0], [-1, 2, 0], [0, 2, 0], [1, 2, 0]], dtype=float)
    faces = np.array([[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]])
    vertex_mirror = rg.geometric_vertex_mirror(vertices)
    assert vertex_mirror.tolist() == [2, 1, 0, 5, 4, 3]
    assert rg.face_mirror_from_vertex_mirror(faces, vertex_mirror, vertices).tolist() == [2, 3, 0, 1]
    with pytest.raises(ContactLabError, match="no mirrored face"):
        rg.face_mirror_from_vertex_mirror(faces, vertex_mirror)
