"""``contactlab body ...``: the body model as files."""

from __future__ import annotations

import argparse

from contactlab.body import MODEL_NAMES
from contactlab.cli.model_files import add_trust_option, trust_model_files


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("body", help="export the body model")
    sub = parser.add_subparsers(dest="body_command", metavar="ACTION", required=True)
    export = sub.add_parser("export", help="write the neutral-pose body as PLY/OBJ/GLB")
    export.add_argument("out", help="output mesh file (.ply, .obj or .glb)")
    export.add_argument("--model", default="anny", choices=MODEL_NAMES)
    export.add_argument("--model-path", help="folder of the SMPL-X model files (for --model smplx)")
    add_trust_option(export)
    export.set_defaults(func=run_export)


def run_export(args: argparse.Namespace) -> int:
    import trimesh

    from contactlab.body import load_body_model
    from contactlab.atomic import atomic_path

    trust_model_files(args)
    model = load_body_model(args.model, model_path=args.model_path)
    mesh = trimesh.Trimesh(model.neutral_vertices(), model.faces, process=False)
    suffix = args.out.rsplit(".", 1)[-1].lower()
    with atomic_path(args.out) as tmp:
        mesh.export(tmp, file_type=suffix)
    print(f"wrote {args.out}: {model.num_vertices} vertices, {len(model.faces)} faces ({model.name})")
    return 0
