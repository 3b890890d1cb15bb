"""Review mode: judge a pair's fit by numbers and pictures, then decide.

:class:`ReviewPanel` shows the metrics of the fit before and after, and the
Accept / Send back / Reject buttons with a comment. :class:`ReviewCoordinator`
computes what the panel shows (:mod:`contactlab.app.review_data`), colours
the scene's meshes by penetration depth, draws the reprojection errors on the
image, stores each decision with the reviewer's name (QSettings
``review/reviewer``, else ``$USER``) and walks on to the next item to review.
"""

from __future__ import annotations

import getpass
import time

import numpy as np
from PySide6.QtCore import QObject, Qt, QThread, Signal
from PySide6.QtWidgets import (
    QCheckBox, QComboBox, QGroupBox, QHBoxLayout, QLabel, QLineEdit, QPushButton, QTableWidget,
    QTableWidgetItem, QVBoxLayout, QWidget,
)

from contactlab.app.painting import depth_face_colors
from contactlab.app.review_data import DECISIONS, error_segments, items_to_review, metric_rows, review_fits
from contactlab.errors import ContactLabError

DECISION_LABELS = {"accept": "Accept", "send_back": "Send back", "reject": "Reject"}


def reviewer_name(settings) -> str:
    name = settings.value("review/reviewer", "") if settings is not None else ""
    if name:
        return str(name)
    try:
        return getpass.getuser()
    except (KeyError, OSError):
        return "unknown"


class ReviewPanel(QGroupBox):
    """Metrics table, before/after switch, heat map toggle, decision buttons and past reviews."""

    decided = Signal(str, str)  # decision key, comment

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__("Review", parent)
        self.source = QLabel("")
        self.source.setWordWrap(True)
        self.shown = QComboBox()
        self.shown.addItems(["after", "before"])
        self.shown.setToolTip("Show the fit after or before (the previous fit, or the start from the keypoints)")
        self.heat = QCheckBox("penetration heat map")
        self.heat.setChecked(True)
        self.errors = QCheckBox("reprojection errors")
        self.errors.setChecked(True)
        self.table = QTableWidget(0, 3)
        self.table.setHorizontalHeaderLabels(["metric", "before", "after"])
        self.table.verticalHeader().hide()
        self.table.verticalHeader().setDefaultSectionSize(20)
        self.table.horizontalHeader().setStretchLastSection(True)
        self.table.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        self.comment = QLineEdit()
        self.comment.setPlaceholderText("Review comment (needed to send back)")
        self.buttons = {key: QPushButton(label) for key, label in DECISION_LABELS.items()}
        self.history = QLabel("")
        self.history.setWordWrap(True)
        layout = QVBoxLayout(self)
        row = QHBoxLayout()
        row.addWidget(QLabel("Show"))
        row.addWidget(self.shown, 1)
        layout.addLayout(row)
        layout.addWidget(self.source)
        toggles = QHBoxLayout()
        toggles.addWidget(self.heat)
        toggles.addWidget(self.errors)
        layout.addLayout(toggles)
        layout.addWidget(self.table, 1)
        layout.addWidget(self.comment)
        buttons = QHBoxLayout()
        for key, button in self.buttons.items():
            buttons.addWidget(button)
            button.clicked.connect(lambda _c=False, k=key: self.decided.emit(k, self.comment.text()))
        layout.addLayout(buttons)
        layout.addWidget(self.history)

    def set_metrics(self, before: dict | None, after: dict | None) -> None:
        rows_after = dict(metric_rows(after or {}))
        rows_before = dict(metric_rows(before or {}))
        names = list(rows_after) + [n for n in rows_before if n not in rows_after]
        self.table.setRowCount(len(names))
        for r, name in enumerate(names):
            for c, text in enumerate((name, rows_before.get(name, ""), rows_after.get(name, ""))):
                cell = QTableWidgetItem(text)
                if c:
                    cell.setTextAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
                self.table.setItem(r, c, cell)
        self.table.resizeColumnsToContents()

    def set_reviews(self, reviews: list) -> None:
        lines = [f"{r.status} by {r.reviewer}, {time.strftime('%Y-%m-%d %H:%M', time.localtime(r.time))}"
                 + (f": {r.comment}" if r.comment else "") for r in reviews[-3:]]
        self.history.setText("\n".join(lines) if lines else "not reviewed yet")


class ReviewJob(QThread):
    """Computes :func:`review_fits` of one pair off the GUI thread (metrics take seconds)."""

    computed = Signal(int, object)  # generation, {"before": FitView, "after": FitView}
    failed = Signal(int, str)

    def __init__(self, window, pair_key: int, generation: int) -> None:
        super().__init__(window)
        self.window, self.pair_key, self.generation = window, pair_key, generation

    def run(self) -> None:  # noqa: D102
        from contactlab.body.proxy import load_proxy

        w = self.window
        try:
            views = review_fits(w.project, w.model, w.scheme, load_proxy(w.model), self.pair_key)
        except ContactLabError as exc:
            self.failed.emit(self.generation, str(exc))
            return
        self.computed.emit(self.generation, views)


