"""The open pair's annotation and every edit on it (no Qt).

Picks pair up into correspondences; panel edits (class, description,
comment), mirror, swap and delete change the pair's immutable
:class:`~contactlab.annotate.signature.PairAnnotation` through the domain's
own methods. Every edit is written to the store at once, as one step of the
pair's :class:`~contactlab.workbench.history.History`, so a killed app loses
nothing and undo works after a restart. A finished fit (the *candidate*) is
shown until kept (an undoable step that stores it) or reverted (a step kept
in memory).

On a video item (:mod:`contactlab.workbench.timeline`, the ``frame_signature`` hook) the picks at a
frame inside a contact span edit that frame's signature (region pairs, as ``contactlab span set``);
:attr:`Editor.correspondences` is what the picks edit and the window shows.

Undo and redo also reach the open item's own steps (persons, keypoints,
pairs made or deleted: :mod:`contactlab.workbench.persons`), with or without
a pair open; undoing one fires ``item_changed(entry)``.

Events: ``changed`` (the annotation), ``pending_changed`` (picks waiting,
selection), ``mode_changed(mode)``, ``fit_changed`` (candidate or stored fits),
``item_changed(entry)`` (an undo or redo changed the item's persons or pairs).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from contactlab.annotate.signature import CONTACT_CLASSES, Correspondence, PairAnnotation
from contactlab.fit.measures import json_safe
from contactlab.io.store import HistoryEntry, Project, team
from contactlab.workbench.events import Event
from contactlab.workbench.history import History

SIDES = ("a", "b")
MODES = ("region", "facet")


@dataclasses.dataclass(frozen=True)
class PickedPoint:
    """One side of a correspondence being made."""

    region: int
    face: int | None
    vertex: int | None


class Editor:
    """See the module docstring.

    Attributes:
        mode: ``region`` (a pick takes the region) or ``facet`` (face and vertex too).
        pair_key: the open pair's id (None: no pair).
        pending: the picks waiting for their other side, per side.
        selected: index of the selected correspondence, or None.
        candidate: a finished fit of the open pair waiting to be kept or reverted.
    """

    def __init__(self, project: Project, history: History | None = None, mirror_scheme=None) -> None:
        self.project = project
        self.history = history or History(project)
        self.mirror_scheme = mirror_scheme
        self.mode = "facet"
        self.pair_key: int | None = None
        self.annotation: PairAnnotation | None = None
        self.pending: dict[str, PickedPoint | None] = {"a": None, "b": None}
        self.selected: int | None = None
        self.candidate = None
        self._kept: dict[int, object] = {}  # history id of a kept fit -> the candidate it stored
        self.frame_signature = None  # a video's Timeline: frame_correspondences(), set_frame_signature(...)
        self.changed, self.pending_changed, self.mode_changed, self.fit_changed = Event(), Event(), Event(), Event()
        self.item_changed = Event()

    # -- state ---------------------------------------------------------------
    def open_pair(self, pair_key: int | None) -> None:
        """Make ``pair_key`` the pair being edited (None: no pair)."""
        self.pair_key = pair_key
        self.annotation = None if pair_key is None else team.annotation_for(self.project, pair_key)
        self.pending = {"a": None, "b": None}
        self.selected = None
        self.candidate = None
        self.changed.emit()
        self.pending_changed.emit()

    def reload(self) -> None:
        """Read the open pair again (the store changed under it, e.g. an undo)."""
        if self.pair_key is not None:
            self.annotation = team.annotation_for(self.project, self.pair_key)
            if self.selected is not None and self.selected >= len(self.annotation.correspondences):
                self.selected = None
            self.changed.emit()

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

    def set_pending(self, a: PickedPoint | None, b: PickedPoint | None) -> None:
        """Mark both sides as picked (a suggestion shown before it is accepted)."""
        self.pending = {"a": a, "b": b}
        self.pending_changed.emit()

    @property
    def correspondences(self) -> tuple[Correspondence, ...]:
        """What the picks edit and the window shows: the signature of the span at a video's current frame
        (region pairs), else the pair's own correspondences."""
        frame = self._frame_correspondences()
        if frame is not None:
            return frame
        return self.annotation.correspondences if self.annotation is not None else ()

    def _frame_correspondences(self) -> tuple[Correspondence, ...] | None:
        hook = self.frame_signature
        return None if hook is None or self.annotation is None else hook.frame_correspondences()

    def frame_moved(self) -> None:
        """A video's current frame or its spans changed: what the picks edit may have changed."""
        if self.selected is not None and self.selected >= len(self.correspondences):
            self.selected = None
        self.changed.emit()
        self.pending_changed.emit()

    def _edit_correspondences(self, corrs: tuple[Correspondence, ...], text: str) -> None:
        """Store edited correspondences: the frame's span signature on a video frame, else the pair's."""
        if self._frame_correspondences() is not None:
            self.frame_signature.set_frame_signature(tuple((c.region_a, c.region_b) for c in corrs), text)
            if self.selected is not None and self.selected >= len(self.correspondences):
                self.selected = None
            return
        self._edit(self.annotation.replace(correspondences=tuple(corrs)), text)

    # -- picks ---------------------------------------------------------------
    def pick(self, side: str, face: int, vertex: int, region: int) -> None:
        """A click on ``side``'s body: edits the selected correspondence, else pairs up picks."""
        if self.annotation is None or region < 0:
            return
        point = PickedPoint(region, face, vertex) if self.mode == "facet" else PickedPoint(region, None, None)
        if self.frame_signature is not None:
            self.frame_signature.picked()  # outside every span of a video: says what the picks edit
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
        corrs = list(self.correspondences)
        fields = {f"region_{side}": point.region, f"face_{side}": point.face, f"vertex_{side}": point.vertex}
        corrs[index] = dataclasses.replace(corrs[index], **fields)
        self._edit_correspondences(tuple(corrs), f"edit correspondence {index + 1}")

    # -- edits ---------------------------------------------------------------
    def add_correspondence(self, correspondence: Correspondence) -> None:
        if self._frame_correspondences() is not None:
            corrs = self.correspondences
            self._edit_correspondences((*corrs, correspondence), f"add correspondence {len(corrs) + 1}")
        elif self.annotation is not None:
            self._edit(self.annotation.with_correspondence(correspondence),
                       f"add correspondence {len(self.annotation.correspondences) + 1}")

    def delete_correspondence(self, index: int | None = None) -> None:
        index = self.selected if index is None else index
        if self.annotation is None or index is None or not 0 <= index < len(self.correspondences):
            return
        self.selected = None
        if self._frame_correspondences() is not None:
            corrs = self.correspondences
            self._edit_correspondences(corrs[:index] + corrs[index + 1:], f"delete correspondence {index + 1}")
            return
        self._edit(self.annotation.without_correspondence(index), f"delete correspondence {index + 1}")

    def mirror(self) -> None:
        if self.annotation is not None and self.mirror_scheme is not None:
            self._edit(self.annotation.mirrored(self.mirror_scheme), "mirror left-right")

    def swap(self) -> None:
        if self.annotation is not None:
            self._edit(self.annotation.swapped(), "swap persons A and B")

    def set_contact_class(self, contact_class: int) -> None:
        if self.annotation is not None and contact_class != self.annotation.contact_class:
            self._edit(self.annotation.replace(contact_class=contact_class), f"class: {CONTACT_CLASSES[contact_class]}")

    def set_description(self, text: str) -> None:
        if self.annotation is not None and text != self.annotation.description:
            self._edit(self.annotation.replace(description=text), "edit description")

    def set_comment(self, text: str) -> None:
        if self.annotation is not None and text != self.annotation.comment:
            self._edit(self.annotation.replace(comment=text), "edit comment")

    def _edit(self, after: PairAnnotation, text: str) -> None:
        self.history.record(self.pair_key, lambda _current: after, text)
        self.annotation = after
        if self.selected is not None and self.selected >= len(after.correspondences):
            self.selected = None
        self.changed.emit()

    # -- the fit hint (as ``contactlab fit-hint``: the next fit reads it) ----------------
    def fit_hint(self) -> dict | None:
        """The open pair's hint, ``{"flip": [person ids], "front": person id or None}`` (None: no pair)."""
        from contactlab.errors import ContactLabError
        from contactlab.fit.jobs import pair_hint

        if self.pair_key is None:
            return None
        try:
            return pair_hint(self.project.pair(self.pair_key))
        except ContactLabError:  # an undo just deleted the open pair (the session opens another)
            return None

    def _role_person(self, role: str) -> int:
        return self.annotation.person_a if role == "A" else self.annotation.person_b

    def flip_facing(self, role: str) -> bool:
        """Toggle "person ``role`` (A or B) faces the other way" in the hint; False without a pair."""
        hint = self.fit_hint()
        if hint is None:
            return False
        person = self._role_person(role)
        flips = set(hint["flip"]) ^ {person}
        on = person in flips
        self._store_hint(hint | {"flip": sorted(flips)}, f"fit hint: flip {role}" + ("" if on else " off"))
        return True

    def set_front(self, role: str) -> bool:
        """Toggle "person ``role`` is in front" in the hint (the other one is then behind)."""
        hint = self.fit_hint()
        if hint is None:
            return False
        person = self._role_person(role)
        front = None if hint["front"] == person else person
        self._store_hint(hint | {"front": front}, f"fit hint: {role} in front" + ("" if front is not None else " off"))
        return True

    def _store_hint(self, hint: dict, text: str) -> None:
        from contactlab.fit.jobs import HINT_KEY

        empty = not hint["flip"] and hint["front"] is None
        self.history.record_extra(self.pair_key, HINT_KEY, None if empty else hint, text)

    # -- undo / redo -----------------------------------------------------------
    def undo(self) -> bool:
        """Undo the open pair's newest step (after a restart too); False when there is none."""
        return self._step(self.history.undo)

    def redo(self) -> bool:
        return self._step(self.history.redo)

    def _step(self, action) -> bool:
        if self.pair_key is None and self.history.item_id is None:
            return False
        done = action(self.pair_key)
        if isinstance(done, HistoryEntry):
            if done.entity == "person" or (done.entity == "pair" and (done.before is None or done.after is None)):
                self.item_changed.emit(done)
            elif done.entity == "fit":
                undone = action == self.history.undo
                self.candidate = self._kept.get(done.id) if undone else None
                self.fit_changed.emit()
            else:
                self.reload()
        return done is not None

    # -- fits ----------------------------------------------------------------
    def offer_fit(self, candidate) -> None:
        """A finished fit of the open pair: shown until kept or reverted (not an edit)."""
        if candidate.pair_key == self.pair_key:
            self.candidate = candidate
            self.fit_changed.emit()

    def drop_candidate(self) -> None:
        """Forget the proposal without a step (a newer fit replaces it)."""
        self.candidate = None

    def keep_fit(self) -> bool:
        """Store the candidate fit (one undoable step); refuses one made for older correspondences. The
        image's other pairs fitted with it are stored too (one body per person; each pair undoes its own)."""
        c = self.candidate
        if c is None or self.annotation is None or tuple(c.correspondences) != self.correspondences:
            return False
        with self.project.edits():
            fit_id = self.project.add_fit(c.pair_key, c.params_by_person(), json_safe(c.metrics), kind="fit",
                                          accepted=True)
            for other in c.other_fits:
                self.project.add_fit(other["pair_id"], other["params"], json_safe(other["metrics"]), kind="fit",
                                     accepted=True)
        entry = next(e for e in self.project.history(entity="fit", entity_id=fit_id) if e.action == "fit.add")
        self._kept[entry.id] = c
        self.candidate = None
        self.history.changed.emit()
        self.fit_changed.emit()
        return True

    def revert_fit(self) -> bool:
        """Drop the candidate fit (a step undone by offering it again)."""
        c, pair = self.candidate, self.pair_key
        if c is None:
            return False

        def offer() -> None:
            if self.pair_key == pair:
                self.candidate = c
                self.fit_changed.emit()

        def drop() -> None:
            if self.pair_key == pair:
                self.candidate = None
                self.fit_changed.emit()

        drop()
        self.history.push_session_step(pair, "revert fit", offer, drop)
        return True
