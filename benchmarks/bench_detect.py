"""Offline keypoint detection on the real FlickrCI3D sample, OpenPose's keypoints as reference.

For the three photos of ``../shared/fixtures/flickrci3d-signatures-sample``
(boxes from ``interaction_contact_signature.json``, OpenPose BODY_25 in
``keypoints/``) prints, per image and in total:

- with boxes: keypoints found in the boxes of the annotated persons (those
  of its pairs) and in all boxes, as ``contactlab detect`` does for an item
  with boxes;
- without boxes: persons found from faces, and how many of the annotated
  (and of all) boxed persons they cover (box IoU >= 0.3), as for a folder
  of new photos;
- PCK@0.1: share of the COCO-17 points OpenPose found (confidence > 0.1)
  that the detector puts within 0.1 of the person's box height, over the
  annotated persons (each matched to its OpenPose person by box overlap);
- time per image (detector loaded once; its load time printed apart);
- for scale: the same PCK of the sample's ViTPose keypoints (``vitpose/``,
  a strong top-down detector) against OpenPose.

Run: ``.venv/bin/python benchmarks/bench_detect.py`` (about 10 s).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

SAMPLE = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "flickrci3d-signatures-sample"
PCK_RATIO = 0.1
MIN_REFERENCE_CONFIDENCE = 0.1
MATCH_IOU = 0.3


def main() -> int:
    if not SAMPLE.is_dir():
        print(f"skipped: {SAMPLE} is not present")
        return 0
    from contactlab.body.keypoints import body25_to_coco17
    from contactlab.detect.blazepose import BlazePose
    from contactlab.detect.images import load_rgb
    from contactlab.detect.persons import find_persons, pose_in_box
    from contactlab.io.formats.common import box_of_keypoints
    from contactlab.io.formats.matching import iou

    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())} ({os.cpu_count()} cores)")
    start = time.perf_counter()
    model = _Counted(BlazePose())
    print(f"detector: {model.name}, loaded in {time.perf_counter() - start:.2f} s")
    signatures = json.loads((SAMPLE / "interaction_contact_signature.json").read_text())
    totals = {key: 0 for key in ("annotated", "boxes", "in_box_annotated", "in_box_all", "found",
                                 "cover_annotated", "cover_all", "pck_hits", "pck_points", "pck_hits_found",
                                 "pck_points_found", "vit_hits", "vit_points")}
    times_box, times_find = [], []
    for name, entry in signatures.items():
        image = load_rgb(SAMPLE / "images" / f"{name}.png")
        boxes = [b for b in entry["bbxes"]]
        annotated = sorted({p for pair in entry["ci_sign"] for p in pair["person_ids"]})
        reference = _openpose(SAMPLE / "keypoints" / f"{name}.json", box_of_keypoints)
        vitpose = _openpose(SAMPLE / "vitpose" / f"{name}_keypoints.json", box_of_keypoints)

        start = time.perf_counter()
        in_box = {k: pose_in_box(model, image, box) for k, box in enumerate(boxes) if box is not None}
        times_box.append(time.perf_counter() - start)
        start = time.perf_counter()
        found = find_persons(model, image)
        times_find.append(time.perf_counter() - start)

        cover = _greedy_match([p.box for p in found], boxes, iou)
        hits = points = hits_found = points_found = 0
        for person in annotated:
            ref = _reference_for(boxes[person], reference, iou)
            if ref is None:
                continue
            height = boxes[person][3] - boxes[person][1]
            ref17 = body25_to_coco17(ref)
            mask = ref17[:, 2] > MIN_REFERENCE_CONFIDENCE
            points += int(mask.sum())
            points_found += int(mask.sum())
            if in_box[person] is not None:
                hits += _hits(np.array(in_box[person].coco17()), ref17, mask, PCK_RATIO * height)
            if person in cover:
                hits_found += _hits(np.array(found[cover[person]].coco17()), ref17, mask, PCK_RATIO * height)
            vit = _reference_for(boxes[person], vitpose, iou)
            if vit is not None:
                totals["vit_hits"] += _hits(body25_to_coco17(vit), ref17, mask, PCK_RATIO * height)
            totals["vit_points"] += int(mask.sum())
        row = {
            "annotated": len(annotated), "boxes": len(in_box),
            "in_box_annotated": sum(in_box[p] is not None for p in annotated),
            "in_box_all": sum(v is not None for v in in_box.values()), "found": len(found),
            "cover_annotated": sum(p in cover for p in annotated), "cover_all": len(cover),
            "pck_hits": hits, "pck_points": points, "pck_hits_found": hits_found, "pck_points_found": points_found,
        }
        for key, value in row.items():
            totals[key] += value
        _print(name, image.shape, row, times_box[-1], times_find[-1])
    _print("all", None, totals, float(np.mean(times_box)), float(np.mean(times_find)), sum(times_box))
    print(f"landmark model: {model.calls} runs, median {1000 * float(np.median(model.seconds)):.0f} ms per run; "
          f"{model.calls / max(totals['boxes'] + totals['found'], 1):.1f} runs per person")
    print(f"for scale, ViTPose against OpenPose on the annotated persons: PCK@{PCK_RATIO} "
          f"{_ratio(totals['vit_hits'], totals['vit_points'])}")
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    model.close()
    return 0


class _Counted:
    """The detector, counting and timing its landmark runs."""

    def __init__(self, model) -> None:
        self.model, self.name, self.calls, self.seconds = model, model.name, 0, []

    def landmarks(self, *args, **kwargs):
        start = time.perf_counter()
        try:
            return self.model.landmarks(*args, **kwargs)
        finally:
            self.calls += 1
            self.seconds.append(time.perf_counter() - start)

    def faces(self, image):
        return self.model.faces(image)

    def close(self) -> None:
        self.model.close()


def _print(name, shape, row, seconds_box, seconds_find, total_box=None) -> None:
    size = f" {shape[1]}x{shape[0]}" if shape is not None else ""
    print(f"{name}{size}: with boxes: keypoints in {row['in_box_annotated']}/{row['annotated']} annotated persons, "
          f"{row['in_box_all']}/{row['boxes']} boxes, PCK@{PCK_RATIO} {_ratio(row['pck_hits'], row['pck_points'])},"
          f" {1000 * seconds_box:.0f} ms/image ({1000 * (total_box or seconds_box) / max(row['boxes'], 1):.0f} ms/box)")
    print(f"{' ' * len(name + size)}  without boxes: {row['found']} persons found, covering "
          f"{row['cover_annotated']}/{row['annotated']} annotated and {row['cover_all']}/{row['boxes']} boxed persons, "
          f"PCK@{PCK_RATIO} {_ratio(row['pck_hits_found'], row['pck_points_found'])} (missed persons count as misses),"
          f" {1000 * seconds_find:.0f} ms/image")


def _ratio(hits: int, total: int) -> str:
    return f"{hits / total:.3f} ({hits}/{total} points)" if total else "n/a"


def _hits(detected: np.ndarray, reference: np.ndarray, mask: np.ndarray, threshold: float) -> int:
    distance = np.linalg.norm(detected[:, :2] - reference[:, :2], axis=1)
    return int(((distance <= threshold) & (detected[:, 2] > 0) & mask).sum())


def _openpose(path: Path, box_of_keypoints) -> list[tuple[list[float], np.ndarray]]:
    people = json.loads(path.read_text())["people"]
    out = []
    for person in people:
        flat = person.get("pose_keypoints_2d") or []
        if flat:
            points = np.array(flat, dtype=float).reshape(25, 3)
            box = box_of_keypoints(points.tolist())
            if box is not None:
                out.append((box, points))
    return out


def _reference_for(box, reference, iou) -> np.ndarray | None:
    """The OpenPose person whose keypoint box overlaps ``box`` most (IoU >= 0.3)."""
    scored = [(iou(box, ref_box), points) for ref_box, points in reference]
    scored = [s for s in scored if s[0] >= MATCH_IOU]
    return max(scored, key=lambda s: s[0])[1] if scored else None


def _greedy_match(found_boxes, boxes, iou) -> dict[int, int]:
    """Boxed person index -> found person index, greedily by IoU (>= 0.3)."""
    pairs = sorted(((iou(f, b), i, j) for j, f in enumerate(found_boxes) for i, b in enumerate(boxes) if b),
                   reverse=True)
    match, used = {}, set()
    for score, i, j in pairs:
        if score >= MATCH_IOU and i not in match and j not in used:
            match[i] = j
            used.add(j)
    return match


if __name__ == "__main__":
    raise SystemExit(main())
