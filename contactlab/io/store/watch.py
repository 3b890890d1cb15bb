"""Noticing edits other people (or processes) make to a project, so a view can redraw what changed.

:class:`ChangeWatcher` remembers the newest history row it has seen;
:meth:`ChangeWatcher.poll` returns the rows written since by anyone but
this :class:`~contactlab.io.store.Project` object, and
:meth:`ChangeWatcher.wait` blocks until there may be some (PostgreSQL:
``LISTEN`` for the store's ``NOTIFY``; SQLite: a short sleep, then a poll).
:func:`touched` says which items and pairs those rows changed. No Qt: the
window's session calls :meth:`ChangeWatcher.news` from a timer
(:meth:`contactlab.workbench.session.Session.poll_changes`) and redraws the
items and pairs it shows.
"""

from __future__ import annotations

import time

from contactlab.io.store.project import Project
from contactlab.io.store.records import HistoryEntry

POLL_INTERVAL_S = 0.5


class ChangeWatcher:
    """Edits made to ``project`` by others since the watcher was made (or last polled)."""

    def __init__(self, project: Project) -> None:
        self.project = project
        self._listener = None
        if project.is_server:  # listening before reading the newest id: no edit falls between the two
            from contactlab.io.store.postgres import Listener

            self._listener = Listener(project._db.url)
        latest = project._run("SELECT MAX(id) FROM history").fetchone()
        self.last_id = int(latest[0] or 0) if latest else 0

    def poll(self) -> list[HistoryEntry]:
        """History rows written since the last poll, except this project object's own edits."""
        entries = self.project.history(after_id=self.last_id)
        if entries:
            self.last_id = entries[-1].id
        return [e for e in entries if e.id not in self.project._own_history]

    def news(self) -> list[HistoryEntry]:
        """:meth:`poll` without blocking, cheap enough for a timer: on PostgreSQL the history is read only
        when a notification came since the last call (SQLite: always)."""
        if self._listener is not None and not self._listener.wait(0):
            return []
        return self.poll()

    def wait(self, timeout: float = POLL_INTERVAL_S) -> list[HistoryEntry]:
        """Block up to ``timeout`` seconds for edits by others, then :meth:`poll`."""
        if self._listener is not None:
            self._listener.wait(timeout)
        else:
            time.sleep(min(timeout, POLL_INTERVAL_S))
        return self.poll()

    def close(self) -> None:
        if self._listener is not None:
            self._listener.close()
            self._listener = None


def touched(project: Project, entries: list[HistoryEntry]) -> tuple[set[int], set[int]]:
    """(item ids, pair ids) whose shown state the history rows changed (an import or assignment: every item)."""
    items: set[int] = set()
    pairs: set[int] = set()
    for entry in entries:
        state = entry.after if isinstance(entry.after, dict) else entry.before if isinstance(entry.before, dict) else {}
        if entry.entity == "item" and entry.entity_id is not None:
            items.add(entry.entity_id)
        elif entry.entity == "pair" and entry.entity_id is not None:
            pairs.add(entry.entity_id)
            if "item_id" in state:
                items.add(state["item_id"])
        elif entry.entity in ("person", "fit", "version"):
            if "item_id" in state:
                items.add(state["item_id"])
            if "pair_id" in state:
                pairs.add(state["pair_id"])
        elif entry.entity == "project":
            items.update(item.id for item in project.items())
    for pair_id in pairs:
        row = project._run("SELECT item_id FROM pairs WHERE id = ?", (pair_id,)).fetchone()
        if row is not None:
            items.add(row[0])
    return items, pairs
