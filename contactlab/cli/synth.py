"""``contactlab synth PROJECT --scenes N --seed S [--video --frames T]``: synthetic scenes (or videos) with ground truth."""

from __future__ import annotations

import argparse
import time


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "synth", help="write synthetic two-person scenes with ground-truth contact into a project")
    parser.add_argument("project", help="project folder or postgresql://host/db (created if missing)")
    parser.add_argument("--scenes", type=int, default=6, help="number of scenes (cycling through the kinds)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first scene; scene i uses seed + i")
    parser.add_argument("--kinds", help="comma-separated kinds (default: all)")
    parser.add_argument("--video", action="store_true", help="write each scene as a video item (approach, touch, "
                        "release) with the ground-truth span and signature per frame")
    parser.add_argument("--frames", type=int, default=24, help="frames per video (with --video, at least 3)")
    parser.set_defaults(func=run)


def _kinds(text: str | None) -> list[str]:
    from contactlab.errors import ContactLabError
    from contactlab.synth.kinds import KINDS

    if not text:
        return list(KINDS)
    kinds = [k.strip() for k in text.split(",") if k.strip()]
    unknown = [k for k in kinds if k not in KINDS]
    if unknown or not kinds:
        raise ContactLabError(f"unknown scene kind(s) {', '.join(unknown) or text!r}; known: {', '.join(KINDS)}",
                              field="--kinds")
    return kinds


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from contactlab.annotate.regions import load_region_scheme
    from contactlab.body import load_body_model
    from contactlab.errors import ContactLabError
    from contactlab.cli.common import open_project
    from contactlab.synth.project import write_scene
    from contactlab.synth.scene import generate_scene, scene_name

    if args.scenes < 1:
        raise ContactLabError(f"--scenes must be at least 1, got {args.scenes}", field="--scenes")
    if args.video and args.frames < 3:
        raise ContactLabError(f"--frames must be at least 3, got {args.frames}", field="--frames")
    kinds = _kinds(args.kinds)
    project = open_project(args.project, create=True, body_model="anny")
    if project.body_model != "anny":
        raise ContactLabError(f"synthetic scenes use the anny body model; this project uses {project.body_model!r}",
                              file=args.project)
    model = load_body_model("anny")
    scheme = load_region_scheme("anny")
    written, skipped, start = 0, 0, time.monotonic()
    try:
        for index in tqdm(range(args.scenes), desc="synth", unit="scene"):
            kind, seed = kinds[index % len(kinds)], args.seed + index
            name = scene_name(kind, seed) + ("_video" if args.video else "")
            if project.item_by_name(name) is not None:
                skipped += 1
                continue
            if args.video:
                from contactlab.synth.video import generate_video_scene, write_video_scene

                scene = generate_scene(model, kind, seed, scheme=scheme, render=False)
                write_video_scene(project, generate_video_scene(model, scene, args.frames, scheme=scheme))
            else:
                write_scene(project, generate_scene(model, kind, seed, scheme=scheme))
            written += 1
    finally:
        project.close()
    seconds = (time.monotonic() - start) / max(1, written)
    note = f", {skipped} already present" if skipped else ""
    print(f"wrote {written} synthetic scene(s) into {args.project}{note} ({seconds:.1f} s per scene)")
    return 0
