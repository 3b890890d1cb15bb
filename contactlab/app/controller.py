"""Turns picks and panel edits into undoable commands on the project store.

Every edit is a :class:`PairEdit`: the pair's annotation before and after
(immutable :class:`~contactlab.annotate.signature.PairAnnotation` values,
changed by the domain's own methods). ``redo`` and ``undo`` each write one
state to the store at once, so a killed app loses nothing. Widgets only call
the controller's methods and redraw on its ``changed`` signal.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Protocol

from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QUndoCommand, QUndoStack

from contactlab.annotate.signature import CONTACT_CLASSES, Correspondence, PairAnnotation

SIDES = ("a", "b")
MODES = ("region", "facet")


class PairStore(Protocol):
    """What the controller needs of the store: read and write one pair's annotation."""

    def load_pair(self, pair_key: int) -> PairAnnotation: ...

    def save_pair(self, pair_key: int, annotation: PairAnnotation, action: str) -> None: ...


@dataclasses.dataclass(frozen=True)
class PickedPoint:
    """One side of a correspondence being made."""

    region: int
    face: int | None
    vertex: int | None


class FitStore(Protocol):
    """What keeping a fit needs of the store: add a fit, take it out again, put it back."""

    def add_fit(self, pair_key: int, params: dict, metrics: dict) -> object: ...

    def remove_fit(self, token: object) -> None: ...

    def restore_fit(self, token: object) -> None: ...


class KeepFit(QUndoCommand):
    """Store a finished fit as the pair's accepted fit; undo removes it and offers it again."""

    def __init__(self, controller: "AnnotationController", candidate) -> None:
        super().__init__(f"keep fit ({candidate.iterations} steps)")
        self._controller, self._candidate = controller, candidate
        self.token = None

    def redo(self) -> None:
        store, c = self._controller.store, self._candidate
        if self.token is None:
            self.token = store.add_fit(c.pair_key, c.params_by_person(), c.metrics)
        else:
            store.restore_fit(self.token)
        self._controller._set_candidate(c.pair_key, None)

    def undo(self) -> None:
        self._controller.store.remove_fit(self.token)
        self._controller._set_candidate(self._candidate.pair_key, self._candidate)


class RevertFit(QUndoCommand):
    """Drop a finished fit (the stored one stays); undo offers it again."""

    def __init__(self, controller: "AnnotationController", candidate) -> None:
        super().__init__("revert fit")
        self._controller, self._candidate = controller, candidate

    def redo(self) -> None:
        self._controller._set_candidate(self._candidate.pair_key, None)

    def undo(self) -> None:
        self._controller._set_candidate(self._candidate.pair_key, self._candidate)


class PairEdit(QUndoCommand):
    """One edit of one pair: sets ``after`` on redo and ``before`` on undo, saving each."""

    def __init__(self, controller: "AnnotationController", pair_key: int, before: PairAnnotation,
                 after: PairAnnotation, text: str) -> None:
        super().__init__(text)
        self._controller, self._pair_key = controller, pair_key
        self._before, self._after = before, after

    def redo(self) -> None:
        self._controller._apply(self._pair_key, self._after, f"redo: {self.text()}")

    def undo(self) -> None:
        self._controller._apply(self._pair_key, self._before, f"undo: {self.text()}")


