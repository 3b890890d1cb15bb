"""The kept review views (``<cache>/review/*.npz``) stay bounded: old ones go, then the least recently used."""

from __future__ import annotations

import os

import numpy as np

from contactlab.workbench.review import FitView, load_views, prune_review_cache, save_views

NOW = 1_800_000_000.0
DAY = 24 * 3600.0


def _kept(folder, name: str, size: int, used: float):
    path = folder / f"{name}.npz"
    path.write_bytes(b"x" * size)
    os.utime(path, (used, used))
    return path


def test_least_recently_used_views_go_first_until_the_rest_fit(tmp_path):
    paths = [_kept(tmp_path, f"state{k}", 1000, NOW - (5 - k) * 60) for k in range(5)]  # state4 newest
    (tmp_path / "notes.txt").write_text("not a review view")
    assert prune_review_cache(tmp_path, max_bytes=2500, max_age_s=30 * DAY, now=NOW) == 3
    assert [p.exists() for p in paths] == [False, False, False, True, True]
    assert (tmp_path / "notes.txt").exists()


def test_views_unused_for_too_long_go_whatever_the_room(tmp_path):
    old = _kept(tmp_path, "old", 10, NOW - 61 * DAY)
    recent = _kept(tmp_path, "recent", 10, NOW - 59 * DAY)
    assert prune_review_cache(tmp_path, max_bytes=10**9, max_age_s=60 * DAY, now=NOW) == 1
    assert not old.exists() and recent.exists()


def test_a_read_view_counts_as_used(tmp_path, monkeypatch):
    """kept_review_fits marks a view it reads as used: an old but often reviewed state is kept."""
    from contactlab.workbench import review

    view = FitView("fit 1", np.zeros((2, 3, 3)), {"pcc": {"0.05": 50.0}}, np.zeros((2, 3)),
                   [(np.zeros((2, 2)), np.ones((2, 3)))])
    monkeypatch.setattr(review, "_cache_file", lambda _project, key: tmp_path / f"{key}.npz")
    read = tmp_path / "read.npz"
    save_views(read, {"after": view})
    os.utime(read, (NOW - 90 * DAY, NOW - 90 * DAY))
    views = review.kept_review_fits(None, type("Model", (), {"name": "anny"}), None, None, 1, key="read")
    assert views["after"].label == "fit 1" and load_views(read)["after"].metrics == {"pcc": {"0.05": 50.0}}
    assert prune_review_cache(tmp_path, max_age_s=60 * DAY) == 0 and read.exists()


def test_writing_a_view_prunes_the_folder(tmp_path, monkeypatch):
    from contactlab.workbench import review

    stale = _kept(tmp_path, "stale", 10, 1_000_000.0)  # decades unused
    view = FitView("fit 2", np.zeros((2, 3, 3)), {}, np.zeros((2, 3)), [])
    monkeypatch.setattr(review, "_cache_file", lambda _project, key: tmp_path / f"{key}.npz")
    monkeypatch.setattr(review, "review_fits", lambda *args: {"after": view})
    review.kept_review_fits(None, type("Model", (), {"name": "anny"}), None, None, 1, key="new")
    assert (tmp_path / "new.npz").exists() and not stale.exists()
