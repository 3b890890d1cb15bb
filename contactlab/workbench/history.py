"""Undo and redo of one pair, read from the store's history (so they survive a restart).

The store logs every edit with its state before and after
(:meth:`~contactlab.io.store.Project.history`) and undoes or redoes one with
:meth:`~contactlab.io.store.Project.revert` / :meth:`~contactlab.io.store.Project.apply`.
:class:`History` rebuilds a pair's undo and redo stacks from that log each time
it is asked, the way :meth:`~contactlab.io.store.Project.undo_stack` does, but
only over the annotator's own steps: the app's annotation edits (action
``app: ...``) and the fits it kept (``fit.add`` of an accepted own fit of the
pair). A second annotator of a double-annotated pair edits and undoes their
own version of it (:mod:`contactlab.io.store.team`). Imports, command-line fits and reviews are never undone from the window.

The open item's own steps -- persons added, moved, resized or deleted,
keypoints moved or hidden, pairs created or deleted (actions ``app: ...`` on
a person, or a pair row that adds or deletes it) -- belong to every pair of
that item and to the item with no pair open: set :attr:`History.item_id`
and they join the pair's stacks in the order they were made.

A few steps live only in memory (dropping a proposed fit): :meth:`History.push_session_step`
records one; it can be undone while nothing was stored for the pair since.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

from contactlab.io.store import HistoryEntry, Project, team
from contactlab.workbench.events import Event

APP_PREFIX = "app: "
TYPING_STEPS = ("edit description", "edit comment")  # written every few keystrokes: undone as one burst
TYPING_GAP_S = 2.0


@dataclasses.dataclass
class SessionStep:
    """A step the store does not see (e.g. dropping a proposed fit)."""

    pair_id: int
    text: str
    undo: Callable[[], None]
    redo: Callable[[], None]
    mark: int  # the newest history id of the pair when the step was made (or undone)
    undone: bool = False


def step_text(entry: HistoryEntry) -> str:
    """What an undoable entry did, for menus and the history (``add correspondence 1``, ``keep fit``)."""
    if entry.entity == "fit":
        return "keep fit"
    return entry.action[len(APP_PREFIX):] if entry.action.startswith(APP_PREFIX) else entry.action


class History:
    """Per-pair undo/redo over the store; ``changed`` fires after every step."""

    def __init__(self, project: Project) -> None:
        self.project = project
        self.changed = Event()
        self._fit_pairs: dict[int, int] = {}  # fit id -> pair id, from the fit history seen so far
        self._fit_entries: list[HistoryEntry] = []
        self._fits_seen = 0
        self._session: list[SessionStep] = []
        self._pair_entries: dict[int, list[HistoryEntry]] = {}  # read once, then only the newer rows
        self.item_id: int | None = None  # the open item, whose own steps (persons, pairs made) join every stack
        self._item_entries: list[HistoryEntry] = []  # person and pair rows seen so far
        self._item_of: dict[tuple[str, int], int] = {}  # (entity, id) -> item id, from the rows that name it
        self._item_seen = 0
        self._persons_read: dict[int, int] = {}  # item id -> _item_seen when its persons were last read

    # -- the log ---------------------------------------------------------------
    def _fit_history(self, pair_id: int) -> list[HistoryEntry]:
        """The fit rows of ``pair_id``: every ``fit.*`` row of the fits ever added to it."""
        for entry in self.project.history(entity="fit", after_id=self._fits_seen):
            state = entry.after if isinstance(entry.after, dict) and "pair_id" in entry.after else entry.before
            if isinstance(state, dict) and "pair_id" in state and entry.entity_id is not None:
                self._fit_pairs[entry.entity_id] = int(state["pair_id"])
            self._fit_entries.append(entry)
            self._fits_seen = entry.id
        return [e for e in self._fit_entries if self._fit_pairs.get(e.entity_id) == pair_id]

    def _pair_history(self, pair_id: int) -> list[HistoryEntry]:
        """The rows of what the annotator edits of the pair: the pair, or their own version of it when they are
        its second annotator (:func:`contactlab.io.store.team.edited_entity`). Ids only grow, so only rows newer
        than those read are fetched."""
        entity, entity_id = team.edited_entity(self.project, pair_id)
        entries = self._pair_entries.setdefault((entity, entity_id), [])
        entries += self.project.history(entity=entity, entity_id=entity_id, after_id=entries[-1].id if entries else 0)
        return entries

    def _item_history(self, item_id: int | None) -> list[HistoryEntry]:
        """The item's own steps: its persons' rows and the rows that add or delete one of its pairs
        (with the undo and redo rows of both)."""
        if item_id is None:
            return []
        for entity in ("person", "pair"):
            for entry in self.project.history(entity=entity, after_id=self._item_seen):
                for state in (entry.before, entry.after):
                    if isinstance(state, dict) and "item_id" in state and entry.entity_id is not None:
                        self._item_of[(entity, entry.entity_id)] = int(state["item_id"])
                self._item_entries.append(entry)
        self._item_entries.sort(key=lambda e: e.id)
        if self._item_entries:
            self._item_seen = self._item_entries[-1].id
        if self._persons_read.get(item_id) != self._item_seen:  # its persons read again only after new rows
            for person in self.project.persons(item_id):
                self._item_of[("person", person.id)] = item_id
            self._persons_read[item_id] = self._item_seen
        by_id = {e.id: e for e in self._item_entries}
        return [e for e in self._item_entries if self._item_of.get((e.entity, e.entity_id)) == item_id
                and _item_step(by_id.get(e.ref, e) if e.action in ("undo", "redo") else e)]

    @staticmethod
    def _undoable(entry: HistoryEntry) -> bool:
        if entry.entity in ("pair", "version", "person"):
            return entry.action.startswith(APP_PREFIX)
        after = entry.after if isinstance(entry.after, dict) else {}
        return entry.action == "fit.add" and after.get("kind") == "fit" and bool(after.get("accepted"))

    def stacks(self, pair_id: int) -> tuple[list[HistoryEntry], list[HistoryEntry]]:
        """(done, undone) of the pair: ``done[-1]`` is the next undo, ``undone[-1]`` the next redo."""
        own = (self._pair_history(pair_id) + self._fit_history(pair_id)) if pair_id is not None else []
        entries = sorted({e.id: e for e in own + self._item_history(self.item_id)}.values(), key=lambda e: e.id)
        by_id = {e.id: e for e in entries}
        done: dict[int, HistoryEntry] = {}  # by id, in stack order (a list's `in` compared whole entries: O(n^2))
        undone: dict[int, HistoryEntry] = {}
        for entry in entries:
            target = by_id.get(entry.ref)
            if entry.action == "undo" and target is not None and target.id in done:
                undone[target.id] = done.pop(target.id)
            elif entry.action == "redo" and target is not None and target.id in undone:
                done[target.id] = undone.pop(target.id)
            elif entry.action not in ("undo", "redo") and self._undoable(entry):
                done[entry.id] = entry
                undone.clear()
        return list(done.values()), list(undone.values())

    def _newest_id(self, pair_id: int) -> int:
        entries = self._pair_history(pair_id)[-1:] + self._fit_history(pair_id)[-1:] + \
            self._item_history(self.item_id)[-1:]
        return max((e.id for e in entries), default=0)

    # -- session steps -----------------------------------------------------------
    def push_session_step(self, pair_id: int, text: str, undo: Callable[[], None], redo: Callable[[], None]) -> None:
        """Record a step done in memory only (its ``redo`` has already been done)."""
        self._session = [s for s in self._session if s.pair_id != pair_id]
        self._session.append(SessionStep(pair_id, text, undo, redo, self._newest_id(pair_id)))
        self.changed.emit()

    def _session_step(self, pair_id: int, undone: bool) -> SessionStep | None:
        step = next((s for s in self._session if s.pair_id == pair_id), None)
        if step is None or step.undone != undone or step.mark != self._newest_id(pair_id):
            return None
        return step

    # -- undo / redo ---------------------------------------------------------------
    def step_texts(self, pair_id: int | None) -> tuple[str | None, str | None]:
        """(:meth:`undo_text`, :meth:`redo_text`) from one read of the stacks (the Edit menu after each step)."""
        if pair_id is None and self.item_id is None:
            return None, None
        steps = [None if pair_id is None else self._session_step(pair_id, undone=flag) for flag in (False, True)]
        if all(step is None for step in steps):
            done, undone = self.stacks(pair_id)
            return (step_text(done[-1]) if done else None), (step_text(undone[-1]) if undone else None)
        return self.undo_text(pair_id), self.redo_text(pair_id)

    def undo_text(self, pair_id: int | None) -> str | None:
        if pair_id is None and self.item_id is None:
            return None
        step = None if pair_id is None else self._session_step(pair_id, undone=False)
        if step is not None:
            return step.text
        done, _ = self.stacks(pair_id)
        return step_text(done[-1]) if done else None

    def redo_text(self, pair_id: int | None) -> str | None:
        if pair_id is None and self.item_id is None:
            return None
        step = None if pair_id is None else self._session_step(pair_id, undone=True)
        if step is not None:
            return step.text
        _, undone = self.stacks(pair_id)
        return step_text(undone[-1]) if undone else None

    def undo(self, pair_id: int | None) -> HistoryEntry | SessionStep | None:
        """Undo the pair's newest step; returns it (None: nothing to undo)."""
        step = None if pair_id is None else self._session_step(pair_id, undone=False)
        if step is not None:
            step.undo()
            step.undone = True
            self.changed.emit()
            return step
        done, _ = self.stacks(pair_id)
        if not done:
            return None
        for entry in self._burst(done):
            self.project.revert(entry)
        self.changed.emit()
        return done[-1]

    def redo(self, pair_id: int | None) -> HistoryEntry | SessionStep | None:
        """Redo the pair's newest undone step; returns it (None: nothing to redo)."""
        step = None if pair_id is None else self._session_step(pair_id, undone=True)
        if step is not None:
            step.redo()
            step.undone = False
            self.changed.emit()
            return step
        _, undone = self.stacks(pair_id)
        if not undone:
            return None
        for entry in self._burst(undone):
            self.project.apply(entry)
        self.changed.emit()
        return undone[-1]

    @staticmethod
    def _burst(stack: list[HistoryEntry]) -> list[HistoryEntry]:
        """The top of ``stack`` and, for typed text, the writes of the same burst of typing below it
        (same field, each within :data:`TYPING_GAP_S` of the next), newest first."""
        burst = [stack[-1]]
        if step_text(stack[-1]) in TYPING_STEPS:
            for entry in reversed(stack[:-1]):
                if step_text(entry) != step_text(burst[-1]) or abs(burst[-1].time - entry.time) > TYPING_GAP_S:
                    break
                burst.append(entry)
        return burst

    def record_extra(self, pair_id: int, key: str, value, text: str) -> HistoryEntry:
        """Store one key of the pair's ``extra`` (e.g. the fit hint) as the annotator's step ``text``."""
        entry = self.project.set_pair_extra(pair_id, key, value, APP_PREFIX + text)
        self.changed.emit()
        return entry

    def record(self, pair_id: int, change, text: str) -> HistoryEntry:
        """Store an annotation edit of the pair (one transaction) as the annotator's step ``text``."""
        entry = team.update_for(self.project, pair_id, change, action=APP_PREFIX + text)
        self.changed.emit()
        return entry


def _item_step(entry: HistoryEntry) -> bool:
    """An item's own step: an edit of a person, or a pair's creation or deletion (not a pair's annotation)."""
    return entry.entity == "person" or entry.before is None or entry.after is None
