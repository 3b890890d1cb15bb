"""``contactlab info``: versions, body models and the cache folder."""

from __future__ import annotations

import argparse
import importlib.metadata
import platform


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("info", help="versions, available body models, cache folder")
    parser.set_defaults(func=run)


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def run(args: argparse.Namespace) -> int:
    from contactlab import __version__, paths
    from contactlab.body import anny as anny_body

    print(f"contactlab {__version__} (Python {platform.python_version()}, {platform.machine()})")
    for dist in ("torch", "anny", "smplx", "numpy", "trimesh", "open3d-cpu", "open3d", "pyvista",
                 "PySide6-Essentials", "opencv-contrib-python-headless"):
        version = _version(dist)
        if version != "not installed" or dist not in ("open3d", "open3d-cpu"):
            print(f"  {dist:32s} {version}")
    print("body models:")
    cache_state = "built" if anny_body.cache_is_built() else "not built yet (first use builds it)"
    print(f"  anny   default; cache {cache_state}")
    smplx_state = "available (point --model-path at your SMPL-X folder)" if _version("smplx") != "not installed" \
        else "unavailable (pip install 'contactlab[smplx]')"
    print(f"  smplx  {smplx_state}")
    print(f"cache folder: {paths.cache_dir()}")
    print(f"anny cache:   {paths.anny_cache_dir()}")
    return 0