class AnnotationController(QObject):
    """The annotation state of the open pair and the edits on it.

    Attributes:
        undo_stack: every edit of the session (across pairs).
        mode: ``region`` (a pick takes the region) or ``facet`` (face and vertex too).
        pending: the picks waiting for their other side, per side.
        selected: index of the selected correspondence, or None.
        candidate: a finished fit of the open pair waiting to be kept or reverted.
    """

    changed = Signal()  # the annotation of the open pair changed
    pending_changed = Signal()  # a pick waits for its other side, or selection changed
    mode_changed = Signal(str)
    fit_changed = Signal()  # the candidate or the stored fits of the open pair changed

    def __init__(self, store: PairStore, mirror_scheme=None, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.store = store
        self.mirror_scheme = mirror_scheme
        self.undo_stack = QUndoStack(self)
        self.mode = "facet"
        self.pair_key: int | None = None
        self.annotation: PairAnnotation | None = None
        self.pending: dict[str, PickedPoint | None] = {"a": None, "b": None}
        self.selected: int | None = None
        self.candidate = None
        self._on_pair_switch: Callable[[int], None] | None = None

    # -- state ---------------------------------------------------------------
    def open_pair(self, pair_key: int | None) -> None:
        """Make ``pair_key`` the pair being edited (None: no pair)."""
        self.pair_key = pair_key
        self.annotation = None if pair_key is None else self.store.load_pair(pair_key)
        self.pending = {"a": None, "b": None}
        self.selected = None
        self.candidate = None
        self.changed.emit()
        self.pending_changed.emit()

    def set_pair_switch_hook(self, hook: Callable[[int], None]) -> None:
        """Called with a pair key when undo/redo touches a pair that is not open."""
        self._on_pair_switch = hook

    def set_mode(self, mode: str) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}")
        if mode != self.mode:
            self.mode = mode
            self.pending = {"a": None, "b": None}
            self.mode_changed.emit(mode)
            self.pending_changed.emit()

    def cancel(self) -> None:
        """Forget a waiting pick and the selection."""
        self.pending = {"a": None, "b": None}
        self.selected = None
        self.pending_changed.emit()

    def select(self, index: int | None) -> None:
        self.selected = index
        self.pending_changed.emit()

    # -- picks ---------------------------------------------------------------
    def pick(self, side: str, face: int, vertex: int, region: int) -> None:
        """A click on ``side``'s body: edits the selected correspondence, else pairs up picks."""
        if self.annotation is None or region < 0:
            return
        point = PickedPoint(region, face, vertex) if self.mode == "facet" else PickedPoint(region, None, None)
        if self.selected is not None:
            index, self.selected = self.selected, None
            self._replace_side(index, side, point)
            self.pending_changed.emit()
            return
        self.pending[side] = point
        if self.pending["a"] is not None and self.pending["b"] is not None:
            a, b = self.pending["a"], self.pending["b"]
            self.pending = {"a": None, "b": None}
            self.add_correspondence(Correspondence(a.region, b.region, a.face, b.face, a.vertex, b.vertex))
        self.pending_changed.emit()

    def _replace_side(self, index: int, side: str, point: PickedPoint) -> None:
        old = self.annotation.correspondences[index]
        fields = {f"region_{side}": point.region, f"face_{side}": point.face, f"vertex_{side}": point.vertex}
        new = dataclasses.replace(old, **fields)
        corrs = list(self.annotation.correspondences)
        corrs[index] = new
        self._edit(self.annotation.replace(correspondences=tuple(corrs)), f"edit correspondence {index + 1}")

    # -- edits ---------------------------------------------------------------
    def add_correspondence(self, correspondence: Correspondence) -> None:
        self._edit(self.annotation.with_correspondence(correspondence),
                   f"add correspondence {len(self.annotation.correspondences) + 1}")

    def delete_correspondence(self, index: int | None = None) -> None:
        index = self.selected if index is None else index
        if self.annotation is None or index is None or not 0 <= index < len(self.annotation.correspondences):
            return
        self.selected = None
        self._edit(self.annotation.without_correspondence(index), f"delete correspondence {index + 1}")

    def mirror(self) -> None:
        if self.annotation is not None and self.mirror_scheme is not None:
            self._edit(self.annotation.mirrored(self.mirror_scheme), "mirror left-right")

    def swap(self) -> None:
        if self.annotation is not None:
            self._edit(self.annotation.swapped(), "swap persons A and B")

    def set_contact_class(self, contact_class: int) -> None:
        if self.annotation is not None and contact_class != self.annotation.contact_class:
            self._edit(self.annotation.replace(contact_class=contact_class),
                       f"class: {CONTACT_CLASSES[contact_class]}")

    def set_description(self, text: str) -> None:
        if self.annotation is not None and text != self.annotation.description:
            self._edit(self.annotation.replace(description=text), "edit description")

    def set_comment(self, text: str) -> None:
        if self.annotation is not None and text != self.annotation.comment:
            self._edit(self.annotation.replace(comment=text), "edit comment")

    # -- fits ----------------------------------------------------------------
    def offer_fit(self, candidate) -> None:
        """A finished fit of the open pair: shown until kept or reverted (not an edit)."""
        if candidate.pair_key == self.pair_key:
            self._set_candidate(self.pair_key, candidate)

    def keep_fit(self) -> bool:
        """Store the candidate fit (one undoable step); refuses one made for older correspondences."""
        c = self.candidate
        if c is None or self.annotation is None or tuple(c.correspondences) != self.annotation.correspondences:
            return False
        self.undo_stack.push(KeepFit(self, c))
        return True

    def revert_fit(self) -> bool:
        """Drop the candidate fit (one undoable step)."""
        if self.candidate is None:
            return False
        self.undo_stack.push(RevertFit(self, self.candidate))
        return True

    def _set_candidate(self, pair_key: int, candidate) -> None:
        if pair_key != self.pair_key and self._on_pair_switch is not None:
            self._on_pair_switch(pair_key)
        if pair_key == self.pair_key:
            self.candidate = candidate
            self.fit_changed.emit()

    def _edit(self, after: PairAnnotation, text: str) -> None:
        self.undo_stack.push(PairEdit(self, self.pair_key, self.annotation, after, text))

    def _apply(self, pair_key: int, annotation: PairAnnotation, action: str) -> None:
        self.store.save_pair(pair_key, annotation, action)
        if pair_key != self.pair_key and self._on_pair_switch is not None:
            self._on_pair_switch(pair_key)
        if pair_key == self.pair_key:
            self.annotation = annotation
            if self.selected is not None and self.selected >= len(annotation.correspondences):
                self.selected = None
            self.changed.emit()
