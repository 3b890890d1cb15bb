"""Teams on one project: who annotates which item, double annotation, adjudication.

How the store keeps a team's work (docs/store.md, "Teams"):

- ``assignments`` rows give each item its annotators: one ``primary``, and
  for the share picked for agreement a ``second`` one (:func:`assign`).
- The primary annotator edits the pair itself, as a single annotator does.
- The second annotator edits their own **version** of each pair of the
  item (a ``pair_versions`` row keyed by pair and annotator), made by
  :func:`assign` from the pair as imported, so both start from the same
  state and neither sees the other's work. Version edits are history rows
  (entity ``version``) like any other edit, with undo.
- Adjudication (:func:`adjudicate`) settles a double-annotated pair: keep
  the primary's annotation, take the second's, merge the two, or send both
  back; the result is the pair itself, so export, fits and review read it.

:func:`annotation_for`, :func:`update_for` and :func:`undo_stack_for` are what
an editor calls: they read, write and undo the pair or the version depending
on who edits.
"""

from __future__ import annotations

import dataclasses
import random
import time
from typing import Callable

from contactlab.annotate.signature import PairAnnotation
from contactlab.errors import ContactLabError
from contactlab.io.store.project import Project
from contactlab.io.store.records import HistoryEntry, Item, Pair, loads

ROLES = ("primary", "second")
DECISIONS = ("first", "second", "merge", "send-back")


@dataclasses.dataclass(frozen=True)
class DoubleAnnotation:
    """The two annotations of one double-annotated pair: the primary's (the pair itself) and the second's."""

    pair: Pair
    first: str
    first_annotation: PairAnnotation
    second: str
    second_annotation: PairAnnotation


def parse_annotators(text: str) -> list[str]:
    """``a,b,c`` to names (distinct, non-empty)."""
    names = [name.strip() for name in text.split(",") if name.strip()]
    if not names:
        raise ContactLabError("name at least one annotator (--annotators a,b,c)", field="--annotators")
    if len(set(names)) != len(names):
        raise ContactLabError(f"an annotator is named twice in {text!r}", field="--annotators")
    return names


