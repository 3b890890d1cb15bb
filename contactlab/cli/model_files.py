"""``--trust-model-file``: the one way to let ContactLab read a pickled (.pkl) SMPL-X model file.

Not a command module: the commands that take ``--model-path`` add the option
with :func:`add_trust_option` and call :func:`trust_model_files` first.
"""

from __future__ import annotations

import argparse
import sys

TRUST_HELP = ("read a .pkl SMPL-X model file under --model-path: pickles can run code, so only for a file you "
              "downloaded yourself from smpl-x.is.tue.mpg.de (.npz files need no such trust)")


def add_trust_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--trust-model-file", action="store_true", help=TRUST_HELP)


def trust_model_files(args: argparse.Namespace) -> None:
    """With ``--trust-model-file``, allow the .pkl model file under ``--model-path``, and say why it matters."""
    if not getattr(args, "trust_model_file", False) or not getattr(args, "model_path", None):
        return
    from contactlab.body.smplx import trust_model_file

    for path in trust_model_file(args.model_path):
        print(f"warning: reading the pickled model file {path} (--trust-model-file): a pickle can run any code "
              "when read; use this only for a file from smpl-x.is.tue.mpg.de", file=sys.stderr)
