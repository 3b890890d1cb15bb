"""A corpus of generated bad inputs for every importer (issue 13).

Each case runs ``contactlab import`` in-process and asserts: exit 1, one
line on stderr naming the file, no traceback, the existing project's
database byte-identical, and no new project left behind. Cases are built
from a valid document of each format by replacing one validated field with
a value of the wrong kind, deleting a required field, breaking the JSON
text, or a hostile name; a property-based test adds random values on top.
"""

from __future__ import annotations

import copy
import hashlib
import json
import struct
import zlib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from contactlab.cli import main

BAD_VALUES = {
    "string": "x", "null": None, "list": [1], "object": {"a": 1}, "bool": True, "fraction": 1.5,
    "huge": 2 ** 63, "negative": -5,
}
LONG_NAME = "n" * 300


def _block(count: int = 2) -> dict:
    return {"face_id": [[10, 20]] * count, "vertex_id": [[5, 6]] * count, "region_id": [[3, 40]] * count}


def flickr_doc() -> dict:
    return {"img_a": {"bbxes": [[0, 0, 10, 10], [5, 5, 20, 20], [1, 1, 3, 3]],
                      "license": {"original_url": "http://example.org/a"},
                      "ci_sign": [{"person_ids": [0, 1], "smplx": _block()}, {"person_ids": [1, 2], "smplx": _block(1)}]}}


def classification_doc() -> dict:
    return {"img_a": {"bbxes": [[0, 0, 10, 10], [5, 5, 20, 20]],
                      "ci_classif": [{"person_ids": [0, 1], "contact_type": 2}]}}


def coco_doc() -> dict:
    return {"images": [{"id": 1, "file_name": "a.png", "width": 64, "height": 48},
                       {"id": 2, "file_name": "b.png", "width": 64, "height": 48}],
            "annotations": [{"image_id": 1, "keypoints": [1.0, 2.0, 2] * 17, "bbox": [1, 2, 30, 40]}]}


def openpose_doc() -> dict:
    return {"version": 1.3, "people": [{"pose_keypoints_2d": [10.0, 20.0, 0.9] * 25}]}


def chi3d_doc() -> dict:
    return {"Hug 1": {"fr_id": 10, "start_fr": 5, "end_fr": 20, "smplx_signature": {"region_id": [[3, 40], [7, 8]]}}}


