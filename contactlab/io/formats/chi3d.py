"""CHI3D signature files: ``interaction_contact_signature.json`` of one subject.

Keyed by action name (``Hug 1``); each value has ``fr_id``, ``start_fr``,
``end_fr`` and ``smplx_signature`` with ``region_id`` (and possibly
``face_id`` / ``vertex_id``). Each action becomes an item
``<subject>_<action>`` (the subject is the file's folder name) with persons
0 (the subject who wore markers) and 1 and one pair in contact. Facets are
imported when the project's body model is ``smplx``; the frame numbers and
the signature block are kept in ``extra``.

Beside the file, ``camera_parameters/<camera>/<action>.json`` (``extrinsics
{R, T}``, ``intrinsics_w_distortion {f, c, k, p}``,
``intrinsics_wo_distortion {f, c}``) are checked and kept per action in the
item's ``extra["chi3d"]["cameras"]``. The contact span ``start_fr..end_fr``
becomes the pair's contact span (``extra["spans"]``, see docs/video.md) with
the action's signature. ``export --format chi3d`` writes the same layout back
from the project (the span and signature as edited, every other field as
imported).

Where present, ``smplx/<action>.json`` (both people's SMPL-X parameters per
frame, arrays ``(2, T, ...)``, rotations as 3x3 matrices) becomes one
``reference`` fit per frame (``metrics {"frame": t, "source": "chi3d"}``,
axis-angle as :class:`~contactlab.body.params.BodyParams` stores them; the
fitter never reads them); the keys the store does not model (hands, jaw,
eyes, expression) are kept in ``extra["chi3d"]["smplx_keys"]``.
``videos/<camera>/<action>.mp4`` become the item's video (the first camera,
``extra["video"]`` as a video item has it, see docs/video.md) and
``extra["chi3d"]["videos"]``; each is opened and its last frame decoded here
(a truncated file, a frame count other than the body parameters', a span
past the end: one error naming the file). Export copies them back to
``videos/<camera>/<action>.mp4`` (``--link-videos``: symbolic links to them);
a video gone since the import is one error naming it, before anything is
written.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from contactlab.annotate.signature import Correspondence, PairAnnotation
from contactlab.io.formats.common import Checker, inside
from contactlab.io.formats.jsonfile import load_json
from contactlab.io.formats.flickrci3d import check_block
from contactlab.io.formats.registry import ExportFormat, ExportOptions, ImportFormat, ImportRequest, Progress, register
from contactlab.io.store import FitIn, ImportBatch, ItemIn, PairIn, PersonIn

FRAME_KEYS = ("fr_id", "start_fr", "end_fr")
SIGNATURE_FILE = "interaction_contact_signature.json"
CAMERA_FOLDER = "camera_parameters"
SMPLX_FOLDER = "smplx"
VIDEO_FOLDER = "videos"
# smplx/<action>.json arrays the store models: name -> (BodyParams field, per-person shape after (2, T))
SMPLX_FIELDS = {"transl": ("transl", (3,)), "global_orient": ("global_orient", (1, 3, 3)),
                "body_pose": ("body_pose", (21, 3, 3)), "betas": ("shape", (10,))}
# camera block -> its fields and how many numbers each holds
CAMERA_FIELDS = {"extrinsics": {"R": 9, "T": 3},
                 "intrinsics_w_distortion": {"f": 2, "c": 2, "k": 3, "p": 2},
                 "intrinsics_wo_distortion": {"f": 2, "c": 2}}


def read_chi3d(source: str | os.PathLike, body_model: str) -> ImportBatch:
    """Validate one subject's signature file (or a folder of subject folders) into an import."""
    source = Path(source)
    files = sorted(source.glob("*/interaction_contact_signature.json")) if source.is_dir() else [source]
    if not files:
        Checker(source).fail("no <subject>/interaction_contact_signature.json in this folder")
    batch = ImportBatch(source=str(source), format="chi3d")
    for path in files:
        batch.items += _read_subject(path, body_model)
    batch.missing_images += [item.name for item in batch.items]
    return batch


