"""Video items: frames on demand, per-frame keypoints, contact spans (issue 16)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contactlab.cli import main
from contactlab.errors import ContactLabError
from contactlab.io.store import Project
from contactlab.video.frames import FrameFolder, open_frames, write_video

FRAMES = 12


def numbered_frames(count: int = FRAMES, size=(48, 64)):
    """Frames whose mean grey level encodes their index (20 levels apart: survives lossy codecs)."""
    return [np.full((*size, 3), 10 + 20 * k, np.uint8) for k in range(count)]


def frame_level(image: np.ndarray) -> int:
    return round((float(image.mean()) - 10) / 20)


@pytest.fixture
def video(tmp_path):
    path = tmp_path / "clip.avi"
    write_video(path, numbered_frames(), fps=10)
    return path


def write_keypoints(folder, count: int, people: int = 2):
    folder.mkdir()
    for k in range(count):
        persons = [{"pose_keypoints_2d": [10.0 + p * 20 + k, 10.0, 0.9] * 25} for p in range(people)]
        (folder / f"clip_{k:012d}_keypoints.json").write_text(json.dumps({"version": 1.3, "people": persons}))
    return folder


def test_video_frames_are_read_on_demand_in_any_order(video):
    with open_frames(video, cache_size=3) as frames:
        assert (frames.count, frames.width, frames.height) == (FRAMES, 64, 48)
        order = [0, 1, 2, 7, 3, 11, 5, 5, 6, 4]
        assert [frame_level(frames.frame(k)) for k in order] == order
        assert frames.cached() == 3


@pytest.mark.parametrize("cache_size", [1, 4, 32])
def test_stepping_back_and_skipping_ahead_give_the_right_frames(video, cache_size):
    with open_frames(video, cache_size=cache_size) as frames:
        back = list(range(FRAMES - 1, -1, -1))
        assert [frame_level(frames.frame(k)) for k in back] == back
        ahead = [0, 3, 4, 9, 11]
        assert [frame_level(frames.frame(k)) for k in ahead] == ahead
        assert frames.cached() <= cache_size


def moving_frames(count: int, size=(72, 96)):
    """A slowly moving gradient: the encoder makes groups of pictures (keyframes every few frames)."""
    x = np.linspace(0, 255, size[1], dtype=np.float32)[None, :]
    y = np.linspace(0, 255, size[0], dtype=np.float32)[:, None]
    return [np.stack([(x + 3 * k) % 256 + 0 * y, (y + 5 * k) % 256 + 0 * x, (x + y) / 2 % 256], -1).astype(np.uint8)
            for k in range(count)]


def test_jumps_seek_to_the_keyframe_before_and_give_the_frames_of_a_sequential_read(tmp_path):
    import random

    path = tmp_path / "long.mp4"
    write_video(path, moving_frames(60), fps=25)
    with open_frames(path, cache_size=60) as frames:
        sequential = [frames.frame(k).copy() for k in range(60)]
    with open_frames(path, cache_size=4) as frames:
        keys = frames._keys
        assert 2 < len(keys) < 30 and keys[0] == 0  # groups of pictures: a seek lands on their keyframe
        assert all(frames.keyframe_before(k) == max(key for key in keys if key <= k) for k in range(60))
        order = random.Random(1).sample(range(60), 60) + [59, 58, 57, 30, 31, 45, 44, 2]
        assert all(np.array_equal(frames.frame(k), sequential[k]) for k in order)
        assert frames.cached() <= 4


@pytest.mark.parametrize("decoded_size", [0, 5])
def test_frames_decoded_on_the_way_to_a_jump_serve_the_steps_back_without_a_seek(tmp_path, decoded_size):
    import random

    from contactlab.video.frames import VideoFile

    path = tmp_path / "long.mp4"
    write_video(path, moving_frames(60), fps=25)
    with open_frames(path, cache_size=60) as frames:
        sequential = [frames.frame(k).copy() for k in range(60)]
    with VideoFile(path, cache_size=2, decoded_size=decoded_size) as frames:
        seeks = []
        seek = frames._seek
        frames._seek = lambda key: (seeks.append(key), seek(key))
        keys = frames._keys + [frames.count]
        key = next(k for k, after in zip(keys, keys[1:]) if after - k > 3)  # a group of pictures of 4 or more
        target = key + 3
        assert np.array_equal(frames.frame(target), sequential[target])
        seeks.clear()
        back = list(range(target - 1, max(key, target - 1 - decoded_size) - 1, -1))
        assert all(np.array_equal(frames.frame(k), sequential[k]) for k in back)
        assert (seeks == []) == (decoded_size >= len(back) > 0)  # kept decoded: no seek; none kept: seeks
        assert frames.decoded() <= decoded_size and frames.cached() <= 2
        order = random.Random(2).sample(range(60), 60)
        assert all(np.array_equal(frames.frame(k), sequential[k]) for k in order)
        assert frames.decoded() <= decoded_size


def _until(condition, seconds: float = 10.0) -> bool:
    import time

    end = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > end:
            return False
        time.sleep(0.005)
    return True


def test_read_ahead_gives_the_frames_of_a_direct_decode_and_decodes_the_next_ones_in_its_thread(tmp_path):
    import random

    from contactlab.video.frames import AHEAD, CONVERTED_AHEAD, DECODED, ReadAhead, VideoFile

    path = tmp_path / "long.mp4"
    write_video(path, moving_frames(60), fps=25)
    with open_frames(path, cache_size=60) as frames:
        sequential = [frames.frame(k).copy() for k in range(60)]
    with ReadAhead(VideoFile(path, cache_size=12)) as frames:
        assert np.array_equal(frames.frame(20), sequential[20])
        # forward: the next frames come converted, the ones after decoded, before they are asked for
        assert _until(lambda: frames.has(20 + CONVERTED_AHEAD) and frames.source.prepared(20 + AHEAD))
        assert not frames.has(20 + CONVERTED_AHEAD + 1)
        assert np.array_equal(frames.frame(21), sequential[21])
        assert frames.read_ahead >= AHEAD
        assert np.array_equal(frames.frame(19), sequential[19])  # a step back reads ahead backwards
        assert _until(lambda: frames.has(17))
        rng = random.Random(3)
        plan = list(range(60)) + list(range(59, -1, -1)) + [rng.randrange(60) for _ in range(60)]
        plan += [min(59, max(0, 30 + rng.randint(-8, 8))) for _ in range(40)]
        for k in plan:
            assert np.array_equal(frames.frame(k), sequential[k]), k
            assert frames.cached() <= 12 and frames.decoded() <= DECODED
        thread = frames._thread
    assert not thread.is_alive()  # closing stops the thread


def test_read_ahead_reads_nothing_after_a_long_jump_and_keeps_memory_bounded(tmp_path):
    from contactlab.video.frames import AHEAD, ReadAhead, VideoFile

    path = tmp_path / "long.mp4"
    write_video(path, moving_frames(200, size=(36, 48)), fps=25)
    with ReadAhead(VideoFile(path, cache_size=6, decoded_size=10)) as frames:
        frames.frame(0)
        assert _until(lambda: frames.has(1))
        frames.frame(150)  # a jump: the next request may be anywhere
        assert _until(lambda: frames._wanted is None)
        done = frames.read_ahead
        frames.frame(60)
        assert _until(lambda: frames._wanted is None) and frames.read_ahead == done
        assert frames.ahead == min(AHEAD, 6 - 2)  # ahead stays below the RGB cache
        for k in range(200):
            frames.frame(k)
            assert frames.cached() <= 6 and frames.decoded() <= 10
        with pytest.raises(ContactLabError, match="outside the video") as error:
            frames.frame(200)
        assert error.value.file == str(path)


def test_frame_folder_reads_frames_in_name_order(tmp_path):
    import cv2

    folder = tmp_path / "frames"
    folder.mkdir()
    for k, image in enumerate(numbered_frames(5)):
        cv2.imwrite(str(folder / f"{k:06d}.png"), image)
    with FrameFolder(folder) as frames:
        assert frames.count == 5
        assert [frame_level(frames.frame(k)) for k in (4, 0, 2)] == [4, 0, 2]


@pytest.mark.parametrize("damage", ["garbage", "truncated", "missing"])
def test_unreadable_or_truncated_video_is_one_clear_error(tmp_path, video, damage):
    path = tmp_path / "bad.avi"
    if damage == "garbage":
        path.write_bytes(b"not a video at all" * 100)
    elif damage == "truncated":
        path.write_bytes(video.read_bytes()[: video.stat().st_size // 2])
    with pytest.raises(ContactLabError) as error:
        open_frames(path)
    assert error.value.file == str(path)


def test_frame_outside_the_video_names_the_file(video):
    with open_frames(video) as frames:
        with pytest.raises(ContactLabError, match="outside the video") as error:
            frames.frame(FRAMES)
        assert error.value.file == str(video)
        with pytest.raises(ContactLabError, match="outside"):
            frames.check_span(3, FRAMES + 4)


def test_video_item_with_keypoints(tmp_path, video):
    from contactlab.video.item import add_video_item, video_frames, video_keypoint_files
    from contactlab.video.keypoints import frame_people

    keypoints = write_keypoints(tmp_path / "kp", FRAMES)
    with Project.create(tmp_path / "proj") as project:
        item_id = add_video_item(project, "clip", video, keypoints)
        item = project.item(item_id)
        assert (item.width, item.height) == (64, 48)
        assert [p.idx for p in project.persons(item_id)] == [0, 1]
        files = video_keypoint_files(project, item)
        assert frame_people(files, 7)[1].keypoints[0][0] == 37.0
        with video_frames(project, item) as frames:
            assert frame_level(frames.frame(9)) == 9


def test_keypoint_count_that_disagrees_with_the_video_writes_nothing(tmp_path, video):
    from contactlab.video.item import add_video_item

    keypoints = write_keypoints(tmp_path / "kp", FRAMES - 1)
    with Project.create(tmp_path / "proj") as project:
        with pytest.raises(ContactLabError, match="11 keypoint files for a video of 12") as error:
            add_video_item(project, "clip", video, keypoints)
        assert error.value.file == str(keypoints)
        assert project.items() == []


# ------------------------------------------------------------------ spans


def test_span_edits_copy_forward_and_back():
    from contactlab.video.spans import add_span, copy_signature, set_frame_signature, signature_at

    spans = add_span([], 3, 5, [(1, 2)])
    spans = add_span(spans, 8, 9, [(4, 4)])
    with pytest.raises(ContactLabError, match="overlaps"):
        add_span(spans, 5, 6, [(0, 0)])
    spans = set_frame_signature(spans, 5, [(1, 2), (3, 3)])
    spans = copy_signature(spans, 5, 7)  # forward: the span grows to frame 7 with frame 5's signature
    assert (spans[0].start, spans[0].end) == (3, 7)
    assert [signature_at(spans, f) for f in (3, 6, 7)] == [((1, 2),), ((1, 2), (3, 3)), ((1, 2), (3, 3))]
    spans = copy_signature(spans, 3, 1)  # back
    assert spans[0].start == 1 and signature_at(spans, 1) == ((1, 2),)
    assert signature_at(spans, 0) == ()
    with pytest.raises(ContactLabError, match="overlaps"):
        copy_signature(spans, 7, 8)


def run(*args) -> int:
    return main([str(a) for a in args])


def test_span_commands_store_undoable_spans(tmp_path, video, capsys):
    from contactlab.video.spans import pair_spans

    keypoints = write_keypoints(tmp_path / "kp", FRAMES)
    project_dir = tmp_path / "proj"
    Project.create(project_dir).close()
    assert run("video", "add", project_dir, "clip", video, "--keypoints", keypoints) == 0
    assert run("pair", "add", project_dir, "clip", 0, 1, "--class", 2) == 0
    assert run("span", "add", project_dir, "clip", 0, 1, 2, 4, "--regions", "3-5,7-9") == 0
    assert run("span", "copy", project_dir, "clip", 0, 1, 4, 6) == 0
    assert run("span", "add", project_dir, "clip", 0, 1, 9, 11, "--regions", "1-1") == 0
    capsys.readouterr()
    assert run("span", "list", project_dir, "clip", 0, 1) == 0
    out = capsys.readouterr().out
    assert "frames 2..6 (5): 3-5,7-9" in out and "frames 9..11 (3): 1-1" in out and "2 span(s)" in out

    assert run("span", "add", project_dir, "clip", 0, 1, FRAMES, FRAMES + 2) == 1  # outside the video
    err = capsys.readouterr().err
    assert "outside the video (frames 0..11)" in err and "clip.avi" in err and len(err.splitlines()) == 1
    with Project.open(project_dir) as project:
        pair = project.pairs()[0]
        assert [(s.start, s.end) for s in pair_spans(pair)] == [(2, 6), (9, 11)]
        done, _ = project.undo_stack(pair.id)
        project.revert(done[-1])  # undo the second add
        assert [(s.start, s.end) for s in pair_spans(project.pair(pair.id))] == [(2, 6)]
        project.revert(project.undo_stack(pair.id)[0][-1])  # undo the copy
        assert [(s.start, s.end) for s in pair_spans(project.pair(pair.id))] == [(2, 4)]


def test_span_on_a_still_image_is_refused(tmp_path):
    from contactlab.annotate.signature import PairAnnotation
    from contactlab.video.spans import add_span, save_spans

    with Project.create(tmp_path / "proj") as project:
        item_id = project.add_item("photo", None, 10, 10)
        project.add_person(item_id)
        project.add_person(item_id)
        pair_id = project.add_pair(item_id, PairAnnotation(0, 1))
        with pytest.raises(ContactLabError, match="not a video item"):
            save_spans(project, project.pair(pair_id), add_span([], 0, 1, []))


# ------------------------------------------------------------------ synthetic videos


def test_synth_video_stores_the_ground_truth_span_and_signatures(tmp_path, capsys):
    from contactlab.synth.video import approach_profile
    from contactlab.video.item import video_frames, video_keypoint_files
    from contactlab.video.keypoints import frame_people
    from contactlab.video.spans import pair_spans, signature_at

    project_dir = tmp_path / "proj"
    assert run("synth", project_dir, "--video", "--frames", 7, "--scenes", 1, "--kinds", "handshake") == 0
    with Project.open(project_dir) as project:
        item = project.item_by_name("synth_handshake_0_video")
        truth = item.extra["synthetic"]
        offsets = np.asarray(truth["offsets"])
        assert offsets.shape == (7, 3)
        profile = approach_profile(7)
        assert np.allclose(np.linalg.norm(offsets, axis=1), 0.4 * profile)
        pair = project.pairs(item.id)[0]
        spans = pair_spans(pair)
        assert len(spans) == 1 and [spans[0].start, spans[0].end] == truth["span"]
        # contact exactly where B is at its contact pose, none where it is 40 cm away
        assert all(signature_at(spans, k) for k in np.flatnonzero(profile == 0))
        assert not signature_at(spans, 0) and not signature_at(spans, 6)
        assert list(signature_at(spans, 3)) == pair.annotation.region_pairs()  # the scene's own signature
        assert project.reference_fit(pair.id) is not None
        with video_frames(project, item) as frames:
            assert frames.count == 7 and frames.frame(3).std() > 5  # rendered, not blank
        assert len(frame_people(video_keypoint_files(project, item), 6)) == 2
    assert run("synth", project_dir, "--video", "--frames", 7, "--scenes", 1, "--kinds", "handshake") == 0
    assert "1 already present" in capsys.readouterr().out


def test_evaluate_scores_each_frames_current_fit(tmp_path, capsys):
    project_dir = tmp_path / "proj"
    assert run("synth", project_dir, "--video", "--frames", 7, "--scenes", 1, "--kinds", "handshake") == 0
    with Project.open(project_dir) as project:
        pair = project.pairs()[0]
        for frame in (2, 3):  # the frames' ground truth stored as their fits: a perfect fit of each frame
            truth = project.reference_fit(pair.id, frame)
            project.add_fit(pair.id, truth.params, {"frame": frame})
        assert project.current_fit(pair.id) is None and set(project.frame_fits(pair.id)) == {2, 3}
    out = tmp_path / "scores.json"
    assert run("evaluate", project_dir, "--json", out) == 0
    scores = json.loads(out.read_text())["per_pair"]
    assert set(scores) == {"synth_handshake_0_video_0 frame 2", "synth_handshake_0_video_0 frame 3"}
    for entry in scores.values():
        assert max(entry["mpjpe_mm"]) < 1e-3  # against that frame's reference, not another frame's
        assert entry["pcc"]["0.05"] == 100.0  # the frame's own signature is met by its ground truth


@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_video_add_of_a_bad_video_is_one_line_naming_it_and_writes_nothing(tmp_path, video, damage, capsys):
    path = tmp_path / "bad.mp4"
    path.write_bytes(b"not a video at all" * 100 if damage == "garbage" else video.read_bytes()[:300])
    project_dir = tmp_path / "proj"
    Project.create(project_dir).close()
    assert run("video", "add", project_dir, "bad", path) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and str(path) in err
    with Project.open(project_dir) as project:
        assert project.items() == []


def test_refit_of_the_current_frame_is_kept_as_that_frames_fit(tmp_path, anny):
    from fit_scene import short_config

    from contactlab.annotate.regions import load_region_scheme
    from contactlab.workbench.commands import Workbench

    project_dir = tmp_path / "proj"
    assert run("synth", project_dir, "--video", "--frames", 7, "--scenes", 1, "--kinds", "handshake") == 0
    with Project.open(project_dir) as project:
        bench = Workbench.create(project, config=short_config())
        session, timeline, live = bench.session, bench.timeline, bench.live
        session.set_model(anny, load_region_scheme("anny"))
        session.open_item(project.items()[0].id)
        pair = session.pair_key
        import time

        from contactlab.workbench.session import shown_frame_fits

        ahead = [fit.id for fit in shown_frame_fits(project, pair, 7).values()]
        assert len(ahead) == 7  # every frame has its reference bodies: posed ahead in a thread
        deadline = time.monotonic() + 60
        while not set(ahead) <= set(session._posed) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert set(ahead) <= set(session._posed)
        timeline.seek(3)
        reference = session.bodies
        finished = []
        live.finished.connect(finished.append)
        assert bench.run("refit")
        assert live.live_fit.wait(lambda: bool(finished))
        assert bench.run("keep_fit")
        fit = project.current_fit(pair, 3)
        assert fit is not None and fit.metrics["frame"] == 3 and project.current_fit(pair) is None
        assert not np.allclose(session.bodies[1], reference[1])  # the scene shows frame 3's fit now
        assert live.text == f"showing the stored fit {fit.id} of frame 3 (kept)"  # the frame's, not the pair's
        bench.review.set_active(True)  # review mode: that frame's fit, keypoints and signature
        assert bench.review.views["after"].label == f"fit {fit.id} (kept)"
        assert bench.review.views["before"].label == "start from keypoints"
        timeline.seek(4)
        assert project.current_fit(pair, 4) is None  # other frames keep their reference bodies
        assert live.text == "showing the reference bodies of frame 4 (no fit yet)"
        frame_4 = project.reference_fit(pair, 4)
        assert bench.review.views["after"].label == f"reference bodies (fit {frame_4.id})"
        shown_a = next(p for p in session.item.persons if p.idx == project.pair(pair).annotation.person_a)
        assert np.allclose(bench.review.views["after"].keypoints[0][1], shown_a.keypoints)  # frame 4's keypoints
        bench.review.set_active(False)
        assert bench.run("undo") and project.current_fit(pair, 3) is None
        live.shutdown()


def test_the_windows_span_fit_fits_and_refines_the_span_at_the_current_frame(tmp_path, anny):
    from contactlab.annotate.regions import load_region_scheme
    from contactlab.video.spans import Span, pair_spans
    from contactlab.workbench.commands import Workbench

    project_dir = tmp_path / "proj"
    assert run("synth", project_dir, "--video", "--frames", 7, "--scenes", 1, "--kinds", "handshake") == 0
    with Project.open(project_dir) as project:
        pair = project.pairs()[0]
        span = pair_spans(pair)[0]
        # three frames: enough for the refinement, short for a test
        project.set_pair_extra(pair.id, "spans", [Span(span.start, span.start + 2, span.signature).to_dict()])
        bench = Workbench.create(project)
        session, timeline = bench.session, bench.timeline
        session.set_model(anny, load_region_scheme("anny"))
        session.open_item(pair.item_id)
        messages = []
        session.message.connect(lambda text, _ms: messages.append(text))
        timeline.seek(0 if span.start > 0 else 6)
        assert timeline.span_fit_job() is None and "no contact span" in messages[-1]  # outside every span
        timeline.seek(span.start + 1)
        reference = session.bodies[1].copy()
        work, done = timeline.span_fit_job()
        text = done(work())  # the window runs work in a thread, done on its own
        assert text.startswith(f"fitted frames {span.start}..{span.start + 2}, refined together")
        fits = project.frame_fits(pair.id)
        assert sorted(fits) == [span.start, span.start + 1, span.start + 2]
        assert all(f.metrics["refined"] > 0 and f.metrics["span"] == [span.start, span.start + 2]
                   for f in fits.values())
        assert not np.allclose(session.bodies[1], reference)  # the scene shows the frame's new fit
        bench.live.shutdown()
