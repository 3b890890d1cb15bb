"""What the edit path's speed work must keep: a mirror or swap that rewrites every row of the correspondences
table shows every new text (the rows written with one signal to the view), the table's columns still fit
their texts, and a mark's patch (searched in a slab of faces) holds exactly the faces near its facet."""

from __future__ import annotations

import numpy as np
import pytest

from tests.test_app_window import open_window, project  # noqa: F401

pytestmark = pytest.mark.gui


def test_rewritten_rows_show_their_new_texts_and_the_columns_fit_them(qtbot, project, tmp_path):  # noqa: F811
    from contactlab.annotate.signature import Correspondence
    from contactlab.app.panels.correspondences import facets_text

    window = open_window(qtbot, project, tmp_path / "settings.ini")
    panel, names, table = window.corr_panel, window._region_names(), window.corr_panel.table
    short = tuple(Correspondence(k, k + 1, face_a=k, face_b=k + 1) for k in range(6))
    panel.set_correspondences(short, names, None)
    width = table.horizontalHeader().sectionSize(3)
    longer = tuple(Correspondence(c.region_b, c.region_a, face_a=20000 + k, face_b=None if k % 2 else 21000 + k)
                   for k, c in enumerate(short))  # every row's every text changes
    panel.set_correspondences(longer, names, 2)
    for row, corr in enumerate(longer):
        texts = [table.item(row, column).text() for column in range(4)]
        assert texts == [str(row + 1), names[corr.region_a], names[corr.region_b], facets_text(corr)]
        assert table.item(row, 3).toolTip() == facets_text(corr)
    assert panel.selected_row == 2
    qtbot.waitUntil(lambda: table.horizontalHeader().sectionSize(3) > width, timeout=3000)  # fits "20000 / 21000"
    fits = table.fontMetrics().horizontalAdvance(facets_text(longer[0]))
    assert table.horizontalHeader().sectionSize(3) >= fits


def test_a_marks_patch_holds_exactly_the_faces_near_its_facet(anny):
    from contactlab.app.drawing import PATCH_RADIUS_M, BodyPainter
    from contactlab.annotate.regions import load_region_scheme

    painter = BodyPainter(load_region_scheme("anny"), anny.neutral_vertices(), anny.faces)
    centres = anny.neutral_vertices()[anny.faces].mean(axis=1)
    for face in np.linspace(0, len(anny.faces) - 1, 25).astype(int):
        near = np.flatnonzero(np.linalg.norm(centres - centres[face], axis=1) < PATCH_RADIUS_M)
        assert np.array_equal(painter.patch(int(face), 0), near)
        assert face in near
