"""The review rule: each pair's review state, and an item's from all its pairs (pure, no store).

A reviewer decides pairs, not items. A pair is

- ``waiting`` when it has an own fit and no decision yet, or it was sent back
  and has a fit newer than that review (the annotator fitted it again);
- ``sent_back`` when the reviewer asked for changes and no newer fit exists;
- ``accepted`` / ``rejected`` once decided;
- ``not_fitted`` when it has no own fit and no decision.

An item is ``waiting`` while one of its pairs waits, else ``sent_back`` while
one is sent back, else ``reviewed`` when every pair is decided (``rejected``
when every one was rejected), else ``open`` (some pair is not fitted yet).
The window's review queue and counts, ``contactlab status`` and the summary
export all read these functions, so they always agree.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from typing import Iterable, Mapping, Sequence

PAIR_STATES = ("waiting", "sent_back", "accepted", "rejected", "not_fitted")
ITEM_STATES = ("waiting", "sent_back", "reviewed", "rejected", "open")
# The item status an item's review state sets (None: leave the annotator's status alone).
ITEM_STATUS_OF = {"waiting": None, "open": None, "sent_back": "in_progress", "reviewed": "reviewed",
                  "rejected": "rejected"}
# Review decision -> the pair's stored review status.
DECISION_STATUS = {"accept": "accepted", "send_back": "needs_changes", "reject": "rejected"}


@dataclasses.dataclass(frozen=True)
class PairFacts:
    """What the rule needs of one pair: its stored review status, the creation times of its own
    fits, and the time of its newest review (None: never reviewed)."""

    review_status: str
    fit_times: tuple[float, ...] = ()
    last_reviewed: float | None = None


def pair_state(facts: PairFacts) -> str:
    """One of :data:`PAIR_STATES` (see the module docstring)."""
    if facts.review_status in ("accepted", "rejected"):
        return facts.review_status
    if facts.review_status == "needs_changes":
        refitted = facts.fit_times and facts.last_reviewed is not None and max(facts.fit_times) > facts.last_reviewed
        return "waiting" if refitted else "sent_back"
    return "waiting" if facts.fit_times else "not_fitted"


def item_state(pair_states: Sequence[str]) -> str:
    """One of :data:`ITEM_STATES` from the states of all the item's pairs."""
    if "waiting" in pair_states:
        return "waiting"
    if "sent_back" in pair_states:
        return "sent_back"
    if pair_states and all(s in ("accepted", "rejected") for s in pair_states):
        return "rejected" if all(s == "rejected" for s in pair_states) else "reviewed"
    return "open"


def item_status_after(pair_states: Sequence[str], current: str) -> str:
    """The item status once its pairs are in ``pair_states`` (the annotator's status while some wait)."""
    return ITEM_STATUS_OF[item_state(pair_states)] or current


def facts_of(pairs: Iterable, fits: Mapping[int, list], last_reviewed: Mapping[int, float]) -> dict[int, PairFacts]:
    """:class:`PairFacts` by pair id from store records: ``pairs`` (``.id``, ``.review_status``), own
    ``fits`` by pair id (``.created``), newest review time by pair id (a store ``Snapshot`` has all three)."""
    return {p.id: PairFacts(p.review_status, tuple(f.created for f in fits.get(p.id, [])), last_reviewed.get(p.id))
            for p in pairs}


@dataclasses.dataclass(frozen=True)
class ReviewState:
    """The review state of a whole project: ``pairs`` (pair id -> state), ``items`` (item id -> state)
    and the pair ids of each item in order."""

    pairs: dict[int, str]
    items: dict[int, str]
    item_pairs: dict[int, list[int]]

    def pair_counts(self) -> dict[str, int]:
        counts = Counter(self.pairs.values())
        return {s: counts.get(s, 0) for s in PAIR_STATES}

    def item_counts(self) -> dict[str, int]:
        counts = Counter(self.items.values())
        return {s: counts.get(s, 0) for s in ITEM_STATES}

    def waiting_pairs(self, item_id: int) -> list[int]:
        return [p for p in self.item_pairs.get(item_id, []) if self.pairs[p] == "waiting"]


def review_state(snapshot) -> ReviewState:
    """The :class:`ReviewState` of a store ``Snapshot`` (items, pairs, own fits, newest review times)."""
    item_pairs = {item.id: [p.id for p in snapshot.pairs.get(item.id, [])] for item in snapshot.items}
    facts = facts_of((p for pairs in snapshot.pairs.values() for p in pairs), snapshot.fits,
                     getattr(snapshot, "last_reviewed", {}))
    pairs = {pid: pair_state(f) for pid, f in facts.items()}
    items = {iid: item_state([pairs[p] for p in pids]) for iid, pids in item_pairs.items()}
    return ReviewState(pairs, items, item_pairs)
