"""Where ContactLab keeps its caches and user settings."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

# Cache folders earlier versions wrote and nothing reads now (review measures
# moved into the project's fit_measures table): removed on start-up.
OBSOLETE_CACHES = ("review",)


def cache_dir() -> Path:
    """The cache folder: ``$CONTACTLAB_CACHE_DIR``, else ``~/.cache/contactlab``."""
    env = os.environ.get("CONTACTLAB_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "contactlab"


def remove_obsolete_caches() -> list[Path]:
    """Delete the cache folders of :data:`OBSOLETE_CACHES` that exist; return the ones removed."""
    removed = []
    for name in OBSOLETE_CACHES:
        folder = cache_dir() / name
        if folder.is_dir():
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


def anny_cache_dir() -> Path:
    """The folder Anny builds its model cache into (a sub-folder of ours)."""
    return cache_dir() / "anny"


def data_dir() -> Path:
    """User data kept across cache clears (imported region maps): ``$CONTACTLAB_DATA_DIR``,
    else ``$XDG_DATA_HOME/contactlab``, else ``~/.local/share/contactlab``."""
    env = os.environ.get("CONTACTLAB_DATA_DIR")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share"
    return Path(base) / "contactlab"


def resources_dir() -> Path:
    """The package's bundled resources (region tables, demo material)."""
    return Path(__file__).resolve().parent / "resources"