def _read_subject(path: Path, body_model: str) -> list[ItemIn]:
    check = Checker(path)
    subject = path.resolve().parent.name
    items = []
    for action, entry in check.obj(load_json(path)).items():
        check.name(f"{subject}_{action}", action)
        entry = check.obj(entry, action)
        frames = {}
        for key in FRAME_KEYS:
            if key not in entry:
                check.fail("missing field", action, key)
            frames[key] = check.int(entry[key], action, key, 0)
        if "smplx_signature" not in entry:
            check.fail("missing field", action, "smplx_signature")
        block = check.obj(entry["smplx_signature"], action, "smplx_signature")
        corrs = _correspondences(check, action, block, facets=body_model == "smplx")
        keep = {k: v for k, v in entry.items() if k not in FRAME_KEYS + ("smplx_signature",)}
        if frames["end_fr"] < frames["start_fr"]:
            check.fail(f"end_fr {frames['end_fr']} is before start_fr {frames['start_fr']}", action, "end_fr")
        annotation = PairAnnotation(0, 1, contact_class=2, correspondences=corrs)
        extra = {"blocks": {"smplx_signature": block}} if body_model != "smplx" else {}
        extra["spans"] = [{"start": frames["start_fr"], "end": frames["end_fr"],
                           "signature": [list(p) for p in annotation.region_pairs()]}]
        cameras = _read_cameras(path.parent, action)
        fits, smplx_keys, count = _read_bodies(path.parent, action)
        meta = {"subject": subject, "action": action, **frames, "keys": keep,
                **({"cameras": cameras} if cameras else {}), **({"smplx_keys": smplx_keys} if fits else {})}
        videos = _read_videos(path.parent, action, count, frames["end_fr"])
        item_extra, size = {"chi3d": meta}, (None, None)
        if videos:
            meta["videos"] = {camera: video["source"] for camera, video in videos.items()}
            first = videos[min(videos)]
            item_extra["video"] = {k: first[k] for k in ("source", "frames", "fps")} | {"keypoints": None}
            size = first["width"], first["height"]
        items.append(ItemIn(
            name=f"{subject}_{action}", status="annotated", width=size[0], height=size[1], extra=item_extra,
            persons=[PersonIn(idx=0, source="chi3d"), PersonIn(idx=1, source="chi3d")],
            pairs=[PairIn(annotation, ord=0, extra=extra, fits=fits)],
        ))
    return items


def _read_bodies(subject: Path, action: str) -> tuple[list[FitIn], dict, int | None]:
    """``smplx/<action>.json`` as one reference fit per frame; (fits, the other keys, frame count)."""
    from scipy.spatial.transform import Rotation

    path = subject / SMPLX_FOLDER / f"{action}.json"
    if not path.is_file():
        return [], {}, None
    check = Checker(path)
    data = check.obj(load_json(path))
    arrays, count = {}, None
    for key, (_field, shape) in SMPLX_FIELDS.items():
        if key not in data:
            check.fail("missing field", field=key)
        try:
            array = np.asarray(data[key], dtype=np.float64)
        except (TypeError, ValueError):
            check.fail("not an array of numbers", field=key)
        count = array.shape[1] if count is None and array.ndim > 1 else count
        if key == "global_orient" and array.shape == (2, count, 3, 3):  # the dataset's files hold both forms
            shape = (3, 3)
        if array.shape != (2, count, *shape) or not np.isfinite(array).all():
            check.fail(f"must be {(2, 'T', *shape)} finite numbers (T = {count} frames), got {array.shape}",
                       field=key)
        arrays[key] = array
    rotvec = {key: Rotation.from_matrix(arrays[key].reshape(-1, 3, 3)).as_rotvec().reshape(2, count, -1, 3)
              for key in ("global_orient", "body_pose")}
    fits = []
    for t in range(count):
        params = {str(p): {"model": "smplx", "version": "", "transl": [arrays["transl"][p, t].tolist()],
                           "global_orient": [rotvec["global_orient"][p, t, 0].tolist()],
                           "body_pose": [rotvec["body_pose"][p, t].tolist()],
                           "shape": [arrays["betas"][p, t].tolist()]}
                  for p in (0, 1)}  # one person each, as BodyParams.select(k).to_dict() stores it
        fits.append(FitIn(params, kind="reference", body_model="smplx", metrics={"frame": t, "source": "chi3d"}))
    kept = {k: v for k, v in data.items() if k not in SMPLX_FIELDS}
    return fits, kept | {"_global_orient_shape": list(arrays["global_orient"].shape[2:])}, count


def _read_videos(subject: Path, action: str, count: int | None, end_fr: int) -> dict[str, dict]:
    """Every camera's video of ``action``: opened, its last frame decoded, its length checked."""
    import cv2

    videos = {}
    for path in sorted(subject.glob(f"{VIDEO_FOLDER}/*/{action}.mp4")):
        check = Checker(path)
        capture = cv2.VideoCapture(str(path))
        try:
            frames = int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) if capture.isOpened() else 0
            if frames <= 0:
                check.fail("cannot open the video (not a video, or a codec OpenCV lacks)")
            capture.set(cv2.CAP_PROP_POS_FRAMES, frames - 1)
            if not capture.read()[0]:
                check.fail(f"cannot decode frame {frames - 1} of {frames} (truncated or damaged video)")
            if count is not None and frames != count:
                check.fail(f"the video has {frames} frames, {SMPLX_FOLDER}/{action}.json has {count}")
            if end_fr >= frames:
                check.fail(f"the contact span ends at frame {end_fr}, past the video (frames 0..{frames - 1})",
                           field="end_fr")
            videos[path.parent.name] = {"source": os.path.abspath(path), "frames": frames,  # any working folder
                                        "fps": float(capture.get(cv2.CAP_PROP_FPS)) or 25.0,
                                        "width": int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
                                        "height": int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))}
        finally:
            capture.release()
    return videos


