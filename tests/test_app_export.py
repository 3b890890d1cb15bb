"""The export dialog writes the same files as `contactlab export`, with progress and a summary."""

from __future__ import annotations

import pytest

from tests.test_app_fitting import project  # noqa: F401  (fixture: a project of the synthetic scene)
from tests.test_app_window import open_window

pytestmark = pytest.mark.gui

FORMATS = ["flickrci3d", "contact-maps", "summary", "fits", "meshes"]


def files_of(folder):
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_export_dialog_matches_the_command_line(qtbot, project, tmp_path):  # noqa: F811
    from contactlab.cli import main as cli_main

    (pair,) = project.pairs()
    (reference,) = project.fits(pair.id, "reference")
    project.add_fit(pair.id, reference.params, {"note": "a fit to export"}, accepted=True)
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    dialog = window.actions["export"].trigger() or window.export_dialog
    for name in FORMATS:
        dialog.checks[name].setChecked(True)
    dialog.out.setText(str(tmp_path / "from_app"))
    with qtbot.waitSignal(dialog.finished_export, timeout=120_000) as done:
        assert dialog.start()
    assert cli_main(["export", str(project.folder), str(tmp_path / "from_cli"), "--format", ",".join(FORMATS)]) == 0
    app_files, cli_files = files_of(tmp_path / "from_app"), files_of(tmp_path / "from_cli")
    assert app_files.keys() == cli_files.keys() and len(app_files) == len(done.args[0]) >= 7
    assert app_files == cli_files
    assert dialog.summary.toPlainText().startswith(f"exported {', '.join(dialog.formats)} to {tmp_path / 'from_app'}: "
                                                   f"{len(app_files)} file(s)")
    assert dialog.bar.value() == dialog.bar.maximum()
    dialog.close()


def test_export_dialog_needs_a_format(qtbot, project, tmp_path):  # noqa: F811
    window = open_window(qtbot, project, tmp_path / "settings.ini")
    dialog = window.open_export_dialog()
    assert not dialog.start()
    assert "at least one format" in dialog.summary.toPlainText()
    dialog.close()
