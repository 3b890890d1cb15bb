"""``contactlab cache ...``: inspect, build or clear ContactLab's caches."""

from __future__ import annotations

import argparse
import shutil


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("cache", help="build, inspect or clear the caches")
    sub = parser.add_subparsers(dest="cache_command", metavar="ACTION", required=True)
    sub.add_parser("warm", help="build the Anny body-model cache now (1-3 minutes the first time)").set_defaults(
        func=run_warm
    )
    sub.add_parser("info", help="where the caches are and how much disk they use").set_defaults(func=run_info)
    clear = sub.add_parser("clear", help="delete the caches (they are rebuilt on next use)")
    clear.set_defaults(func=run_clear)


def _size_mb(path) -> float:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) / 1e6 if path.exists() else 0.0


def run_warm(args: argparse.Namespace) -> int:
    import time

    from contactlab.body import load_body_model

    start = time.monotonic()
    model = load_body_model("anny")
    print(f"anny {model.version} ready in {time.monotonic() - start:.1f} s ({model.num_vertices} vertices)")
    return 0


def run_info(args: argparse.Namespace) -> int:
    from contactlab import paths

    root = paths.cache_dir()
    print(f"cache folder {root}: {_size_mb(root):.0f} MB")
    if root.exists():
        for child in sorted(root.iterdir()):
            print(f"  {child.name:12s} {_size_mb(child):8.0f} MB")
    return 0


def run_clear(args: argparse.Namespace) -> int:
    from contactlab import paths

    root = paths.cache_dir()
    if root.exists():
        shutil.rmtree(root)
    print(f"removed {root}")
    return 0
