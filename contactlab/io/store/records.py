"""The project's records: plain, frozen values the store reads and importers fill.

No SQL here: :mod:`.rows` turns table rows into these and back. The one rule
for a pair's current fit (:func:`current_fit`) lives here so that every
reader, with or without an open project, asks the same function.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from collections.abc import Iterator, Mapping
from typing import Any

from contactlab.annotate.signature import PairAnnotation
from contactlab.errors import ContactLabError

ITEM_STATUSES = ("todo", "in_progress", "annotated", "reviewed", "rejected", "skipped")
REVIEW_STATUSES = ("unreviewed", "accepted", "needs_changes", "rejected")
FIT_KINDS = ("fit", "reference")


def dumps(value: Any) -> str | None:
    """JSON for a column (compact; NaN and infinity refused)."""
    if isinstance(value, EncodedJSON):
        return value.text
    return None if value is None else json.dumps(value, separators=(",", ":"), allow_nan=False)


class EncodedJSON:
    """An import's ``extra`` kept as its compact JSON text until it is written.

    A 200 MB FlickrCI3D file keeps every other topology's blocks: held as
    text they cost their bytes, not ten times that in Python lists.
    """

    __slots__ = ("text",)

    def __init__(self, value: dict) -> None:
        self.text = dumps(value)

    def decode(self) -> dict:
        return json.loads(self.text)


class LazyJSON(Mapping):
    """A read-only JSON object decoded on each access (a snapshot's ``Pair.extra``): a whole-project
    export holds each pair's kept blocks as text, not as Python lists."""

    __slots__ = ("text",)

    def __init__(self, text: str) -> None:
        self.text = text

    def _value(self) -> dict:
        return loads(self.text)

    def __getitem__(self, key: str) -> Any:
        return self._value()[key]

    def get(self, key: str, default: Any = None) -> Any:
        return self._value().get(key, default)

    def __iter__(self) -> Iterator[str]:
        return iter(self._value())

    def __len__(self) -> int:
        return len(self._value())

    def __or__(self, other: Mapping) -> dict:
        return self._value() | dict(other)


def decoded(extra: "dict | EncodedJSON") -> dict:
    return extra.decode() if isinstance(extra, EncodedJSON) else extra


def loads(text: str | None) -> Any:
    """A column's JSON; a value that does not parse means a damaged database page."""
    try:
        return None if text is None else json.loads(text)
    except (ValueError, TypeError, RecursionError) as exc:
        raise ContactLabError(f"the project database holds a damaged value ({exc}); "
                              "run `contactlab check` on the project") from None


@dataclasses.dataclass(frozen=True)
class Item:
    """One image of the project (``image`` is relative to the project folder, or absolute)."""

    id: int
    name: str
    image: str | None
    width: int | None
    height: int | None
    status: str
    extra: dict


@dataclasses.dataclass(frozen=True)
class Person:
    """One person of an image: ``idx`` is its id inside the image (FlickrCI3D box index).

    ``box`` is ``[x1, y1, x2, y2]`` in pixels or None; ``keypoints`` a list of
    ``[x, y, confidence]`` in ``layout`` (``body25``, ``coco17``) or None.
    """

    id: int
    item_id: int
    idx: int
    box: list[float] | None
    keypoints: list[list[float]] | None
    layout: str | None
    source: str | None
    extra: dict


@dataclasses.dataclass(frozen=True)
class Pair:
    """A stored pair: its database id, image, order in the image, and annotation.

    ``extra`` keeps what the store does not model (other topologies' blocks,
    unknown keys of the imported entry), written back unchanged on export.
    """

    id: int
    item_id: int
    ord: int
    annotation: PairAnnotation
    review_status: str
    extra: dict


@dataclasses.dataclass(frozen=True)
class Fit:
    """Fitted (``kind="fit"``) or ground-truth (``kind="reference"``) bodies of a pair.

    ``params`` maps a person id (inside the image) to ``BodyParams.to_dict()``
    of one person. The fitter must never read ``reference`` fits.
    """

    id: int
    pair_id: int
    kind: str
    body_model: str
    params: dict[str, dict]
    metrics: dict
    accepted: bool
    created: float
    updated: float


def fit_frame(fit: Fit) -> int | None:
    """The video frame a fit is of (``metrics["frame"]``, set by ``span fit``), None for a still image's fit."""
    frame = (fit.metrics or {}).get("frame")
    return frame if isinstance(frame, int) and not isinstance(frame, bool) else None


def current_fit(fits: list[Fit], frame: int | None = None) -> Fit | None:
    """The one rule for a pair's current fit, given its fits oldest first.

    The newest fit an annotator kept (``accepted``), else the newest own fit;
    reference bodies never count (see :meth:`Project.reference_fit`). Every
    reader (window, review, export, ``fit`` warm start, ``evaluate``) asks this.

    Only the fits of ``frame`` count: a video's pair has one current fit per
    frame (``frame`` = the frame index, fits of ``span fit``), a still image's
    pair one (``frame`` None: the fits of no frame).
    """
    own = [fit for fit in fits if fit.kind == "fit" and fit_frame(fit) == frame]
    kept = [fit for fit in own if fit.accepted]
    return (kept or own or [None])[-1]


def current_frame_fits(fits: list[Fit]) -> dict[int, Fit]:
    """The current fit of every frame that has one (:func:`current_fit` per frame), by frame."""
    frames = sorted({f for f in map(fit_frame, fits) if f is not None})
    return {frame: current_fit(fits, frame) for frame in frames if current_fit(fits, frame) is not None}


@dataclasses.dataclass(frozen=True)
class Review:
    """One review event of a pair (the store keeps them all)."""

    id: int
    pair_id: int
    status: str
    comment: str
    reviewer: str
    time: float


@dataclasses.dataclass(frozen=True)
class HistoryEntry:
    """One row of the append-only history: an entity's state before and after an edit.

    States hold the keys the edit changed (a pair's ``annotation`` always); a
    creation's ``after`` and a deletion's ``before`` hold the whole entity.

    ``action`` is e.g. ``pair.add_correspondence``; undo and redo rows are
    ``undo`` / ``redo`` with ``ref`` the id of the entry they revert or re-apply.
    """

    id: int
    time: float
    actor: str
    action: str
    entity: str
    entity_id: int | None
    before: Any
    after: Any
    ref: int | None


@dataclasses.dataclass
class PersonIn:
    """A person to import; None fields leave an existing person's value alone."""

    idx: int
    box: list[float] | None = None
    keypoints: list[list[float]] | None = None
    layout: str | None = None
    source: str | None = None
    extra: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class FitIn:
    """Bodies to import with a pair (e.g. CHI3D's per-frame body parameters as ``reference`` fits):
    ``params`` maps a person id to ``BodyParams.to_dict()``; ``metrics["frame"]`` names a video frame."""

    params: dict[str, dict]
    kind: str = "reference"
    body_model: str | None = None
    metrics: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class PairIn:
    """A pair to import. On an existing pair only the annotation ``fields`` are set; ``fits`` are added
    (a re-import replaces the pair's imported reference fits of the same frames)."""

    annotation: PairAnnotation
    ord: int = 0
    extra: "dict | EncodedJSON" = dataclasses.field(default_factory=dict)
    fits: list[FitIn] = dataclasses.field(default_factory=list)
    fields: tuple[str, ...] = ("contact_class", "description", "comment", "correspondences", "annotator")


@dataclasses.dataclass
class ItemIn:
    """An image to import, with its persons and pairs; merges with an item of the same name."""

    name: str
    image: str | None = None
    width: int | None = None
    height: int | None = None
    status: str | None = None
    extra: dict = dataclasses.field(default_factory=dict)
    persons: list[PersonIn] = dataclasses.field(default_factory=list)
    pairs: list[PairIn] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class ImportBatch:
    """Everything one import adds, validated before a single transaction writes it."""

    source: str
    format: str
    items: list[ItemIn] = dataclasses.field(default_factory=list)
    missing_images: list[str] = dataclasses.field(default_factory=list)

    @property
    def num_pairs(self) -> int:
        return sum(len(item.pairs) for item in self.items)


@dataclasses.dataclass
class Snapshot:
    """A consistent read of a whole project, for exporters.

    ``persons`` and ``pairs`` are keyed by item id; ``fits`` (kind "fit" only)
    by pair id. A pair's ``extra`` here is a read-only :class:`LazyJSON`.
    """

    body_model: str
    folder: Path
    items: list[Item]
    persons: dict[int, list[Person]]
    pairs: dict[int, list[Pair]]
    fits: dict[int, list[Fit]]
    last_reviewed: dict[int, float] = dataclasses.field(default_factory=dict)  # pair id -> newest review time
    references: dict[int, list[Fit]] = dataclasses.field(default_factory=dict)  # pair id -> its reference fits
