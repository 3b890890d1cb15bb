"""The ``contactlab`` command line.

Each command group lives in its own module here and exposes
``register(subparsers)``, which adds its sub-commands and sets ``func`` on
them: a function taking the parsed arguments and returning an exit code.
``contactlab`` with no arguments opens the app.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from contactlab import __version__
from contactlab.cli.common import EDITING_COMMANDS, add_user_option
from contactlab.errors import ContactLabError

# Modules of this package that add commands, in the order `--help` lists them.
COMMAND_MODULES = ["info", "cache", "body", "regions", "project", "synth", "fit", "pair", "relink", "detect",
                   "app", "team"]
COMMAND_MODULES += ["video"]  # video items and contact spans (issue 16)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="contactlab",
        description="Annotate and review 3D contact between two people.",
    )
    parser.add_argument("--version", action="version", version=f"contactlab {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"contactlab.cli.{name}").register(subparsers)
    for name in EDITING_COMMANDS:
        if name in subparsers.choices:
            add_user_option(subparsers.choices[name])
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    if not argv and "app" in COMMAND_MODULES:  # the app module adds `open`
        argv = ["open"]
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from contactlab import paths

    paths.remove_obsolete_caches()
    try:
        from contactlab.io.store.project import acting_as

        with acting_as(getattr(args, "user", None)):
            return int(args.func(args) or 0)
    except ContactLabError as exc:
        print(f"contactlab: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("contactlab: interrupted", file=sys.stderr)
        return 130