def assign(project: Project, annotators: list[str], overlap: float = 0.1, seed: int = 0) -> dict[str, int]:
    """Share the items nobody has yet among ``annotators``; a fraction ``overlap`` also gets a second annotator.

    Items are shuffled with ``seed`` and dealt in turn; the second annotator
    of a double item rotates through every other annotator, so each pair of
    annotators shares items. Returns counts: items, double, and per annotator.
    """
    if not 0 <= overlap <= 1:
        raise ContactLabError(f"--overlap must be between 0 and 1, got {overlap}", field="--overlap")
    if overlap > 0 and len(annotators) < 2:
        raise ContactLabError("double annotation (--overlap) needs at least two annotators", field="--overlap")
    now = time.time()
    with project._tx(write=True) as cur:
        taken = {row[0] for row in cur.execute("SELECT DISTINCT item_id FROM assignments")}
        items = [row[0] for row in cur.execute("SELECT id FROM items ORDER BY id") if row[0] not in taken]
        random.Random(seed).shuffle(items)
        n = len(annotators)
        doubles = round(overlap * len(items))
        counts = {name: 0 for name in annotators}
        rows = []
        seconds = []
        for k, item_id in enumerate(items):
            primary = annotators[k % n]
            rows.append((item_id, primary, "primary", now))
            counts[primary] += 1
            if k < doubles:
                second = annotators[(k % n + 1 + (k // n) % (n - 1)) % n]
                rows.append((item_id, second, "second", now))
                seconds.append((item_id, second))
                counts[second] += 1
        cur.executemany("INSERT INTO assignments (item_id, annotator, role, created) VALUES (?,?,?,?)", rows)
        for item_id, second in seconds:
            for pair in project.pairs(item_id):
                _start_version(project, pair, second)
        project._log(cur, "assign", "project", None, None,
                     {"annotators": annotators, "overlap": overlap, "seed": seed, "items": len(items),
                      "double": doubles})
    return {"items": len(items), "double": doubles, **counts}


def _start_version(project: Project, pair: Pair, annotator: str) -> HistoryEntry:
    state = {"pair_id": pair.id, "annotator": annotator,
             "annotation": pair.annotation.replace(annotator=annotator).to_dict()}
    return project._edit("version.add", "version", None, lambda _: state)


def assignments(project: Project, item_id: int | None = None) -> dict[int, dict[str, str]]:
    """item id -> {annotator: role} (of one item, or of all)."""
    sql, args = "SELECT item_id, annotator, role FROM assignments", ()
    if item_id is not None:
        sql, args = sql + " WHERE item_id = ?", (item_id,)
    result: dict[int, dict[str, str]] = {}
    for row in project._run(sql + " ORDER BY item_id, role, annotator", args):
        result.setdefault(row[0], {})[row[1]] = row[2]
    return result


def my_items(project: Project, annotator: str | None = None) -> list[Item]:
    """The items assigned to ``annotator`` (default: the project's actor); every item when nothing is assigned.

    What the item list shows by default; a reviewer lists :meth:`Project.items`.
    """
    annotator = annotator or project.actor
    if not project._run("SELECT 1 FROM assignments LIMIT 1"):
        return project.items()
    mine = {row[0] for row in project._run("SELECT item_id FROM assignments WHERE annotator = ?", (annotator,))}
    return [item for item in project.items() if item.id in mine]


def has_assignments(project: Project, annotator: str | None = None) -> bool:
    """True when items are assigned (to ``annotator``, when named)."""
    if annotator is None:
        return bool(project._run("SELECT 1 FROM assignments LIMIT 1"))
    return bool(project._run("SELECT 1 FROM assignments WHERE annotator = ? LIMIT 1", (annotator,)))


def _role(project: Project, pair_id: int, annotator: str) -> str | None:
    row = project._run("SELECT a.role FROM assignments a JOIN pairs p ON p.item_id = a.item_id"
                       " WHERE p.id = ? AND a.annotator = ?", (pair_id, annotator)).fetchone()
    return None if row is None else row[0]


def _version_id(project: Project, pair_id: int, annotator: str) -> int | None:
    row = project._run("SELECT id FROM pair_versions WHERE pair_id = ? AND annotator = ?",
                       (pair_id, annotator)).fetchone()
    return None if row is None else row[0]


def annotation_for(project: Project, pair_id: int, annotator: str | None = None) -> PairAnnotation:
    """The annotation ``annotator`` (default: the actor) works on: their version when second annotator, else the pair."""
    annotator = annotator or project.actor
    version_id = _version_id(project, pair_id, annotator) if _role(project, pair_id, annotator) == "second" else None
    if version_id is None:
        return project.annotation(pair_id)
    row = project._run("SELECT annotation FROM pair_versions WHERE id = ?", (version_id,)).fetchone()
    return PairAnnotation.from_dict(loads(row[0]))


def update_for(project: Project, pair_id: int, change: Callable[[PairAnnotation], PairAnnotation],
               annotator: str | None = None, action: str = "pair.update") -> HistoryEntry:
    """Edit what ``annotator`` (default: the actor) works on, read-modify-write in one transaction (see :func:`annotation_for`)."""
    annotator = annotator or project.actor
    if _role(project, pair_id, annotator) != "second":
        return project.update_annotation(pair_id, change, action)
    version_id = _version_id(project, pair_id, annotator)
    if version_id is None:
        version_id = _start_version(project, project.pair(pair_id), annotator).entity_id

    def edit(state: dict | None) -> dict:
        if state is None:
            raise ContactLabError(f"no version {version_id}")
        new = change(PairAnnotation.from_dict(state["annotation"]))
        project._check_annotation(new)
        return state | {"annotation": new.to_dict()}

    return project._edit(action.replace("pair.", "version.", 1), "version", version_id, edit)


def edited_entity(project: Project, pair_id: int, annotator: str | None = None) -> tuple[str, int]:
    """What ``annotator``'s edits of the pair change: ``("version", id)`` for a second annotator, else ``("pair", pair_id)``
    (the history rows an editor's undo reads)."""
    annotator = annotator or project.actor
    version_id = _version_id(project, pair_id, annotator) if _role(project, pair_id, annotator) == "second" else None
    return ("pair", pair_id) if version_id is None else ("version", version_id)


def undo_stack_for(project: Project, pair_id: int, annotator: str | None = None):
    """(done, undone) edits of what ``annotator`` works on (their version, or the pair): see :meth:`Project.undo_stack`."""
    from contactlab.io.store import history

    annotator = annotator or project.actor
    version_id = _version_id(project, pair_id, annotator) if _role(project, pair_id, annotator) == "second" else None
    if version_id is None:
        return project.undo_stack(pair_id)
    return history.undo_stack(project.history(entity="version", entity_id=version_id))


def double_annotated(project: Project, pair_id: int | None = None) -> list[DoubleAnnotation]:
    """Every pair with a second annotator's version (or only pair ``pair_id``), with both annotations, in item order."""
    roles = assignments(project)
    primaries = {item_id: next((a for a, r in names.items() if r == "primary"), "") for item_id, names in roles.items()}
    pairs = {pair.id: pair for pair in _versioned_pairs(project, pair_id)}
    result = []
    where, args = ("WHERE v.pair_id = ?", (pair_id,)) if pair_id is not None else ("", ())
    for version_id, pair_id, annotator, annotation in project._run(
            f"SELECT v.id, v.pair_id, v.annotator, v.annotation FROM pair_versions v {where} ORDER BY v.pair_id, v.id",
            args):
        pair = pairs.get(pair_id)
        if pair is None:
            continue
        result.append(DoubleAnnotation(pair, primaries.get(pair.item_id, pair.annotation.annotator),
                                       pair.annotation, annotator, PairAnnotation.from_dict(loads(annotation))))
    return result


def _versioned_pairs(project: Project, pair_id: int | None = None) -> list[Pair]:
    """The pairs that have a version (or pair ``pair_id``), without their ``extra`` (kept blocks are not compared,
    and slow to parse)."""
    from contactlab.annotate.signature import Correspondence
    from contactlab.io.store.rows import PAIR_COLUMNS, pair_record

    columns = PAIR_COLUMNS.replace("extra", "'{}'")
    where = "IN (SELECT pair_id FROM pair_versions)" if pair_id is None else f"= {int(pair_id)}"
    with project._tx(write=False) as cur:
        rows = cur.execute(f"SELECT {columns} FROM pairs WHERE id {where} ORDER BY item_id, ord, id").fetchall()
        corrs: dict[int, list[Correspondence]] = {}
        for row in cur.execute("SELECT pair_id, region_a, region_b, face_a, face_b, vertex_a, vertex_b"
                               f" FROM correspondences WHERE pair_id {where} ORDER BY pair_id, ord"):
            corrs.setdefault(row[0], []).append(Correspondence.trusted(*row[1:]))
    return [pair_record(row, corrs.get(row[0], [])) for row in rows]


def merged(first: PairAnnotation, second: PairAnnotation) -> PairAnnotation:
    """Both annotators' correspondences (the first's, then the second's not already there); the first's class and text."""
    if (second.person_a, second.person_b) != (first.person_a, first.person_b):
        second = second.swapped()
    extra = tuple(c for c in second.correspondences if c not in first.correspondences)
    return first.replace(correspondences=first.correspondences + extra,
                         description=first.description or second.description,
                         comment=first.comment or second.comment)


def adjudicate(project: Project, pair_id: int, decision: str, comment: str = "") -> None:
    """Settle a double-annotated pair: ``first`` keeps the pair, ``second`` takes the version, ``merge`` joins them,
    ``send-back`` returns both to their annotators (review status needs_changes). Each step is a logged edit."""
    if decision not in DECISIONS:
        raise ContactLabError(f"{decision!r} is not one of {', '.join(DECISIONS)}", field="--decision")
    found = double_annotated(project, pair_id)
    if not found:
        raise ContactLabError(f"pair {pair_id} is not double-annotated", field="--pair")
    double = found[0]
    if decision == "second":
        project.save_annotation(pair_id, double.second_annotation)
    elif decision == "merge":
        project.save_annotation(pair_id, merged(double.first_annotation, double.second_annotation))
    status = "needs_changes" if decision == "send-back" else "accepted"
    note = comment or f"adjudicated: {decision}" + ("" if decision in ("first", "send-back") else
                                                     f" ({double.first} and {double.second})")
    project.review(pair_id, status, note)
