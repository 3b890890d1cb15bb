"""Team commands: ``migrate`` (copy a project between a folder and a server), ``assign``, ``agreement``, ``adjudicate``."""

from __future__ import annotations

import argparse

from contactlab.cli.common import PROJECT_HELP, open_project, project_location


def register(subparsers: argparse._SubParsersAction) -> None:
    migrate = subparsers.add_parser(
        "migrate", help="copy a project losslessly to a new folder or server database (either direction)")
    migrate.add_argument("source", metavar="SRC", help=PROJECT_HELP)
    migrate.add_argument("target", metavar="DST", help="new project folder, or an empty postgresql://host/db")
    migrate.set_defaults(func=run_migrate)

    assign = subparsers.add_parser("assign", help="share the unassigned items among annotators (some twice, for agreement)")
    assign.add_argument("project", metavar="PROJECT", help=PROJECT_HELP)
    assign.add_argument("--annotators", required=True, metavar="A,B,C", help="comma-separated annotator names")
    assign.add_argument("--overlap", type=float, default=0.1,
                        help="share of the items also given to a second annotator (default 0.1)")
    assign.add_argument("--seed", type=int, default=0, help="seed of the shuffle (default 0)")
    assign.set_defaults(func=run_assign)

    agreement = subparsers.add_parser("agreement", help="how far annotators agree on the double-annotated pairs")
    agreement.add_argument("project", metavar="PROJECT", help=PROJECT_HELP)
    agreement.add_argument("--json", metavar="OUT", help="also write every figure (per pair too) as JSON")
    agreement.add_argument("--tolerance", type=float, default=0.05, metavar="M",
                           help="surface distance within which two facets match, in metres (default 0.05)")
    agreement.set_defaults(func=run_agreement)

    adjudicate = subparsers.add_parser("adjudicate", help="settle a double-annotated pair")
    adjudicate.add_argument("project", metavar="PROJECT", help=PROJECT_HELP)
    adjudicate.add_argument("--pair", type=int, required=True, metavar="ID", help="pair id (see agreement --json)")
    adjudicate.add_argument("--decision", required=True, choices=["first", "second", "merge", "send-back"],
                            help="keep the first annotator's, take the second's, merge both, or send both back")
    adjudicate.add_argument("--comment", default="", help="review comment")
    adjudicate.set_defaults(func=run_adjudicate)


def run_migrate(args: argparse.Namespace) -> int:
    from contactlab.cli.project import remove_new_project
    from contactlab.io.store import Project
    from contactlab.io.store.copying import copy_project

    target_location = project_location(args.target)
    with open_project(args.source) as source:
        target = Project.create(target_location, source.body_model, actor=source.actor)  # refuses an existing one
        try:
            counts = copy_project(source, target)
        except BaseException:
            target.close()
            remove_new_project(target_location)
            raise
        target.close()
    shown = ", ".join(f"{count} {table}" for table, count in counts.items() if table != "meta")
    print(f"copied {args.source} to {args.target}: {shown}")
    return 0


def run_assign(args: argparse.Namespace) -> int:
    from contactlab.io.store.team import assign, parse_annotators

    annotators = parse_annotators(args.annotators)
    with open_project(args.project) as project:
        counts = assign(project, annotators, args.overlap, args.seed)
    per = ", ".join(f"{name} {counts[name]}" for name in annotators)
    print(f"assigned {counts['items']} item(s) of {args.project} to {len(annotators)} annotator(s), "
          f"{counts['double']} double-annotated: {per}")
    return 0


def agreement_of_project(project, tolerance: float) -> dict:
    """The agreement report of a project's double-annotated pairs (facets matched on its body model's surface)."""
    from contactlab.annotate.agreement import SurfaceDistances, agreement_report
    from contactlab.io.store.team import double_annotated

    doubles = double_annotated(project)
    names = project.item_names()
    needs_surface = any(c.face_a is not None for d in doubles for c in d.first_annotation.correspondences)
    distances = SurfaceDistances.for_body_model(project.body_model, tolerance) if needs_surface else None
    return agreement_report(
        ((d.first, d.first_annotation, d.second, d.second_annotation,
          {"pair_id": d.pair.id, "item": names.get(d.pair.item_id, "")}) for d in doubles), distances)


def run_agreement(args: argparse.Namespace) -> int:
    from contactlab.atomic import write_json_atomic

    with open_project(args.project) as project:
        report = agreement_of_project(project, args.tolerance)
    _print_agreement(report)
    if args.json:
        write_json_atomic(args.json, report, indent=1)
        print(f"wrote {args.json}")
    return 0


def _line(name: str, figures: dict) -> str:
    if not figures.get("pairs"):
        return f"{name:16s} {0:6d} pairs"
    regions = figures["regions"]
    text = (f"{name:16s} {figures['pairs']:6d} pairs  class kappa {figures['contact_class']['kappa']:6.3f}  "
            + "  ".join(f"{k}: F1 {regions[k]['f1']:.3f} IoU {regions[k]['iou']:.3f} kappa {regions[k]['kappa']:.3f}"
                        for k in ("75", "37", "17", "9")))
    if "facets" in figures:
        text += f"  facets F1 {figures['facets']['f1']:.3f} ({figures['facets']['pairs']} pairs)"
    return text


def _print_agreement(report: dict) -> None:
    print(_line("overall", report["overall"]))
    for name, figures in report["per_annotator"].items():
        print(_line(name, figures))


def run_adjudicate(args: argparse.Namespace) -> int:
    from contactlab.io.store.team import adjudicate

    with open_project(args.project) as project:
        adjudicate(project, args.pair, args.decision, args.comment)
    print(f"pair {args.pair} of {args.project}: {args.decision}")
    return 0
