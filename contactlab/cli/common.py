"""What the commands share: the one way a command opens its PROJECT (a folder or a ``postgresql://`` URL).

Every command that takes a PROJECT calls :func:`open_project`, so a team's
server project works wherever a folder does. ``--user NAME`` (:func:`add_user_option`, added by
:func:`contactlab.cli.build_parser` to the commands in
:data:`EDITING_COMMANDS`, and by ``video`` and ``span`` to each action) names the annotator every edit is attributed to.
"""

from __future__ import annotations

import os

PROJECT_HELP = "project folder, or postgresql://host/db for a team's server"
# Commands whose edits are attributed: they take --user (default: CONTACTLAB_USER, else the login name).
EDITING_COMMANDS = ("import", "synth", "fit", "open", "demo", "assign", "adjudicate")


def add_user_option(parser) -> None:
    """``--user NAME``: the annotator the command's edits are attributed to (read by :func:`contactlab.cli.main`)."""
    parser.add_argument("--user", metavar="NAME", help="annotator the edits are attributed to (default: "
                        "CONTACTLAB_USER, else the login name)")


def project_location(text: str | os.PathLike) -> str:
    """The PROJECT argument as the store takes it (a URL stays a URL: ``Path`` would fold its ``//``)."""
    return os.fspath(text)


def open_project(location: str | os.PathLike, *, create: bool = False, body_model: str = "anny"):
    """Open PROJECT (``create``: make it when it does not exist yet, as ``import`` and ``synth`` do)."""
    from contactlab.io.store import Project

    location = project_location(location)
    if create:
        return Project.open_or_create(location, body_model=body_model)
    return Project.open(location)
