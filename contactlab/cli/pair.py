"""``contactlab pair add|remove|list``: a project's pairs from scripts (undoable edits, in the history)."""

from __future__ import annotations

import argparse

from contactlab.errors import ContactLabError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("pair", help="add, remove or list the pairs of persons of a project")
    sub = parser.add_subparsers(dest="pair_command", metavar="ACTION", required=True)

    add = sub.add_parser("add", help="pair two persons of an image (contact class unset until chosen)")
    _pair_arguments(add)
    add.add_argument("--class", dest="contact_class", type=int, choices=(0, 1, 2),
                     help="contact class (0 no contact, 1 uncertain, 2 contact); unset when not given")
    add.set_defaults(func=run_add)

    remove = sub.add_parser("remove", help="delete the pair of two persons of an image")
    _pair_arguments(remove)
    remove.set_defaults(func=run_remove)

    listing = sub.add_parser("list", help="list the pairs with their contact class and correspondence count")
    listing.add_argument("project", metavar="PROJECT", help="project folder")
    listing.add_argument("--item", metavar="NAME", help="only the pairs of this item")
    listing.set_defaults(func=run_list)


def _pair_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("project", metavar="PROJECT", help="project folder")
    parser.add_argument("item", metavar="ITEM", help="item (image) name")
    parser.add_argument("person_a", metavar="A", type=int, help="id of person A inside the image")
    parser.add_argument("person_b", metavar="B", type=int, help="id of person B inside the image")


def item_named(project, name: str, field: str = "ITEM"):
    """The project's item called ``name``, or a one-line error."""
    item = project.item_by_name(name)
    if item is None:
        raise ContactLabError(f"no item named {name!r}", file=project.folder, field=field)
    return item


def run_add(args: argparse.Namespace) -> int:
    from contactlab.annotate.signature import UNSET_CLASS
    from contactlab.io.pairing import add_pair, class_name
    from contactlab.io.store import Project

    contact_class = UNSET_CLASS if args.contact_class is None else args.contact_class
    with Project.open(args.project) as project:
        item = item_named(project, args.item)
        pair_id = add_pair(project, item, args.person_a, args.person_b, contact_class)
    print(f"added pair {pair_id}: {args.item} persons {args.person_a}-{args.person_b}, "
          f"class {class_name(contact_class)}")
    return 0


def run_remove(args: argparse.Namespace) -> int:
    from contactlab.io.pairing import remove_pair
    from contactlab.io.store import Project

    with Project.open(args.project) as project:
        pair_id = remove_pair(project, item_named(project, args.item), args.person_a, args.person_b)
    print(f"removed pair {pair_id}: {args.item} persons {args.person_a}-{args.person_b} (undoable from the history)")
    return 0


def run_list(args: argparse.Namespace) -> int:
    from contactlab.io.pairing import class_name, pair_rows
    from contactlab.io.store import Project

    with Project.open(args.project) as project:
        item = item_named(project, args.item, "--item") if args.item else None
        rows = pair_rows(project, item)
    print(f"{'item':<24} {'pair':>5}  {'A':>3} {'B':>3}  {'class':<11} {'corr':>5}  review")
    for row in rows:
        print(f"{row.item:<24} {row.pair_id:>5}  {row.person_a:>3} {row.person_b:>3}  "
              f"{class_name(row.contact_class):<11} {row.correspondences:>5}  {row.review_status}")
    print(f"{len(rows)} pair(s)")
    return 0
