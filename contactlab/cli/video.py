"""``contactlab video add|info`` (video items) and ``contactlab span add|remove|list|copy|set|fit``
(a pair's contact spans over the frames, and their fits), for scripts; every edit is undoable from the history.

``span fit`` stores one fit per frame of the span (kind ``fit``, ``metrics["frame"]`` and ``metrics["span"]``
say which), all in one transaction once every frame is fitted."""

from __future__ import annotations

import argparse

from contactlab.cli.common import PROJECT_HELP, add_user_option, open_project
from contactlab.errors import ContactLabError


def register(subparsers: argparse._SubParsersAction) -> None:
    _register_video(subparsers)
    _register_span(subparsers)


def _register_video(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("video", help="add a video (file or frame folder) as an item, or describe one")
    sub = parser.add_subparsers(dest="video_command", metavar="ACTION", required=True)
    add = sub.add_parser("add", help="add a video item (frames read on demand, per-frame OpenPose keypoints)")
    add.add_argument("project", metavar="PROJECT", help=PROJECT_HELP)
    add.add_argument("name", metavar="NAME", help="item name")
    add.add_argument("source", metavar="VIDEO", help="video file, or folder of frame images")
    add.add_argument("--keypoints", metavar="FOLDER", help="folder of OpenPose JSON files, one per frame")
    add.set_defaults(func=run_video_add)
    info = sub.add_parser("info", help="frame count, size and rate of a video item")
    info.add_argument("project", metavar="PROJECT", help=PROJECT_HELP)
    info.add_argument("item", metavar="ITEM", help="item name")
    info.set_defaults(func=run_video_info)
    for action in (add, info):
        add_user_option(action)


def _register_span(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("span", help="contact spans of a pair in a video item (start, end, signature)")
    sub = parser.add_subparsers(dest="span_command", metavar="ACTION", required=True)
    add = sub.add_parser("add", help="add a span START..END (inclusive) with its signature")
    _pair_arguments(add)
    add.add_argument("start", metavar="START", type=int, help="first frame of contact")
    add.add_argument("end", metavar="END", type=int, help="last frame of contact")
    add.add_argument("--regions", metavar="A-B,...", help="signature as region pairs (default: the pair's "
                     "annotated region pairs)")
    add.set_defaults(func=run_span_add)
    remove = sub.add_parser("remove", help="remove the span covering FRAME")
    _pair_arguments(remove)
    remove.add_argument("frame", metavar="FRAME", type=int)
    remove.set_defaults(func=run_span_remove)
    listing = sub.add_parser("list", help="list the pair's spans")
    _pair_arguments(listing)
    listing.set_defaults(func=run_span_list)
    copy = sub.add_parser("copy", help="copy the signature at FROM to every frame up to TO (forward or back)")
    _pair_arguments(copy)
    copy.add_argument("source", metavar="FROM", type=int)
    copy.add_argument("target", metavar="TO", type=int)
    copy.set_defaults(func=run_span_copy)
    edit = sub.add_parser("set", help="set the signature at one FRAME of a span")
    _pair_arguments(edit)
    edit.add_argument("frame", metavar="FRAME", type=int)
    edit.add_argument("--regions", metavar="A-B,...", required=True, help="the frame's region pairs")
    edit.set_defaults(func=run_span_set)
    fit = sub.add_parser("fit", help="fit the span covering FRAME frame by frame (warm starts, temporal smoothness)")
    _pair_arguments(fit)
    fit.add_argument("frame", metavar="FRAME", type=int, help="a frame of the span to fit")
    fit.add_argument("--smoothness", type=float, default=None, help="weight of the temporal term "
                     "(default: contactlab.fit.temporal.DEFAULT_SMOOTHNESS; 0 turns it off)")
    fit.add_argument("--warm-steps", type=int, default=None, help="steps of each warm-started frame "
                     "(default: fit.temporal.WARM_STEPS; 0: the full schedule)")
    fit.add_argument("--refine", type=int, default=None, metavar="STEPS", help="after the frames, smooth the span "
                     "and refine all its frames together for STEPS steps (keypoints, contact and the joints' "
                     "acceleration; default: fit.temporal.REFINE_STEPS; 0: frame by frame only)")
    fit.set_defaults(func=run_span_fit)
    for action in sub.choices.values():
        add_user_option(action)


def _pair_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("project", metavar="PROJECT", help=PROJECT_HELP)
    parser.add_argument("item", metavar="ITEM", help="video item name")
    parser.add_argument("person_a", metavar="A", type=int, help="id of person A")
    parser.add_argument("person_b", metavar="B", type=int, help="id of person B")


def run_video_add(args: argparse.Namespace) -> int:
    from contactlab.video.item import add_video_item, item_video

    with open_project(args.project) as project:
        item_id = add_video_item(project, args.name, args.source, args.keypoints)
        video = item_video(project, project.item(item_id))
        persons = len(project.persons(item_id))
    print(f"added video item {args.name!r}: {video['frames']} frames at {video['fps']:g} fps, {persons} person(s)")
    return 0


def run_video_info(args: argparse.Namespace) -> int:
    from contactlab.cli.pair import item_named
    from contactlab.video.item import item_video, video_frames

    with open_project(args.project) as project:
        item = item_named(project, args.item)
        video = item_video(project, item)
        with video_frames(project, item) as frames:
            print(f"{item.name}: {frames.path}, {frames.count} frames, {frames.width}x{frames.height}, "
                  f"{frames.fps:g} fps, keypoints {video.get('keypoints') or 'none'}")
    return 0


def _open_pair(project, args):
    from contactlab.cli.pair import item_named
    from contactlab.io.pairing import find_pair

    item = item_named(project, args.item)
    pair = find_pair(project, item, args.person_a, args.person_b)
    if pair is None:
        raise ContactLabError(f"no pair of persons {args.person_a} and {args.person_b} in {args.item!r}",
                              file=project.location, field="A")
    return pair


def _edit_spans(args: argparse.Namespace, change) -> int:
    from contactlab.video.spans import pair_spans, save_spans

    with open_project(args.project) as project:
        pair = _open_pair(project, args)
        spans = change(pair, pair_spans(pair))
        save_spans(project, pair, spans)
    _print_spans(spans)
    return 0


def run_span_add(args: argparse.Namespace) -> int:
    from contactlab.video.spans import add_span, parse_regions

    def change(pair, spans):
        signature = parse_regions(args.regions) if args.regions else pair.annotation.region_pairs()
        return add_span(spans, args.start, args.end, signature)

    return _edit_spans(args, change)


def run_span_remove(args: argparse.Namespace) -> int:
    from contactlab.video.spans import remove_span

    return _edit_spans(args, lambda pair, spans: remove_span(spans, args.frame))


def run_span_copy(args: argparse.Namespace) -> int:
    from contactlab.video.spans import copy_signature

    return _edit_spans(args, lambda pair, spans: copy_signature(spans, args.source, args.target))


def run_span_set(args: argparse.Namespace) -> int:
    from contactlab.video.spans import parse_regions, set_frame_signature

    return _edit_spans(args, lambda pair, spans: set_frame_signature(spans, args.frame, parse_regions(args.regions)))


def run_span_fit(args: argparse.Namespace) -> int:
    from contactlab.body import load_body_model
    from contactlab.fit.temporal import DEFAULT_SMOOTHNESS, fit_pair_span, joint_acceleration

    smoothness = DEFAULT_SMOOTHNESS if args.smoothness is None else args.smoothness
    if smoothness < 0:
        raise ContactLabError(f"--smoothness must be >= 0, got {smoothness}", field="--smoothness")
    if args.refine is not None and args.refine < 0:
        raise ContactLabError(f"--refine must be >= 0, got {args.refine}", field="--refine")
    with open_project(args.project) as project:
        pair = _open_pair(project, args)
        first = pair_span_start(pair, args.frame)  # no span there: said before the model loads
        model = load_body_model(project.body_model)
        span, results, seconds = fit_pair_span(
            project, pair, args.frame, model, smoothness=smoothness, warm_steps=args.warm_steps, refine=args.refine,
            progress=lambda k, r: print(f"frame {first + k}: {r.iterations} steps, {r.reason}"))
        acceleration = joint_acceleration(model, [r.params for r in results])
    refined = results[0].metrics.get("refined")
    how = f", the span refined together ({refined:g} steps)" if refined else ""
    print(f"fitted frames {span.start}..{span.end}{how}: {seconds:.2f} s per frame, "
          f"joint acceleration {acceleration * 1000:.1f} mm/frame^2")
    return 0


def pair_span_start(pair, frame: int) -> int:
    from contactlab.video.spans import pair_spans, span_at

    return span_at(pair_spans(pair), frame, required=True).start


def run_span_list(args: argparse.Namespace) -> int:
    from contactlab.video.spans import pair_spans

    with open_project(args.project) as project:
        spans = pair_spans(_open_pair(project, args))
    _print_spans(spans)
    return 0


def _print_spans(spans) -> None:
    for span in spans:
        regions = ",".join(f"{a}-{b}" for a, b in span.signature) or "-"
        edited = f", {len(span.frames)} frame(s) with their own signature" if span.frames else ""
        print(f"frames {span.start}..{span.end} ({span.end - span.start + 1}): {regions}{edited}")
    print(f"{len(spans)} span(s)")
