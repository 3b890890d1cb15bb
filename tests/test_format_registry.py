"""The format registry is the one list: the command line, the docs and the dialogs read it."""

from __future__ import annotations

import argparse
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

import contactlab.io.formats as formats_package
from contactlab.cli import build_parser
from contactlab.io.formats import registry
from contactlab.io.formats.registry import ExportFormat, ImportFormat, export_formats, import_formats

ROOT = Path(__file__).resolve().parents[1]
HELPERS = {"common", "jsonfile", "matching", "registry"}  # modules of the package that are not formats


def _choices(command: str) -> list[str]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[command]
    return list(next(a for a in sub._actions if a.dest == "format").choices or [])


def test_every_format_module_registers_and_each_name_once():
    modules = {m.name for m in pkgutil.iter_modules(formats_package.__path__)} - HELPERS
    imports, exports = import_formats(), export_formats()
    owners = {f.read.__module__.rsplit(".", 1)[1] for f in imports.values()}
    owners |= {f.write.__module__.rsplit(".", 1)[1] for f in exports.values()}
    assert owners == modules  # every format module registers something, nothing else does
    assert list(imports) == ["images", "openpose", "coco", "flickrci3d", "flickrci3d-classification", "chi3d"]
    assert list(exports) == ["flickrci3d", "classification", "contact-maps", "descriptions", "fits", "meshes",
                             "summary", "chi3d"]
    for fmt in [*imports.values(), *exports.values()]:
        assert fmt.description and "\n" not in fmt.description
    with pytest.raises(ValueError, match="two ImportFormats"):
        registry.register(ImportFormat("coco", "another", "x", read=lambda request: None))


def test_cli_choices_and_help_come_from_the_registry(monkeypatch, capsys):
    added = ImportFormat("test-format", "a format added by one module", "a test file", read=lambda request: None)
    monkeypatch.setitem(registry._IMPORTS, added.name, added)
    assert _choices("import") == list(import_formats())
    assert "test-format" in _choices("import")
    with pytest.raises(SystemExit):
        build_parser().parse_args(["import", "--help"])
    out = capsys.readouterr().out
    for fmt in import_formats().values():
        assert fmt.name in out
    assert "a test file" in out

    extra = ExportFormat("test-export", "an export added by one module", "`OUT/x`", write=lambda *a: [])
    monkeypatch.setitem(registry._EXPORTS, extra.name, extra)
    from contactlab.io.export import parse_formats

    assert parse_formats("summary,test-export") == ["summary", "test-export"]
    with pytest.raises(SystemExit):
        build_parser().parse_args(["export", "--help"])
    assert "an export added by one module" in capsys.readouterr().out


def test_docs_tables_are_the_registry():
    text = (ROOT / "docs" / "store.md").read_text(encoding="utf-8")
    assert registry.formats_markdown("import") in text
    assert registry.formats_markdown("export") in text


def test_layer_contract_holds():
    lint = Path(sys.executable).parent / "lint-imports"
    if not lint.exists():
        pytest.skip("import-linter is not installed (pip install -e '.[dev]')")
    result = subprocess.run([str(lint)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
    assert "0 broken" in result.stdout
