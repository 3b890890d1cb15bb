"""Contact suggestions in the window: propose, then accept or dismiss with one key each.

``suggest_contacts`` (G) runs :func:`~contactlab.annotate.suggestions.suggest_contacts`
on the bodies the scene shows (the current fit, or a fit in progress); the
first proposal is marked white on both pick views and named in the status
bar; ``suggestion_accept`` (Y) adds it as a correspondence (an undoable edit,
which restarts a live fit) and ``suggestion_dismiss`` (N) skips it.
"""

from __future__ import annotations

from PySide6.QtCore import QObject, Signal

from contactlab.annotate.suggestions import SUGGEST_DISTANCE_M, Suggestion, suggest_contacts
from contactlab.app.controller import PickedPoint


class SuggestionCoordinator(QObject):
    """Holds the open pair's pending suggestions; see the module docstring."""

    changed = Signal()

    def __init__(self, window, threshold: float = SUGGEST_DISTANCE_M) -> None:
        super().__init__(window)
        self.window, self.threshold = window, threshold
        self.suggestions: list[Suggestion] = []
        self._pair = None
        window.controller.changed.connect(self._pair_changed)

    @property
    def current(self) -> Suggestion | None:
        return self.suggestions[0] if self.suggestions else None

    def suggest(self) -> int:
        """Propose the close region pairs of the shown bodies; returns how many."""
        w = self.window
        posed, ann = w._pair_vertices(), w.controller.annotation
        if posed is None or ann is None or w.scheme is None:
            w.statusBar().showMessage("No fitted bodies to suggest contacts from", 5000)
            return 0
        self._pair = w.controller.pair_key
        self.suggestions = suggest_contacts(posed[0], posed[1], w.model.faces, w.scheme.vertex_region,
                                            w.scheme.face_region, self.threshold, ann.correspondences)
        self._show()
        return len(self.suggestions)

    def accept(self) -> None:
        suggestion = self.current
        if suggestion is None:
            return
        self.suggestions.pop(0)
        self.window.controller.cancel()
        self.window.controller.add_correspondence(suggestion.correspondence)
        self._show()

    def dismiss(self) -> None:
        if self.current is not None:
            self.suggestions.pop(0)
            self._show()

    def _show(self) -> None:
        w, c = self.window, self.window.controller
        suggestion = self.current
        if suggestion is None:
            c.cancel()
            w.statusBar().showMessage("No (more) contact suggestions", 5000)
        else:
            corr = suggestion.correspondence
            c.pending = {"a": PickedPoint(corr.region_a, corr.face_a, corr.vertex_a),
                         "b": PickedPoint(corr.region_b, corr.face_b, corr.vertex_b)}
            c.pending_changed.emit()
            names = w.scheme.names
            w.statusBar().showMessage(
                f"Suggestion ({len(self.suggestions)} left): A {names[corr.region_a]} \u2194 B {names[corr.region_b]}, "
                f"{1000 * suggestion.distance:.0f} mm apart - Y accept, N dismiss")
        self.changed.emit()

    def _pair_changed(self) -> None:
        if self.suggestions and self.window.controller.pair_key != self._pair:
            self.suggestions = []
            self.changed.emit()
