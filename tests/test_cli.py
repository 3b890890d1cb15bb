"""The command line's own behaviour: dispatch, info, one-line errors."""

from __future__ import annotations

import subprocess
import sys

from contactlab.cli import main


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "contactlab", *args], capture_output=True, text=True, timeout=300)


def test_info_lists_versions_models_and_cache(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "torch" in out and "anny" in out
    assert "cache folder:" in out
    assert "smplx" in out


def test_unknown_command_is_rejected():
    result = run_cli("no-such-command")
    assert result.returncode != 0
    assert "invalid choice" in result.stderr


def test_user_error_is_one_line_and_nonzero(tmp_path):
    """A ContactLabError reaches the user as one line naming the problem, exit code 1."""
    result = run_cli("body", "export", str(tmp_path / "x.ply"), "--model", "smplx", "--model-path", str(tmp_path / "missing"))
    assert result.returncode == 1
    lines = [line for line in result.stderr.splitlines() if line.startswith("contactlab: error:")]
    assert len(lines) == 1
    assert "missing" in lines[0]


def test_obsolete_review_cache_is_removed_on_start(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CONTACTLAB_CACHE_DIR", str(tmp_path))
    (tmp_path / "review").mkdir()
    (tmp_path / "review" / "old.npz").write_bytes(b"x" * 10)
    (tmp_path / "anny").mkdir()
    assert main(["cache", "info"]) == 0
    assert not (tmp_path / "review").exists()
    assert (tmp_path / "anny").is_dir()  # caches in use stay
    listed = [line.split()[0] for line in capsys.readouterr().out.splitlines()[1:]]
    assert listed == ["anny"]
