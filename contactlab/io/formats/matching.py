"""Attach detected keypoints to the persons an image already has, by box overlap."""

from __future__ import annotations

from contactlab.io.store import PersonIn

MIN_IOU = 0.3
ExistingPerson = tuple[int, "list[float] | None", "list[list[float]] | None"]  # (id, box, keypoints)


def iou(a: list[float], b: list[float]) -> float:
    """Intersection over union of two ``[x1, y1, x2, y2]`` boxes."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def assign_ids(detections: list[PersonIn], existing: list[tuple[int, list[float] | None]],
               known: list[tuple[int, list[list[float]]]] = ()) -> None:
    """Give each detection the id of the existing person it overlaps most (greedy, IoU >= 0.3).

    ``known`` holds (id, keypoints) of the image's persons that have keypoints:
    a detection with the same keypoints is that person again (a re-import
    adds no one), and keeps its id.

    ``existing`` holds (id, box) of the image's persons that have no keypoints
    yet; detections that match none get new ids after the largest one in use.
    Matched detections keep the existing box (``box`` set to None).
    """
    taken_det, taken_person = set(), set()
    by_points = {_points_key(points): pid for pid, points in known}
    for d, det in enumerate(detections):
        pid = by_points.get(_points_key(det.keypoints)) if det.keypoints else None
        if pid is not None and pid not in taken_person:
            taken_det.add(d)
            taken_person.add(pid)
            det.idx = pid
            det.box = None
    candidates = sorted(
        ((iou(det.box, box), d, pid) for d, det in enumerate(detections) if det.box and d not in taken_det
         for pid, box in existing if box),
        reverse=True,
    )
    for score, d, pid in candidates:
        if score < MIN_IOU or d in taken_det or pid in taken_person:
            continue
        taken_det.add(d)
        taken_person.add(pid)
        detections[d].idx = pid
        detections[d].box = None
    next_id = max([pid for pid, _ in existing] + [pid for pid, _ in known] + [-1]) + 1
    for d, det in enumerate(detections):
        if d not in taken_det:
            det.idx = next_id
            next_id += 1


def _points_key(points: list[list[float]] | None) -> tuple | None:
    return None if points is None else tuple(round(float(v), 3) for row in points for v in row)


def match_existing(detections: list[PersonIn], existing: list[ExistingPerson]) -> None:
    """:func:`assign_ids` against the persons an image already has: those with the same keypoints
    are matched first (idempotent re-import), then those without keypoints by box overlap."""
    assign_ids(detections, [(pid, box if points is None else None) for pid, box, points in existing],
               [(pid, points) for pid, _, points in existing if points is not None])