# (format, base document, file name, fields that are validated: path -> the kinds of bad value to try)
FIELDS = {
    "flickrci3d": (flickr_doc, "interaction_contact_signature.json", {
        ("img_a",): ["string", "null", "list", "bool", "fraction", "huge"],
        ("img_a", "bbxes"): ["string", "null", "object", "bool", "huge"],
        ("img_a", "bbxes", 0): ["string", "null", "object", "list", "bool"],
        ("img_a", "bbxes", 0, 0): ["string", "null", "object", "list", "bool"],
        ("img_a", "bbxes", 1, 2): ["string", "null", "negative", "list", "bool"],
        ("img_a", "license"): ["string", "null", "list", "bool", "fraction"],
        ("img_a", "ci_sign"): ["string", "null", "object", "bool", "huge"],
        ("img_a", "ci_sign", 0): ["string", "null", "list", "bool", "huge"],
        ("img_a", "ci_sign", 0, "person_ids"): ["string", "null", "object", "list", "bool", "huge"],
        ("img_a", "ci_sign", 0, "person_ids", 0): ["string", "null", "object", "list", "bool", "fraction", "huge", "negative"],
        ("img_a", "ci_sign", 0, "person_ids", 1): ["string", "null", "huge", "negative"],
        ("img_a", "ci_sign", 0, "smplx", "region_id"): ["string", "null", "object", "bool", "huge"],
        ("img_a", "ci_sign", 0, "smplx", "region_id", 0): ["string", "null", "object", "list", "bool", "huge"],
        ("img_a", "ci_sign", 0, "smplx", "region_id", 0, 1): ["string", "null", "object", "list", "bool", "fraction", "huge", "negative"],
        ("img_a", "ci_sign", 0, "smplx", "face_id"): ["string", "null", "object", "bool", "list"],
        ("img_a", "ci_sign", 0, "smplx", "face_id", 1, 0): ["string", "null", "object", "list", "bool", "fraction", "huge"],
        ("img_a", "ci_sign", 0, "smplx", "vertex_id", 0): ["string", "null", "object", "list", "bool"],
        ("img_a", "ci_sign", 0, "smplx", "vertex_id", 0, 1): ["string", "null", "object", "list", "bool", "huge"],
        ("img_a", "ci_sign", 1, "smplx", "region_id"): ["string", "null", "object", "bool", "list"],
    }),
    "flickrci3d-classification": (classification_doc, "interaction_contact_classification.json", {
        ("img_a",): ["string", "null", "list", "bool"],
        ("img_a", "bbxes"): ["string", "null", "object", "bool"],
        ("img_a", "bbxes", 0, 3): ["string", "null", "negative", "list"],
        ("img_a", "ci_classif"): ["string", "null", "object", "bool"],
        ("img_a", "ci_classif", 0): ["string", "null", "list", "bool"],
        ("img_a", "ci_classif", 0, "person_ids"): ["string", "null", "object", "list", "bool"],
        ("img_a", "ci_classif", 0, "person_ids", 1): ["string", "null", "huge", "negative", "fraction"],
        ("img_a", "ci_classif", 0, "contact_type"): ["string", "null", "object", "list", "bool", "fraction", "huge", "negative"],
    }),
    "coco": (coco_doc, "keypoints.json", {
        ("images",): ["string", "null", "object", "bool", "huge"],
        ("images", 0): ["string", "null", "list", "bool", "huge"],
        ("images", 0, "id"): ["string", "null", "object", "list", "bool", "fraction"],
        ("images", 0, "file_name"): ["null", "object", "list", "bool", "huge"],
        ("images", 0, "width"): ["string", "null", "object", "list", "bool", "fraction", "huge", "negative"],
        ("images", 1, "height"): ["string", "null", "object", "list", "bool", "fraction", "huge", "negative"],
        ("annotations",): ["string", "null", "object", "bool", "huge"],
        ("annotations", 0): ["string", "null", "list", "bool"],
        ("annotations", 0, "image_id"): ["string", "null", "object", "list", "bool", "fraction", "huge", "negative"],
        ("annotations", 0, "keypoints"): ["string", "object", "bool", "huge", "list"],
        ("annotations", 0, "keypoints", 4): ["string", "null", "object", "list", "bool"],
        ("annotations", 0, "bbox"): ["string", "object", "bool", "huge", "list"],
        ("annotations", 0, "bbox", 2): ["string", "null", "object", "list", "bool", "negative"],
    }),
    "openpose": (openpose_doc, "a_keypoints.json", {
        ("people",): ["string", "null", "object", "bool", "huge"],
        ("people", 0): ["string", "null", "list", "bool", "huge"],
        ("people", 0, "pose_keypoints_2d"): ["string", "object", "bool", "huge", "list"],
        ("people", 0, "pose_keypoints_2d", 7): ["string", "null", "object", "list", "bool"],
    }),
    "chi3d": (chi3d_doc, "interaction_contact_signature.json", {
        ("Hug 1",): ["string", "null", "list", "bool", "huge"],
        ("Hug 1", "fr_id"): ["string", "null", "object", "list", "bool", "fraction", "negative"],
        ("Hug 1", "start_fr"): ["string", "null", "object", "list", "bool", "negative"],
        ("Hug 1", "end_fr"): ["string", "null", "object", "list", "negative"],
        ("Hug 1", "smplx_signature"): ["string", "null", "list", "bool", "huge"],
        ("Hug 1", "smplx_signature", "region_id"): ["string", "null", "object", "bool", "huge"],
        ("Hug 1", "smplx_signature", "region_id", 0): ["string", "null", "object", "list", "bool"],
        ("Hug 1", "smplx_signature", "region_id", 1, 0): ["string", "null", "object", "list", "bool", "fraction", "huge", "negative"],
    }),
}
NUMBER = {  # a numeric field of each base document, for NaN and infinity
    "flickrci3d": ("img_a", "bbxes", 0, 1), "flickrci3d-classification": ("img_a", "bbxes", 1, 0),
    "coco": ("annotations", 0, "keypoints", 0), "openpose": ("people", 0, "pose_keypoints_2d", 3),
    "chi3d": ("Hug 1", "fr_id"),
}
REQUIRED = {
    "flickrci3d": [("img_a", "bbxes"), ("img_a", "ci_sign"), ("img_a", "ci_sign", 0, "person_ids"),
                   ("img_a", "ci_sign", 0, "smplx", "face_id"), ("img_a", "ci_sign", 0, "smplx", "vertex_id")],
    "flickrci3d-classification": [("img_a", "bbxes"), ("img_a", "ci_classif"), ("img_a", "ci_classif", 0, "contact_type"),
                                  ("img_a", "ci_classif", 0, "person_ids")],
    "coco": [("images",), ("annotations",), ("images", 0, "file_name"), ("annotations", 0, "image_id")],
    "openpose": [("people",)],
    "chi3d": [("Hug 1", "fr_id"), ("Hug 1", "start_fr"), ("Hug 1", "end_fr"), ("Hug 1", "smplx_signature"),
              ("Hug 1", "smplx_signature", "region_id")],
}


def _replace(doc, path, value, delete=False):
    doc = copy.deepcopy(doc)
    node = doc
    for key in path[:-1]:
        node = node[key]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