def _read_cameras(subject: Path, action: str) -> dict[str, dict]:
    """Every camera's parameters for ``action`` (``camera_parameters/<camera>/<action>.json``), checked."""
    cameras = {}
    for path in sorted(subject.glob(f"{CAMERA_FOLDER}/*/{action}.json")):
        check = Checker(path)
        data = check.obj(load_json(path))
        for block, fields in CAMERA_FIELDS.items():
            if block not in data:
                check.fail("missing field", field=block)
            values = check.obj(data[block], field=block)
            for name, size in fields.items():
                if name not in values:
                    check.fail("missing field", field=f"{block}.{name}")
                numbers = np.asarray(values[name], dtype=object).ravel()
                if numbers.size != size or not all(_finite(v) for v in numbers):
                    check.fail(f"must hold {size} finite numbers", field=f"{block}.{name}")
        cameras[path.parent.name] = data
    return cameras


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _correspondences(check: Checker, action: str, block: dict, *, facets: bool) -> tuple[Correspondence, ...]:
    if "region_id" not in block:
        check.fail("missing field", action, "smplx_signature.region_id")
    full = all(key in block for key in ("face_id", "vertex_id"))
    if full:
        check_block(check, action, "smplx", block)
    regions = check.list(block["region_id"], action, "smplx_signature.region_id")
    out = []
    for k, row in enumerate(regions):
        field = f"smplx_signature.region_id[{k}]"
        ra, rb = (check.int(v, action, field, 0, 74) for v in check.list(row, action, field, 2))
        if facets and full:
            (fa, fb), (va, vb) = block["face_id"][k], block["vertex_id"][k]
            out.append(Correspondence(ra, rb, *(None if v == -1 else v for v in (fa, fb, va, vb))))
        else:
            out.append(Correspondence(ra, rb))
    return tuple(out)


def _read(request: ImportRequest) -> ImportBatch:
    return read_chi3d(request.source, request.body_model)


register(ImportFormat(
    name="chi3d", order=40, read=_read,
    source="a subject's `interaction_contact_signature.json`, or a folder of `<subject>/` folders",
    description="one item per action, persons 0 and 1, region pairs, frame numbers and contact span, cameras",
))


# ------------------------------------------------------------------ export


def export_chi3d(snapshot, out: Path, progress: Progress, options: ExportOptions) -> list[Path]:
    """``OUT/<subject>/interaction_contact_signature.json``, ``camera_parameters/``, ``smplx/`` and
    ``videos/`` for every CHI3D item."""
    from contactlab.atomic import write_json_atomic

    subjects: dict[str, dict] = {}
    cameras: list[tuple[str, str, str, dict]] = []
    written = []
    items = [item for item in snapshot.items if isinstance(item.extra.get("chi3d"), dict)]
    videos = _export_videos(snapshot, out, items)  # checked before anything is written
    advance = progress("chi3d", len(items))
    for item in items:
        advance(1)
        meta = item.extra["chi3d"]
        pairs = snapshot.pairs.get(item.id, [])
        if not pairs:
            continue
        subjects.setdefault(meta["subject"], {})[meta["action"]] = _action_entry(meta, pairs[0], snapshot.body_model)
        bodies = _bodies_entry(meta, snapshot.references.get(pairs[0].id, []))
        if bodies is not None:
            path = inside(out, out / meta["subject"] / SMPLX_FOLDER / f"{meta['action']}.json")
            write_json_atomic(path, bodies)
            written.append(path)
        cameras += [(meta["subject"], camera, meta["action"], data)
                    for camera, data in (meta.get("cameras") or {}).items()]
    for subject, actions in subjects.items():
        path = inside(out, out / subject / SIGNATURE_FILE)
        write_json_atomic(path, actions)
        written.append(path)
    for subject, camera, action, data in cameras:
        path = inside(out, out / subject / CAMERA_FOLDER / camera / f"{action}.json")
        write_json_atomic(path, data)
        written.append(path)
    for source, target in videos:
        _place_video(source, target, options.videos)
        written.append(target)
    return written


