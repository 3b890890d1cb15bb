"""Review > Adjudicate...: both annotators' work on a double-annotated pair, side by side and overlaid, and the decision.

Two lists show each annotator's correspondences (region on A and on B),
each row in the colour of who made it (both: the shared colour), with each
one's contact class; the pick and scene views draw both annotations at once
in the same colours (:meth:`contactlab.app.drawing.Drawing.show_compared`)
while the box is ticked. The buttons call
:meth:`contactlab.workbench.team.Adjudication.decide` (accept the first's,
accept the second's, merge both, send both back with a comment), which
stores the result as ``contactlab adjudicate`` does, one logged edit each.
"""

from __future__ import annotations

from PySide6.QtGui import QBrush, QColor
from PySide6.QtWidgets import (
    QCheckBox, QDialog, QGridLayout, QHBoxLayout, QLabel, QLineEdit, QListWidget, QListWidgetItem, QPushButton,
    QVBoxLayout, QWidget,
)

from contactlab.annotate.signature import CONTACT_CLASSES
from contactlab.workbench.team import DECISIONS, WHO_COLORS, agreement_lines, compared_marks


class AdjudicationDialog(QDialog):
    """See the module docstring; ``region_names()`` gives the 75 region names."""

    def __init__(self, adjudication, drawing, region_names, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Adjudicate a double-annotated pair")
        self.adjudication, self.drawing, self.region_names = adjudication, drawing, region_names
        self.title = QLabel("")
        self.titles = [QLabel(""), QLabel("")]
        self.classes = [QLabel(""), QLabel("")]
        self.lists = [QListWidget(), QListWidget()]
        self.agreement = QLabel("")
        self.agreement.setWordWrap(True)
        self.overlay = QCheckBox("Overlay both on the bodies, coloured by who")
        self.overlay.setChecked(True)
        self.comment = QLineEdit()
        self.comment.setPlaceholderText("Comment (needed to send both back)")
        self.buttons = {key: QPushButton(key) for key in DECISIONS}
        layout = QVBoxLayout(self)
        layout.addWidget(self.title)
        grid = QGridLayout()
        for column in range(2):
            grid.addWidget(self.titles[column], 0, column)
            grid.addWidget(self.classes[column], 1, column)
            grid.addWidget(self.lists[column], 2, column)
        layout.addLayout(grid, 1)
        legend = "  ".join(f'<span style="color: rgb{color}">\u25a0</span> {who}' for who, color in WHO_COLORS.items())
        layout.addWidget(QLabel(legend))
        layout.addWidget(self.agreement)
        layout.addWidget(self.overlay)
        layout.addWidget(self.comment)
        row = QHBoxLayout()
        for key, button in self.buttons.items():
            row.addWidget(button)
            button.clicked.connect(lambda _c=False, k=key: self.decide(k))
        layout.addLayout(row)
        self.overlay.toggled.connect(lambda _on: self._draw())
        adjudication.changed.connect(self._show)
        adjudication.agreement.connect(self._show_agreement)
        self.resize(620, 460)
        self._show(adjudication.double)
        self._show_agreement(adjudication.figures)

    def decide(self, decision: str) -> bool:
        done = self.adjudication.decide(decision, self.comment.text())
        if done:
            self.comment.clear()
        return done

    def _show(self, double) -> None:
        for widget in (*self.buttons.values(), self.comment, self.overlay):
            widget.setEnabled(double is not None)
        if double is None:
            self.title.setText("The open pair is not double-annotated.")
            for k in range(2):
                self.titles[k].setText("")
                self.classes[k].setText("")
                self.lists[k].clear()
            self._draw()
            return
        self.title.setText(f"Pair #{double.pair.id}: persons #{double.pair.annotation.person_a} (A) and "
                           f"#{double.pair.annotation.person_b} (B)")
        names = (double.first, double.second)
        for key, button in self.buttons.items():
            button.setText(DECISIONS[key].format(first=names[0], second=names[1]))
        marks = compared_marks(double)
        regions = self.region_names()
        for column, (name, role, annotation) in enumerate(((double.first, "first", double.first_annotation),
                                                           (double.second, "second", double.second_annotation))):
            self.titles[column].setText(f"<b>{name}</b> ({'primary' if role == 'first' else 'second'} annotator)")
            self.classes[column].setText(f"class: {CONTACT_CLASSES.get(annotation.contact_class, 'unset')}")
            self.lists[column].clear()
            for mark in marks:
                if mark.who not in (role, "both"):
                    continue
                c = mark.correspondence
                row = QListWidgetItem(f"A {regions[c.region_a]}  \u2194  B {regions[c.region_b]}"
                                      + ("" if c.face_a is None else f"   (facets {c.face_a}, {c.face_b})"))
                row.setForeground(QBrush(QColor(*WHO_COLORS[mark.who])))
                self.lists[column].addItem(row)
        self._draw()

    def _show_agreement(self, figures) -> None:
        if self.adjudication.double is None:
            self.agreement.setText("")
        else:
            self.agreement.setText("agreement: computing..." if figures is None else
                                   "\n".join(agreement_lines(figures, self.adjudication.names)))

    def _draw(self) -> None:
        marks = self.adjudication.marks() if self.overlay.isChecked() and self.isVisible() else []
        if marks:
            self.drawing.show_compared([m.correspondence for m in marks], [WHO_COLORS[m.who] for m in marks])
        else:
            self.drawing.end_compared()

    def showEvent(self, event) -> None:  # noqa: N802
        super().showEvent(event)
        self._draw()

    def done(self, result: int) -> None:  # closed by any means: the views show the open annotation again
        self.drawing.end_compared()
        super().done(result)
