"""The window on a team's project, on both back ends: my items and all items, the annotator's name, edits by
another window redrawn, the adjudication view of a double-annotated pair, and the import dialog on a server."""

from __future__ import annotations

import numpy as np
import pytest

from contactlab.annotate.signature import Correspondence, PairAnnotation
from contactlab.io.store import Project, team
from tests.app_fixtures import HEIGHT, WIDTH, _boxes, _fit_params
from tests.test_app_window import SHOWN_TIMEOUT_MS

pytestmark = pytest.mark.gui


@pytest.fixture
def team_project(store_location, tmp_path, anny):
    """Four images of two persons (one pair with one correspondence each), shared by ann and ben; two items
    double-annotated, ben's version of the first pair has one more correspondence and another class."""
    from PIL import Image

    images = tmp_path / "images"
    images.mkdir()
    project = Project.create(store_location, actor="lead")
    offsets = [-0.45, 0.05]
    for k in range(4):
        path = images / f"scene_{k}.png"
        Image.fromarray(np.full((HEIGHT, WIDTH, 3), 90 + 20 * k, np.uint8)).save(path)
        item = project.add_item(path.name, str(path), WIDTH, HEIGHT)
        for box in _boxes(anny, offsets):
            project.add_person(item, box=box)
        pair = project.add_pair(item, PairAnnotation(0, 1, contact_class=2, correspondences=(Correspondence(3, 4),)))
        project.add_fit(pair, _fit_params(anny, offsets), kind="reference")
    team.assign(project, ["ann", "ben"], overlap=0.5, seed=1)
    double = team.double_annotated(project)[0]
    team.update_for(project, double.pair.id, lambda a: a.with_correspondence(Correspondence(40, 41)).replace(
        contact_class=1), annotator=double.second)
    yield project
    project.close()


def _window(qtbot, project, tmp_path, user):
    from PySide6.QtCore import QSettings

    from contactlab.app.main_window import MainWindow

    settings = QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)
    window = MainWindow(project, settings, quiet=True, user=user)
    qtbot.addWidget(window, before_close_func=lambda w: w.close_views())
    window.resize(1400, 900)
    with qtbot.waitSignal(window.item_shown, timeout=SHOWN_TIMEOUT_MS):
        window.show()
    qtbot.waitExposed(window)
    return window


def _listed(window) -> list[int]:
    return [item.id for item in window.items_panel.shown_items]


def test_my_items_by_default_all_items_on_request_and_the_annotator_name(qtbot, team_project, tmp_path):
    project = team_project
    window = _window(qtbot, project, tmp_path, "ann")
    mine = [i.id for i in team.my_items(project, "ann")]
    assert _listed(window) == mine and len(mine) < 4 and window.items_panel.list.count() == len(mine)
    assert window.items_panel.scope.currentText() == "my items"
    assert "annotator: ann" in window.user_label.text()
    window.items_panel.scope.setCurrentText("all items")
    assert _listed(window) == [i.id for i in project.items()]
    window.items_panel.scope.setCurrentText("my items")
    window.edit_annotator_name("ben")  # Edit > Annotator name... without its dialog
    assert _listed(window) == [i.id for i in team.my_items(project, "ben")]
    assert project.actor == "ben" and "annotator: ben" in window.user_label.text()
    assert window.settings.annotator() == "ben"  # saved for the next window
    window.controller.set_contact_class(0)
    assert project.history()[-1].actor == "ben"
    window.edit_annotator_name("rev")  # nothing assigned: a reviewer sees every item
    assert _listed(window) == [i.id for i in project.items()]


