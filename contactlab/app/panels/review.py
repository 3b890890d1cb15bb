"""The review panel and its binder to the workbench's review mode.

:class:`ReviewPanel` shows the metrics of the fit before and after, the
before/after switch, heat map and error toggles, and the Accept / Send back /
Reject buttons with a comment, and for a double-annotated pair the two
annotators' agreement with an Adjudicate... button. :class:`ReviewCoordinator` binds it to a
:class:`~contactlab.workbench.review.Review` (which computes the views, keeps
them per fit, stores the decisions and walks to the next item) and to the
:class:`~contactlab.workbench.team.Adjudication` of the open pair, and relays
``ready`` and ``shown`` as Qt signals. It knows no window.
"""

from __future__ import annotations

import time

from PySide6.QtCore import QObject, Qt, Signal
from PySide6.QtWidgets import (
    QCheckBox, QComboBox, QGroupBox, QHBoxLayout, QLabel, QLineEdit, QPushButton, QTableWidget,
    QTableWidgetItem, QVBoxLayout, QWidget,
)

from contactlab.workbench.review import DECISION_LABELS, metric_rows
from contactlab.workbench.team import agreement_lines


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
        self.counts = QLabel("")
        self.counts.setWordWrap(True)
        self.team = QGroupBox("Two annotators")
        self.agreement = QLabel("")
        self.agreement.setWordWrap(True)
        self.adjudicate = QPushButton("Adjudicate...")
        self.adjudicate.setToolTip("Both annotators' correspondences side by side and overlaid; accept one, "
                                   "merge them, or send both back")
        team_layout = QVBoxLayout(self.team)
        team_layout.addWidget(self.agreement)
        team_layout.addWidget(self.adjudicate)
        self.team.hide()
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
        layout.addWidget(self.counts)
        layout.addWidget(self.team)

    def set_double(self, double) -> None:
        """Show the team box for a double-annotated pair (a ``DoubleAnnotation``), hide it for None."""
        self.team.setVisible(double is not None)
        if double is not None:
            self.team.setTitle(f"Two annotators: {double.first} and {double.second}")
            self.agreement.setText("agreement: computing...")
        self._names = (double.first, double.second) if double is not None else ("first", "second")

    def set_agreement(self, figures: dict | None) -> None:
        if figures is not None:
            self.agreement.setText("\n".join(agreement_lines(figures, getattr(self, "_names", ("first", "second")))))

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


class ReviewCoordinator(QObject):
    """Binds a :class:`ReviewPanel` to a workbench ``Review``; ``ready()`` when the open pair's metrics are
    drawn, ``shown(which)`` after each redraw."""

    shown = Signal(str)
    ready = Signal()

    adjudicate_requested = Signal()

    def __init__(self, review, panel: ReviewPanel, parent: QObject | None = None, adjudication=None) -> None:
        super().__init__(parent)
        self.review, self.panel, self.adjudication = review, panel, adjudication
        if adjudication is not None:
            adjudication.changed.connect(panel.set_double)
            adjudication.agreement.connect(panel.set_agreement)
            panel.adjudicate.clicked.connect(self.adjudicate_requested.emit)
        panel.shown.currentTextChanged.connect(lambda which: review.set_view(which=which))
        panel.heat.toggled.connect(lambda on: review.set_view(heat=on))
        panel.errors.toggled.connect(lambda on: review.set_view(errors=on))
        panel.decided.connect(self.decide)
        review.metrics.connect(panel.set_metrics)
        review.source.connect(panel.source.setText)
        review.reviews.connect(panel.set_reviews)
        review.counts.connect(panel.counts.setText)
        review.shown.connect(self.shown.emit)
        review.ready.connect(self.ready.emit)

    def decide(self, decision: str, comment: str | None = None) -> bool:
        """The decision with the panel's comment (or ``comment``); the comment box empties once stored."""
        done = self.review.decide(decision, self.panel.comment.text() if comment is None else comment)
        if done:
            self.panel.comment.clear()
        return done

    # -- the workbench's, for callers that hold the coordinator ------------------------
    @property
    def active(self) -> bool:
        return self.review.active

    @property
    def views(self) -> dict:
        return self.review.views

    def set_active(self, on: bool) -> None:
        self.review.set_active(on)
