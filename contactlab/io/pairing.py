"""Pairs as edits of their own: add, remove, list, and the automatic pair of a two-person image.

The rule "an image with exactly two persons gets its pair" lives here, once:
:func:`two_person_pair` decides, :func:`auto_pair` applies it to a stored item
(after ``contactlab detect``), :func:`add_auto_pairs` to an import batch
before it is written (every import path goes through
:func:`contactlab.io.importer.read_source`). Automatic pairs start with the
contact class unset (:data:`~contactlab.annotate.signature.UNSET_CLASS`).
"""

from __future__ import annotations

import dataclasses
from typing import Iterable

from contactlab.annotate.signature import CONTACT_CLASSES, UNSET_CLASS, PairAnnotation
from contactlab.errors import ContactLabError
from contactlab.io.store import ImportBatch, Item, Pair, PairIn, Project


def class_name(contact_class: int) -> str:
    """``"contact"``, ``"uncertain"``, ``"no contact"`` or ``"unset"``."""
    return CONTACT_CLASSES.get(contact_class, "unset")


def two_person_pair(person_ids: Iterable[int], has_pairs: bool) -> tuple[int, int] | None:
    """The (A, B) ids of the pair an image gets by itself, or None.

    Only an image with exactly two persons and no pair yet gets one; A is the
    smaller id.
    """
    ids = sorted(set(person_ids))
    if has_pairs or len(ids) != 2:
        return None
    return ids[0], ids[1]


def auto_pair(project: Project, item_id: int) -> int | None:
    """Give a stored two-person item its pair (class unset, one history row); returns the pair id or None."""
    ids = two_person_pair((p.idx for p in project.persons(item_id)), bool(project.pairs(item_id)))
    if ids is None:
        return None
    return project.add_pair(item_id, PairAnnotation(*ids, contact_class=UNSET_CLASS))


def add_auto_pairs(project: Project | None, batch: ImportBatch) -> int:
    """Add the automatic pair to each item of ``batch`` that brings persons and will have exactly two, no pair.

    Counts the persons the project already has for the item together with the
    batch's (same id = same person), so that keypoints imported onto two boxed
    persons pair them too (``project`` None: a first import, nothing stored yet).
    Returns how many pairs were added to the batch.
    """
    added = 0
    for item_in in batch.items:
        if item_in.pairs or not item_in.persons:
            continue  # an import that brings no persons leaves the item's pairs alone
        stored = None if project is None else project.item_by_name(item_in.name)
        stored_ids = [p.idx for p in project.persons(stored.id)] if stored else []
        has_pairs = bool(stored and project.pairs(stored.id))
        ids = two_person_pair(stored_ids + [p.idx for p in item_in.persons], has_pairs)
        if ids is not None:
            item_in.pairs.append(PairIn(PairAnnotation(*ids, contact_class=UNSET_CLASS)))
            added += 1
    return added


def add_pair(project: Project, item: Item, person_a: int, person_b: int,
             contact_class: int = UNSET_CLASS) -> int:
    """Add the pair (A, B) of two persons of ``item`` (class unset unless given); returns the pair id."""
    known = {p.idx for p in project.persons(item.id)}
    for field, person in (("person_a", person_a), ("person_b", person_b)):
        if person not in known:
            raise ContactLabError(f"item {item.name!r} has no person {person} (its persons: "
                                  f"{', '.join(map(str, sorted(known))) or 'none'})", field=field)
    if find_pair(project, item, person_a, person_b) is not None:
        raise ContactLabError(f"item {item.name!r} already has the pair {person_a}-{person_b}")
    return project.add_pair(item.id, PairAnnotation(person_a, person_b, contact_class=contact_class))


def find_pair(project: Project, item: Item, person_a: int, person_b: int) -> Pair | None:
    """The item's pair of these two persons, in either order."""
    wanted = {person_a, person_b}
    for pair in project.pairs(item.id):
        if {pair.annotation.person_a, pair.annotation.person_b} == wanted:
            return pair
    return None


def remove_pair(project: Project, item: Item, person_a: int, person_b: int) -> int:
    """Delete the item's pair of these two persons (undoable: its history row keeps it); returns its id."""
    pair = find_pair(project, item, person_a, person_b)
    if pair is None:
        raise ContactLabError(f"item {item.name!r} has no pair {person_a}-{person_b}")
    project.delete_pair(pair.id)
    return pair.id


@dataclasses.dataclass(frozen=True)
class PairRow:
    """One line of ``contactlab pair list``."""

    item: str
    pair_id: int
    person_a: int
    person_b: int
    contact_class: int
    correspondences: int
    review_status: str


def pair_rows(project: Project, item: Item | None = None) -> list[PairRow]:
    """The pairs of one item (or of all), with their class and correspondence count."""
    names = {it.id: it.name for it in ([item] if item else project.items())}
    pairs = project.pairs(item.id if item else None)
    return [PairRow(names[p.item_id], p.id, p.annotation.person_a, p.annotation.person_b, p.annotation.contact_class,
                    len(p.annotation.correspondences), p.review_status) for p in pairs]