def test_the_window_redraws_what_another_window_edits(qtbot, team_project, tmp_path, store_location):
    project = team_project
    item = project.items()[0]
    pair = project.pairs(item.id)[0]
    primary = next(a for a, r in team.assignments(project, item.id)[item.id].items() if r == "primary")
    window = _window(qtbot, project, tmp_path, primary)
    window.open_item(item.id, pair.id)
    assert window.corr_panel.table.rowCount() == 1
    with Project.open(store_location, actor=primary) as other:
        other.add_correspondence(pair.id, Correspondence(10, 11))
        qtbot.waitUntil(lambda: window.corr_panel.table.rowCount() == 2, timeout=10_000)
        assert window.controller.annotation.correspondences[-1] == Correspondence(10, 11)
        window.controller.add_correspondence(Correspondence(12, 13))  # both edits compose
        assert project.annotation(pair.id).correspondences[1:] == (Correspondence(10, 11), Correspondence(12, 13))
        other.add_person(item.id, box=[5.0, 5.0, 60.0, 200.0])
        qtbot.waitUntil(lambda: window.persons_panel.persons.count() == 3, timeout=10_000)
        assert len(window.image_view._boxes) == 3  # the new person's box is drawn


def test_the_adjudication_view_overlays_both_annotators_and_settles_the_pair(qtbot, team_project, tmp_path):
    from contactlab.workbench.team import WHO_COLORS

    project = team_project
    double = team.double_annotated(project)[0]
    window = _window(qtbot, project, tmp_path, "rev")
    window.open_item(double.pair.item_id, double.pair.id)
    window.set_review_mode(True)
    qtbot.waitUntil(lambda: window.review_panel.team.isVisible(), timeout=10_000)
    qtbot.waitUntil(lambda: "F1 0.67 / " in window.review_panel.agreement.text(), timeout=30_000)
    assert double.first in window.review_panel.team.title() and double.second in window.review_panel.team.title()
    dialog = window.open_adjudication()
    first, second = dialog.lists
    assert first.count() == 1 and second.count() == 2
    assert second.item(1).foreground().color().getRgb()[:3] == WHO_COLORS["second"]
    assert first.item(0).foreground().color().getRgb()[:3] == WHO_COLORS["both"]
    assert "F1 0.67" in dialog.agreement.text() and dialog.buttons["second"].text() == f"Accept {double.second}"
    # both annotations drawn at once on the bodies, coloured by who
    corrs, palette = window.drawing.compared
    assert corrs == (Correspondence(3, 4), Correspondence(40, 41))
    assert [tuple(c) for c in palette] == [WHO_COLORS["both"], WHO_COLORS["second"]]
    painted = window.drawing.painter.colors(window.level, "a", corrs, palette=palette)
    assert (painted == WHO_COLORS["second"]).all(axis=1).any() and (painted == WHO_COLORS["both"]).all(axis=1).any()
    dialog.overlay.setChecked(False)
    assert window.drawing.compared is None
    dialog.overlay.setChecked(True)
    dialog.buttons["second"].click()
    assert project.annotation(double.pair.id).contact_class == 1
    assert window.controller.annotation.correspondences == (Correspondence(3, 4), Correspondence(40, 41))
    assert project.pair(double.pair.id).review_status == "accepted" and project.reviews(double.pair.id)[-1].reviewer == "rev"
    dialog.comment.setText("look at the hands again")
    dialog.buttons["send-back"].click()
    assert project.pair(double.pair.id).review_status == "needs_changes"
    dialog.close()
    assert window.drawing.compared is None


def test_the_import_dialog_imports_into_the_project_location(qtbot, team_project, tmp_path):
    """Item > Import... opens the project by its location: a folder, or a postgresql:// URL."""
    from PIL import Image

    project = team_project
    window = _window(qtbot, project, tmp_path, "lead")
    more = tmp_path / "more"
    more.mkdir()
    Image.new("RGB", (32, 24)).save(more / "extra.png")
    dialog = window.open_import_dialog()
    assert dialog.project == project.location
    dialog.format.setCurrentText("images")
    dialog.source.setText(str(more))
    with qtbot.waitSignal(dialog.finished_import, timeout=60_000) as done:
        dialog.start()
    assert done.args[0]["items"] == 1 and project.item_by_name("extra") is not None
    window.items_panel.scope.setCurrentText("all items")
    qtbot.waitUntil(lambda: len(window.items_panel.shown_items) == 5, timeout=10_000)
    dialog.close()
