"""Noticing edits other people (or processes) make to a project, so a view can redraw what changed.

:class:`ChangeWatcher` remembers the newest history row it has seen;
:meth:`ChangeWatcher.poll` returns the rows written since by anyone but
this :class:`~contactlab.io.store.Project` object, and
:meth:`ChangeWatcher.wait` blocks until there may be some (PostgreSQL:
``LISTEN`` for the store's ``NOTIFY``; SQLite: a short sleep, then a poll).
:func:`touched` says which items and pairs those rows changed. History ids
are not always committed in order (PostgreSQL runs edits of different pairs
side by side), so an id skipped below the newest seen is looked for again
for :data:`GAP_WAIT_S`. No Qt: the
window's session calls :meth:`ChangeWatcher.news` from a timer
(:meth:`contactlab.workbench.session.Session.poll_changes`) and redraws the
items and pairs it shows.
"""

from __future__ import annotations

import time

from contactlab.io.store import history
from contactlab.io.store.project import Project
from contactlab.io.store.records import HistoryEntry

POLL_INTERVAL_S = 0.5
# On PostgreSQL, edits of different entities commit side by side, so a history id can become visible after a
# higher one: an id missing below the newest seen is looked for again for this long (then it was rolled back).
GAP_WAIT_S = 30.0
MAX_GAPS = 10_000


class ChangeWatcher:
    """Edits made to ``project`` by others since the watcher was made (or last polled)."""

    def __init__(self, project: Project) -> None:
        self.project = project
        self._gaps: dict[int, float] = {}  # history id not seen yet below last_id -> when it was first missed
        self._listener = None
        if project.is_server:  # listening before reading the newest id: no edit falls between the two
            from contactlab.io.store.postgres import Listener

            self._listener = Listener(project._db.url)
        latest = project._run("SELECT MAX(id) FROM history").fetchone()
        self.last_id = int(latest[0] or 0) if latest else 0

    def poll(self) -> list[HistoryEntry]:
        """History rows written since the last poll (late commits of lower ids too), except this project
        object's own edits."""
        now = time.monotonic()
        entries = self._late() + self.project.history(after_id=self.last_id)
        newest = max((e.id for e in entries), default=self.last_id)
        if newest > self.last_id:
            seen = {e.id for e in entries}
            missing = [i for i in range(self.last_id + 1, newest) if i not in seen][-MAX_GAPS:]
            self._gaps.update((i, now) for i in missing)
            self.last_id = newest
        self._gaps = {i: t for i, t in self._gaps.items() if now - t < GAP_WAIT_S}
        return sorted((e for e in entries if e.id not in self.project._own_history), key=lambda e: e.id)

    def _late(self) -> list[HistoryEntry]:
        """The rows of ids skipped earlier that have committed since."""
        if not self._gaps:
            return []
        ids = sorted(self._gaps)
        rows = self.project._run(f"SELECT {history.HISTORY_COLUMNS} FROM history WHERE id IN "
                                 f"({','.join('?' * len(ids))}) ORDER BY id", ids)
        found = [history.history_entry(row) for row in rows]
        for entry in found:
            self._gaps.pop(entry.id, None)
        return found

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
