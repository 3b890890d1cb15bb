"""The timeline of a video item without a window: frames, span edits at the current frame, undo, playback
(issue 16)."""

from __future__ import annotations

import numpy as np
import pytest

from contactlab.annotate.signature import Correspondence, PairAnnotation
from contactlab.io.store import Project
from contactlab.video.item import add_video_item
from contactlab.video.frames import write_video
from contactlab.workbench.commands import Workbench
from test_video import FRAMES, frame_level, numbered_frames, write_keypoints


@pytest.fixture
def bench(tmp_path):
    video = tmp_path / "clip.avi"
    write_video(video, numbered_frames(), fps=10)
    keypoints = write_keypoints(tmp_path / "kp", FRAMES)
    project = Project.create(tmp_path / "proj")
    item_id = add_video_item(project, "clip", video, keypoints)
    project.add_pair(item_id, PairAnnotation(0, 1, contact_class=2, correspondences=(Correspondence(3, 5),)))
    workbench = Workbench.create(project)
    workbench.session.open_item(item_id)
    yield workbench
    project.close()


def spans_of(bench):
    return [(s.start, s.end) for s in bench.timeline.spans]


def test_the_session_shows_the_current_frame_and_its_keypoints(bench):
    timeline, session = bench.timeline, bench.session
    assert timeline.active and timeline.count == FRAMES and session.frame == 0
    assert frame_level(session.item.image) == 0
    bench.run("jump_forward")
    bench.run("frame_forward")
    assert timeline.frame == 11 and session.frame == 11 and frame_level(session.item.image) == 11
    assert session.item.persons[0].keypoints[0][0] == 10.0 + 11  # that frame's OpenPose file
    bench.run("jump_forward")  # clamped to the last frame
    bench.run("frame_back")
    assert timeline.frame == 10


def test_set_start_and_end_make_a_span_and_every_edit_undoes(bench):
    timeline = bench.timeline
    timeline.seek(3)
    bench.run("span_start")
    assert timeline.mark == 3 and spans_of(bench) == []
    timeline.seek(6)
    bench.run("span_end")
    assert spans_of(bench) == [(3, 6)] and timeline.mark is None
    assert timeline.signature_here() == ((3, 5),)  # the pair's annotated region pairs
    timeline.seek(5)
    bench.run("span_end")  # inside the span: its end moves here
    assert spans_of(bench) == [(3, 5)]
    bench.run("copy_forward")
    assert spans_of(bench) == [(3, 6)] and timeline.frame == 6
    timeline.seek(9)
    bench.run("span_end")  # after the span, no mark: the span grows to here
    assert spans_of(bench) == [(3, 9)]
    assert bench.session.history.undo_text(bench.session.pair_key) == "span end at frame 9"
    for expected in ([(3, 6)], [(3, 5)], [(3, 6)], []):
        assert bench.run("undo")
        assert spans_of(bench) == expected
    bench.run("redo")
    assert spans_of(bench) == [(3, 6)]


def test_refused_span_edits_store_nothing(bench):
    timeline, session = bench.timeline, bench.session
    messages = []
    session.message.connect(lambda text, _ms: messages.append(text))
    timeline.seek(4)
    bench.run("span_remove")
    assert "no contact span covers frame 4" in messages[-1]
    bench.run("span_add")
    timeline.seek(6)
    bench.run("span_add")
    timeline.seek(3)
    bench.run("span_start")  # a mark
    timeline.seek(7)
    bench.run("span_end")
    assert "overlaps" in messages[-1]
    assert spans_of(bench) == [(4, 4), (6, 6)]


def test_playback_follows_the_clock_and_stops_at_the_end(tmp_path, bench):
    now = [0.0]
    timeline = bench.timeline
    timeline.clock = lambda: now[0]
    assert bench.run("play_pause") and timeline.playing
    now[0] = 0.35  # 10 fps: frame 3 is due
    assert timeline.tick() == 3
    now[0] = 5.0
    assert timeline.tick() == FRAMES - 1 and not timeline.playing


def test_each_frame_has_its_own_current_fit(bench):
    from contactlab.workbench.session import shown_fit

    project, pair_id = bench.session.project, bench.session.pair_key
    params = {"model": "anny", "version": "", "transl": [[0.0, 0.0, 3.0]], "global_orient": [[0.0, 0.0, 0.0]],
              "body_pose": [[[0.0, 0.0, 0.0]]], "shape": [[0.5]]}
    first = project.add_fit(pair_id, {0: params, 1: params}, {"frame": 2})
    kept = project.add_fit(pair_id, {0: params, 1: params}, {"frame": 2}, accepted=True)
    newer = project.add_fit(pair_id, {0: params, 1: params}, {"frame": 2})
    other = project.add_fit(pair_id, {0: params, 1: params}, {"frame": 3})
    assert project.current_fit(pair_id, 2).id == kept != first and newer
    assert project.current_fit(pair_id, 3).id == other
    assert project.current_fit(pair_id) is None  # a still image's fit: none of the frames' fits
    assert {k: f.id for k, f in project.frame_fits(pair_id).items()} == {2: kept, 3: other}
    assert shown_fit(project, pair_id, 4) is None


def test_a_video_damaged_since_it_was_added_is_said_once_naming_the_file(tmp_path, bench):
    session = bench.session
    video = tmp_path / "clip.avi"
    video.write_bytes(video.read_bytes()[:200])
    messages = []
    session.message.connect(lambda text, _ms: messages.append(text))
    session.open_item(session.item.item.id)
    assert not bench.timeline.active and session.frame is None
    assert len(messages) == 1 and str(video) in messages[0]
    assert not bench.run("frame_forward")
