"""Attach detected keypoints to the persons an image already has, by box overlap."""

from __future__ import annotations

from contactlab.io.store import PersonIn

MIN_IOU = 0.3


def iou(a: list[float], b: list[float]) -> float:
    """Intersection over union of two ``[x1, y1, x2, y2]`` boxes."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def assign_ids(detections: list[PersonIn], existing: list[tuple[int, list[float] | None]]) -> None:
    """Give each detection the id of the existing person it overlaps most (greedy, IoU >= 0.3).

    ``existing`` holds (id, box) of the image's persons that have no keypoints
    yet; detections that match none get new ids after the largest one in use.
    Matched detections keep the existing box (``box`` set to None).
    """
    candidates = sorted(
        ((iou(det.box, box), d, pid) for d, det in enumerate(detections) if det.box
         for pid, box in existing if box),
        reverse=True,
    )
    taken_det, taken_person = set(), set()
    for score, d, pid in candidates:
        if score < MIN_IOU or d in taken_det or pid in taken_person:
            continue
        taken_det.add(d)
        taken_person.add(pid)
        detections[d].idx = pid
        detections[d].box = None
    next_id = max([pid for pid, _ in existing] + [-1]) + 1
    for d, det in enumerate(detections):
        if d not in taken_det:
            det.idx = next_id
            next_id += 1