def _export_videos(snapshot, out: Path, items) -> list[tuple[Path, Path]]:
    """(imported video, its place in the export) of every camera of every action; a video that is gone
    is one error naming it."""
    from contactlab.errors import ContactLabError

    pairs = []
    for item in items:
        meta = item.extra["chi3d"]
        for camera, source in sorted((meta.get("videos") or {}).items()):
            source = Path(os.path.normpath(Path(snapshot.folder) / source))  # stored absolute, or project-relative
            if not source.is_file():
                raise ContactLabError("the imported video is gone (nothing exported)", file=str(source),
                                      entry=item.name, field="videos")
            pairs.append((source, inside(out, out / meta["subject"] / VIDEO_FOLDER / camera / f"{meta['action']}.mp4")))
    return pairs


def _place_video(source: Path, target: Path, how: str) -> None:
    """Copy ``source`` to ``target`` atomically, or put a symbolic link to it there (``how`` "link")."""
    import shutil

    from contactlab.atomic import atomic_path, os_errors
    from contactlab.errors import ContactLabError

    if target.exists() and os.path.samefile(source, target):
        return  # exported over the imported folder: the video is there already
    if how == "link":
        with os_errors(target):
            target.parent.mkdir(parents=True, exist_ok=True)
            temporary = target.with_name(f".{target.name}.{os.getpid()}.link.tmp")
            temporary.unlink(missing_ok=True)
            os.symlink(source.resolve(), temporary)
            os.replace(temporary, target)
        return
    with atomic_path(target) as temporary:
        try:
            shutil.copyfile(source, temporary)
        except OSError as exc:
            raise ContactLabError(f"cannot copy the video ({exc.strerror or exc})", file=str(source)) from None


def _bodies_entry(meta: dict, references: list) -> dict | None:
    """``smplx/<action>.json`` from the pair's imported per-frame reference fits (None: none imported)."""
    from scipy.spatial.transform import Rotation

    by_frame = {f.metrics["frame"]: f for f in references
                if f.metrics.get("source") == "chi3d" and isinstance(f.metrics.get("frame"), int)}
    if not by_frame or "smplx_keys" not in meta:
        return None
    frames = [by_frame[t] for t in sorted(by_frame)]

    def stack(field: str) -> np.ndarray:
        return np.asarray([[f.params[str(p)][field][0] for f in frames] for p in (0, 1)], dtype=np.float64)

    def matrices(field: str) -> list:
        rotvec = stack(field)
        shape = rotvec.shape[:-1]
        return Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_matrix().reshape(*shape, 3, 3).tolist()

    kept = dict(meta["smplx_keys"])
    shape = kept.pop("_global_orient_shape", [1, 3, 3])  # (2, T, 1, 3, 3) or (2, T, 3, 3), as imported
    orient = np.asarray(matrices("global_orient")).reshape(2, len(frames), *shape).tolist()
    return {"transl": stack("transl").tolist(), "global_orient": orient, "body_pose": matrices("body_pose"),
            "betas": stack("shape").tolist(), **kept}


def _action_entry(meta: dict, pair, body_model: str) -> dict:
    """One action as the dataset writes it: frames (span as edited), signature, other kept keys."""
    annotation = pair.annotation
    extra = dict(pair.extra)
    spans = extra.get("spans") or []  # contactlab.video.spans's layout (io sits below video: read as data)
    span = next((s for s in spans if s["start"] <= meta["fr_id"] <= s["end"]), spans[0] if spans else None)
    frames = {"fr_id": meta["fr_id"], "start_fr": meta["start_fr"], "end_fr": meta["end_fr"]}
    if span is not None:
        frames |= {"start_fr": int(span["start"]), "end_fr": int(span["end"])}
    regions = [[c.region_a, c.region_b] for c in annotation.correspondences]
    kept = (extra.get("blocks") or {}).get("smplx_signature")
    if body_model == "smplx" and any(c.facet_level for c in annotation.correspondences):
        def known(value):
            return -1 if value is None else value

        block = {"face_id": [[known(c.face_a), known(c.face_b)] for c in annotation.correspondences],
                 "vertex_id": [[known(c.vertex_a), known(c.vertex_b)] for c in annotation.correspondences],
                 "region_id": regions}
    elif isinstance(kept, dict) and [list(r) for r in kept.get("region_id", [])] == regions:
        block = dict(kept)  # unchanged since import: written back whole (its facets too)
    else:
        block = {"region_id": regions}
    return {**frames, "smplx_signature": block, **meta.get("keys", {})}


register(ExportFormat(
    name="chi3d", order=40, write=export_chi3d,
    description="CHI3D: per subject, actions with frames, contact span, signature, and cameras",
    writes="`OUT/<subject>/interaction_contact_signature.json`, `OUT/<subject>/camera_parameters/<camera>/<action>.json`, "
           "`OUT/<subject>/smplx/<action>.json` (imported body parameters)",
))
