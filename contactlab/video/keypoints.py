"""Per-frame keypoints of a video item: a folder of OpenPose JSON files, one per frame.

Files are matched to frames in file-name order (OpenPose writes
``<video>_000000000000_keypoints.json`` ...); their number must equal the
video's frame count. Each file is read with the OpenPose importer's reader
when its frame is asked for, never all at once.
"""

from __future__ import annotations

import os
from pathlib import Path

from contactlab.errors import ContactLabError
from contactlab.io.formats.openpose import read_people
from contactlab.io.store import PersonIn


def keypoint_files(folder: str | os.PathLike, frame_count: int) -> list[Path]:
    """The OpenPose files of a video's frames, one per frame, in frame order."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ContactLabError("keypoint folder not found", file=folder)
    files = sorted(folder.glob("*.json"))
    if len(files) != frame_count:
        raise ContactLabError(f"{len(files)} keypoint files for a video of {frame_count} frames "
                              "(one OpenPose JSON per frame expected)", file=folder)
    return files


def frame_people(files: list[Path], frame: int) -> list[PersonIn]:
    """The persons (BODY_25 keypoints) detected in one frame."""
    if not 0 <= frame < len(files):
        raise ContactLabError(f"frame {frame} is outside the video (frames 0..{len(files) - 1})", field="frame")
    return read_people(files[frame])