class ReviewCoordinator(QObject):
    """See the module docstring; ``active`` is True in review mode.

    Metrics are computed by a :class:`ReviewJob`; a job's output is dropped when
    another pair was opened meanwhile (its generation is old).
    """

    shown = Signal(str)  # which fit ("after" / "before") is drawn, after each redraw
    ready = Signal()  # the open pair's metrics arrived and are drawn

    def __init__(self, window, panel: ReviewPanel) -> None:
        super().__init__(window)
        self.window, self.panel = window, panel
        self.active = False
        self.views: dict = {}
        self._key = None
        self.generation = 0
        self._jobs: list[ReviewJob] = []
        window.controller.changed.connect(self._changed)
        panel.shown.currentTextChanged.connect(lambda _t: self.draw())
        panel.heat.toggled.connect(lambda _on: self.draw())
        panel.errors.toggled.connect(lambda _on: self.draw())
        panel.decided.connect(self.decide)

    @property
    def reviewer(self) -> str:
        return reviewer_name(self.window.settings)

    def set_active(self, on: bool) -> None:
        self.active = bool(on)
        w = self.window
        self.panel.setVisible(self.active)
        w.fit_panel.setVisible(not self.active)
        w.description_panel.setVisible(not self.active)  # room for the metrics table
        action = w.actions.get("review_mode")
        if action is not None and action.isChecked() != self.active:
            action.setChecked(self.active)
        self._key = None
        if self.active:
            self.refresh()
        else:
            self.views = {}
            w.scene_color_override = None
            w.image_view.set_error_lines(np.zeros((0, 4)))
            w.reload_fit()
            w.refresh_marks()

    def refresh(self) -> None:
        """Recompute the open pair's before/after views and metrics (in a thread), then draw them."""
        w, pair_key = self.window, self.window.controller.pair_key
        self.generation += 1
        self.views = {}
        self.panel.set_metrics(None, None)
        if not self.active or pair_key is None or w.model is None:
            return
        self.panel.set_reviews(w.project.reviews(pair_key))
        self.panel.source.setText("computing the metrics...")
        job = ReviewJob(w, pair_key, self.generation)
        job.computed.connect(self._computed)
        job.failed.connect(self._failed)
        job.finished.connect(lambda j=job: self._jobs.remove(j) if j in self._jobs else None)
        self._jobs.append(job)
        job.start()

    def shutdown(self) -> None:
        """Wait for running metric jobs (before the window's renderers go)."""
        self.generation += 1
        for job in list(self._jobs):
            job.wait(60_000)

    def _computed(self, generation: int, views: dict) -> None:
        if generation != self.generation or not self.active:
            return
        self.views = views
        before, after = views.get("before"), views.get("after")
        self.panel.set_metrics(before.metrics if before else None, after.metrics if after else None)
        self.draw()
        self.ready.emit()

    def _failed(self, generation: int, message: str) -> None:
        if generation == self.generation:
            self.panel.source.setText(f"cannot review this pair: {message}")

    def draw(self) -> None:
        w = self.window
        which = self.panel.shown.currentText()
        view = self.views.get(which)
        if not self.active or view is None:
            return
        self.panel.source.setText(f"{which}: {view.label} | reviewer: {self.reviewer}")
        w.show_fit_vertices(view.vertices)
        w.scene_view.reset_camera()  # frame the shown pair (before and after may stand apart)
        faces = w.model.faces
        w.scene_color_override = ((depth_face_colors(faces, view.depths[0]), depth_face_colors(faces, view.depths[1]))
                                  if self.panel.heat.isChecked() else None)
        w.refresh_marks()
        segments = error_segments(view.keypoints) if self.panel.errors.isChecked() else np.zeros((0, 4))
        w.image_view.set_error_lines(segments)
        self.shown.emit(which)

    def decide(self, decision: str, comment: str = "") -> bool:
        """Store the decision on the open pair (and its item's status), then open the next item to review."""
        w = self.window
        pair_key = w.controller.pair_key
        if not self.active or pair_key is None or w.item is None:
            return False
        if decision == "send_back" and not comment.strip():
            w.statusBar().showMessage("Write a comment to send the item back", 5000)
            return False
        review_status, item_status = DECISIONS[decision]
        w.project.review(pair_key, review_status, comment.strip(), reviewer=self.reviewer)
        w.project.set_item_status(w.item.item.id, item_status)
        self.panel.comment.clear()
        w.statusBar().showMessage(f"{DECISION_LABELS[decision]}: stored as {review_status} by {self.reviewer}", 5000)
        self.next_item()
        return True

    def next_item(self) -> None:
        """Open the next item that needs review (after the open one, wrapping), or stay."""
        w = self.window
        todo = [i.id for i in items_to_review(w.project)]
        if not todo:
            w._refresh_items()
            self.refresh()
            w.statusBar().showMessage("Nothing left to review", 5000)
            return
        here = w.item.item.id if w.item is not None else -1
        later = [i for i in todo if i > here]
        self._key = None  # redraw even when the same item opens again
        w.open_item((later or todo)[0])

    def _changed(self) -> None:
        c = self.window.controller
        key = (c.pair_key, None if c.annotation is None else (c.annotation.person_a, c.annotation.person_b))
        if self.active and key != self._key:
            self._key = key
            self.refresh()
