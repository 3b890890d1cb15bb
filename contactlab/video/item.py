"""A video item: an ordinary project item whose ``extra["video"]`` points at its frames.

``extra["video"] = {"source": PATH, "keypoints": PATH or None, "frames": N, "fps": F}``
(paths relative to the project folder, as an item's ``image``). The item's
``width``/``height`` are the frame size; its persons are the people of the
first keypoint file (person *k* is ``people[k]`` of every frame file).
Everything is checked before anything is written.
"""

from __future__ import annotations

import os
from pathlib import Path

from contactlab.errors import ContactLabError
from contactlab.io.formats.common import box_of_keypoints
from contactlab.video.frames import FrameSource, open_frames
from contactlab.video.keypoints import frame_people, keypoint_files

VIDEO_KEY = "video"


def add_video_item(project, name: str, source: str | os.PathLike,
                   keypoints: str | os.PathLike | None = None, extra: dict | None = None) -> int:
    """Add a video (file or frame folder) as item ``name``, with its per-frame keypoints; returns the item id.

    ``extra`` adds keys to the item's ``extra`` (a synthetic video's ground truth)."""
    if project.item_by_name(name) is not None:
        raise ContactLabError(f"an item named {name!r} exists already", file=project.location, field="name")
    with open_frames(source) as frames:
        count, width, height, fps = frames.count, frames.width, frames.height, frames.fps
    files = keypoint_files(keypoints, count) if keypoints is not None else []
    people = [frame_people(files, k) for k in range(len(files))]  # every file is read (and checked) up front
    first = people[0] if people else []
    video = {"source": project.relative_path(source), "frames": count, "fps": fps,
             "keypoints": project.relative_path(keypoints) if keypoints is not None else None}
    with project.edits():
        item_id = project.add_item(name, None, width, height, extra=(extra or {}) | {VIDEO_KEY: video})
        for person in first:
            points = person.keypoints
            project.add_person(item_id, box=box_of_keypoints(points) if points else None, keypoints=points,
                               layout=person.layout, source=person.source, idx=person.idx)
    return item_id


def item_video(project, item) -> dict:
    """The item's video entry, or an error when the item is a still image."""
    video = (item.extra or {}).get(VIDEO_KEY)
    if not isinstance(video, dict):
        raise ContactLabError(f"item {item.name!r} is not a video item", file=project.location, field="item")
    return video


def frame_count(project, item) -> int:
    return int(item_video(project, item)["frames"])


def video_frames(project, item, cache_size: int = 32) -> FrameSource:
    """The item's frames, read on demand; the file must still have the frame count it was added with."""
    video = item_video(project, item)
    frames = open_frames(project_file(project, video["source"]), cache_size)
    if frames.count != video["frames"]:
        frames.close()
        raise ContactLabError(f"the video has {frames.count} frames, the item was added with {video['frames']}",
                              file=frames.path)
    return frames


def video_keypoint_files(project, item) -> list[Path]:
    video = item_video(project, item)
    if not video.get("keypoints"):
        return []
    return keypoint_files(project_file(project, video["keypoints"]), video["frames"])


def project_file(project, relative: str) -> Path:
    """A path stored relative to the project folder, as the file system names it (no ``..`` left)."""
    return Path(os.path.normpath(Path(project.folder) / relative))
