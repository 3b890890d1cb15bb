"""Review mode's team side without Qt: agreement of the open pair and adjudication of a double-annotated one.

When the open pair is double-annotated (:func:`contactlab.io.store.team.double_annotated`),
:class:`Adjudication` holds both annotations, computes their agreement
(:func:`contactlab.annotate.agreement.pair_agreement`, facets matched on the
body model's surface; the surface is loaded once, through the session's
runner, off the caller's thread) and settles the pair with one of
:data:`DECISIONS` (:func:`contactlab.io.store.team.adjudicate`: each step
is a logged edit of the store's history, like ``contactlab adjudicate``).
:func:`compared_marks` gives both annotators' correspondences with a colour
per annotator, for the bodies drawn overlaid.

Events: ``changed(double or None)`` (the open pair's double annotation),
``agreement(figures)`` (its agreement, or None while unknown),
``decided(decision)``.
"""

from __future__ import annotations

import dataclasses

from contactlab.annotate.signature import Correspondence
from contactlab.io.store import team
from contactlab.workbench.events import Event

# Button labels of team.adjudicate's decisions ({first} and {second}: the annotators' names).
DECISIONS = {"first": "Accept {first}", "second": "Accept {second}", "merge": "Merge both",
             "send-back": "Send both back"}
# Colours of the marks by who made them: the first (primary) annotator, the second, both.
WHO_COLORS = {"first": (225, 50, 190), "second": (30, 175, 80), "both": (215, 155, 0)}


@dataclasses.dataclass(frozen=True)
class Mark:
    """One correspondence of the compared annotations and who made it (``first``, ``second`` or ``both``)."""

    correspondence: Correspondence
    who: str


def compared_marks(double: team.DoubleAnnotation) -> list[Mark]:
    """Both annotators' correspondences (the second's in the first's A/B order), each once, with who made it."""
    first = double.first_annotation
    second = double.second_annotation
    if (second.person_a, second.person_b) != (first.person_a, first.person_b):
        second = second.swapped()
    marks = [Mark(c, "both" if c in second.correspondences else "first") for c in first.correspondences]
    return marks + [Mark(c, "second") for c in second.correspondences if c not in first.correspondences]


def agreement_lines(figures: dict | None, names: tuple[str, str] = ("first", "second")) -> list[str]:
    """Short lines of one pair's :func:`~contactlab.annotate.agreement.pair_agreement` figures."""
    from contactlab.annotate.signature import CONTACT_CLASSES

    if not figures:
        return []
    classes = figures["contact_class"]
    shown = [CONTACT_CLASSES.get(c, "unset") for c in classes]
    same = "agree" if classes[0] == classes[1] else "differ"
    lines = [f"class: {names[0]} {shown[0]}, {names[1]} {shown[1]} ({same})"]
    regions = figures["regions"]
    lines.append(f"regions {'/'.join(regions)}:")
    for key, label in (("f1", "F1"), ("iou", "IoU"), ("kappa", "kappa")):
        lines.append(f"  {label} " + " / ".join(f"{scores[key]:.2f}" for scores in regions.values()))
    facets = figures.get("facets")
    if facets is not None:
        lines.append(f"facets: {facets['matched']} matched of {facets['first']} / {facets['second']} "
                     f"(F1 {facets['f1']:.2f})")
    return lines


class Adjudication:
    """See the module docstring. ``tolerance`` (m): how close along the surface two facets match."""

    def __init__(self, session, runner, tolerance: float = 0.05) -> None:
        self.session, self.runner, self.tolerance = session, runner, tolerance
        self.double: team.DoubleAnnotation | None = None
        self.figures: dict | None = None
        self.changed, self.agreement, self.decided = Event(), Event(), Event()
        self._distances = None
        self._generation = 0
        session.pair_opened.connect(lambda _pair: self.refresh())
        session.changed_elsewhere.connect(lambda _items, pairs: self.refresh() if session.pair_key in pairs else None)

    @property
    def names(self) -> tuple[str, str]:
        return (self.double.first, self.double.second) if self.double is not None else ("first", "second")

    def refresh(self) -> None:
        """Read the open pair's double annotation again and compute its agreement (in the runner)."""
        pair_id = self.session.pair_key
        found = [] if pair_id is None else team.double_annotated(self.session.project, pair_id)
        self.double = found[0] if found else None
        self.figures = None
        self._generation += 1
        self.changed.emit(self.double)
        self.agreement.emit(None)
        if self.double is not None:
            self._compute(self.double, self._generation)

    def _compute(self, double: team.DoubleAnnotation, generation: int) -> None:
        from contactlab.annotate.agreement import SurfaceDistances, pair_agreement

        needs_surface = any(c.face_a is not None for c in double.first_annotation.correspondences
                            + double.second_annotation.correspondences)
        body_model = self.session.project.body_model

        def work() -> dict:
            if needs_surface and self._distances is None:
                self._distances = SurfaceDistances.for_body_model(body_model, self.tolerance)
            return pair_agreement(double.first_annotation, double.second_annotation,
                                  self._distances if needs_surface else None)

        def done(figures: dict) -> None:
            if generation == self._generation:
                self.figures = {k: v for k, v in figures.items() if not k.startswith("_")}
                self.agreement.emit(self.figures)

        self.runner.run(work, done, lambda message: self.session.message.emit(f"Agreement: {message}", 8000))

    def marks(self) -> list[Mark]:
        return [] if self.double is None else compared_marks(self.double)

    def decide(self, decision: str, comment: str = "") -> bool:
        """Settle the open pair (``first``, ``second``, ``merge`` or ``send-back``); False when it is not double."""
        s = self.session
        if self.double is None or s.pair_key is None:
            return False
        if decision == "send-back" and not comment.strip():
            s.message.emit("Write a comment to send both annotations back", 5000)
            return False
        team.adjudicate(s.project, s.pair_key, decision, comment.strip())
        label = DECISIONS[decision].format(first=self.double.first, second=self.double.second)
        s.editor.reload()
        s.history.changed.emit()
        s.refresh_pairs()
        s.items_changed.emit()
        s.message.emit(f"{label}: stored by {s.user}", 5000)
        self.decided.emit(decision)
        self.refresh()
        return True