def _semantic_cases():
    """Documents that parse as JSON but break a rule of their format: (format, file name, text)."""
    cases = {}
    for fmt, (make, file_name, fields) in FIELDS.items():
        base = make()
        for path, kinds in fields.items():
            for kind in kinds:
                text = json.dumps(_replace(base, path, BAD_VALUES[kind]))
                cases[f"{fmt}-{'.'.join(map(str, path))}={kind}"] = (fmt, file_name, text)
        for path in REQUIRED[fmt]:
            cases[f"{fmt}-{'.'.join(map(str, path))}-missing"] = (fmt, file_name, json.dumps(_replace(base, path, None, delete=True)))
        cases[f"{fmt}-top-level-list"] = (fmt, file_name, json.dumps([base]))
        for label, number in (("nan", float("nan")), ("infinity", float("inf"))):
            cases[f"{fmt}-{label}"] = (fmt, file_name, json.dumps(_replace(base, NUMBER[fmt], number)))
        cases[f"{fmt}-deep"] = (fmt, file_name, json.dumps(_replace(base, next(iter(fields)), None))
                                .replace("null", "[" * 100_000 + "]" * 100_000, 1))
    for fmt, (make, file_name, fields) in FIELDS.items():
        text = json.dumps(make())
        stripped = text.rstrip()
        for k, cut in enumerate(sorted({1, 2, len(stripped) // 7, len(stripped) // 3, len(stripped) // 2,
                                        len(stripped) * 2 // 3, len(stripped) - 2, len(stripped) - 1})):
            cases[f"{fmt}-truncated-{k}"] = (fmt, file_name, stripped[:cut])
        cases[f"{fmt}-empty"] = (fmt, file_name, "")
        cases[f"{fmt}-not-utf8"] = (fmt, file_name, b"\xff\xfe{\x00".decode("latin-1"))
        first = text.index(":")
        key_end = text.rindex('"', 0, first)
        key_start = text.rindex('"', 0, key_end)
        key = text[key_start:key_end + 1]
        cases[f"{fmt}-duplicate-key"] = (fmt, file_name, "{" + key + ": 0, " + text[1:])
    return cases


def _name_cases():
    """Hostile names: paths, NUL bytes, names longer than a file name may be, duplicates."""
    cases = {}
    flickr = flickr_doc()
    for label, name in {"dotdot": "../../x", "absolute": "/etc/hostname", "slash": "a/b", "nul": "a\x00b",
                        "long": LONG_NAME, "newline": "a\nb", "dot": ".."}.items():
        doc = {name: flickr["img_a"]}
        cases[f"flickrci3d-name-{label}"] = ("flickrci3d", "interaction_contact_signature.json", json.dumps(doc))
        doc = {name: classification_doc()["img_a"]}
        cases[f"classification-name-{label}"] = ("flickrci3d-classification", "interaction_contact_classification.json",
                                                 json.dumps(doc))
        if label in ("nul", "long", "newline"):  # an action name is data, not a path (CHI3D has no image files)
            cases[f"chi3d-action-{label}"] = ("chi3d", "interaction_contact_signature.json",
                                              json.dumps({name: chi3d_doc()["Hug 1"]}))
    for label, file_name in {"absolute": "/etc/hostname", "dotdot": "../../etc/hostname", "nul": "a\x00.png",
                             "long": LONG_NAME + ".png", "dotdot-inner": "x/../../y.png"}.items():
        cases[f"coco-file_name-{label}"] = ("coco", "keypoints.json",
                                            json.dumps(_replace(coco_doc(), ("images", 0, "file_name"), file_name)))
    same_stem = _replace(coco_doc(), ("images", 1, "file_name"), "a.jpg")
    cases["coco-same-stem"] = ("coco", "keypoints.json", json.dumps(same_stem))
    cases["coco-same-id"] = ("coco", "keypoints.json", json.dumps(_replace(coco_doc(), ("images", 1, "id"), 1)))
    cases["coco-unknown-image-id"] = ("coco", "keypoints.json", json.dumps(_replace(coco_doc(), ("annotations", 0, "image_id"), 7)))
    twice = _replace(flickr, ("img_a", "ci_sign", 1, "person_ids"), [1, 0])
    cases["flickrci3d-pair-twice"] = ("flickrci3d", "interaction_contact_signature.json", json.dumps(twice))
    same = _replace(flickr, ("img_a", "ci_sign", 0, "person_ids"), [1, 1])
    cases["flickrci3d-pair-self"] = ("flickrci3d", "interaction_contact_signature.json", json.dumps(same))
    twice = _replace(classification_doc(), ("img_a", "ci_classif"), [{"person_ids": [0, 1], "contact_type": 1},
                                                                      {"person_ids": [1, 0], "contact_type": 2}])
    cases["classification-pair-twice"] = ("flickrci3d-classification", "interaction_contact_classification.json",
                                          json.dumps(twice))
    lengths = _replace(flickr, ("img_a", "ci_sign", 0, "smplx", "face_id"), [[1, 2]] * 3)
    cases["flickrci3d-block-lengths"] = ("flickrci3d", "interaction_contact_signature.json", json.dumps(lengths))
    return cases


CASES = {**_semantic_cases(), **_name_cases()}


def test_the_corpus_is_big_enough():
    per_format = {}
    for fmt, _, _ in CASES.values():
        per_format[fmt] = per_format.get(fmt, 0) + 1
    assert len(CASES) >= 300 and set(per_format) == set(FIELDS), per_format


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    """A project with items, persons and pairs, into which every bad file is imported."""
    root = tmp_path_factory.mktemp("corpus")
    source = root / "good" / "interaction_contact_signature.json"
    source.parent.mkdir()
    source.write_text(json.dumps(flickr_doc() | {"img_b": flickr_doc()["img_a"]}))
    assert main(["import", str(root / "project"), str(source), "--format", "flickrci3d"]) == 0
    return root / "project"


def _write_source(folder: Path, fmt: str, file_name: str, text: str) -> Path:
    folder.mkdir(parents=True)
    path = folder / file_name
    if fmt == "chi3d":  # a subject folder, as the dataset ships it
        path = folder / "s01" / file_name
        path.parent.mkdir()
    path.write_text(text, encoding="utf-8", errors="surrogateescape")
    return path


def assert_refused(argv: list[str], capsys, database: Path | None, named: str, absent: Path | None = None) -> str:
    before = _digest(database) if database else None
    code = main(argv)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 1, err
    assert len(lines) == 1 and lines[0].startswith("contactlab: error: "), err
    assert "Traceback" not in err and named in lines[0], err
    if database is not None:
        assert _digest(database) == before
    if absent is not None:
        assert not absent.exists()
    return lines[0]


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_is_refused_in_one_line(case, project, tmp_path, capsys):
    fmt, file_name, text = CASES[case]
    path = _write_source(tmp_path / "src", fmt, file_name, text)
    source = path.parent.parent if fmt == "chi3d" else path
    assert_refused(["import", str(project), str(source), "--format", fmt], capsys, project / "contactlab.db",
                   named=path.name)
    # into a project that does not exist yet: refused the same way, nothing made
    assert_refused(["import", str(tmp_path / "new" / "project"), str(source), "--format", fmt], capsys, None,
                   named=path.name, absent=tmp_path / "new")


def _png_header(width: int, height: int) -> bytes:
    """A PNG whose header claims ``width`` x ``height`` (the pixels are never read)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"")) + chunk(b"IEND", b"")


@pytest.mark.parametrize("case", ["bomb", "link-out", "same-stem", "openpose-two-files"])
def test_bad_image_folders_are_refused(case, project, tmp_path, capsys):
    folder = tmp_path / "images"
    folder.mkdir()
    fmt = "images"
    if case == "bomb":
        (folder / "huge.png").write_bytes(_png_header(20000, 20000))
        named = "huge.png"
    elif case == "link-out":
        outside = tmp_path / "secret.png"
        outside.write_bytes(_png_header(4, 4))
        (folder / "innocent.png").symlink_to(outside)
        named = "innocent.png"
    elif case == "same-stem":
        (folder / "a.png").write_bytes(_png_header(4, 4))
        (folder / "a.jpg").write_bytes(b"not really")
        named = "a.jpg"
    else:
        fmt = "openpose"
        (folder / "a.json").write_text(json.dumps(openpose_doc()))
        (folder / "a_keypoints.json").write_text(json.dumps(openpose_doc()))
        named = "a_keypoints.json"
    assert_refused(["import", str(project), str(folder), "--format", fmt], capsys, project / "contactlab.db", named)


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=5),
    lambda children: st.lists(children, max_size=3) | st.dictionaries(st.text(max_size=3), children, max_size=3),
    max_leaves=8,
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(fmt=st.sampled_from(sorted(FIELDS)), field=st.integers(0, 10_000), value=JSON_VALUES)
def test_random_values_never_crash(fmt, field, value, project, tmp_path_factory, capsys):
    """Any JSON value in any validated field: imported (exit 0) or refused in one line, never a traceback."""
    make, file_name, fields = FIELDS[fmt]
    path = list(fields)[field % len(fields)]
    folder = tmp_path_factory.mktemp("random")
    source = _write_source(folder / "src", fmt, file_name, json.dumps(_replace(make(), path, value)))
    target = folder / "project"
    code = main(["import", str(target), str(source.parent.parent if fmt == "chi3d" else source), "--format", fmt])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert code in (0, 1), err
    if code == 1:
        assert len(err.strip().splitlines()) == 1 and not target.exists(), err
