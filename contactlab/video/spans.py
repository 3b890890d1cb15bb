"""Contact spans of a pair in a video: when contact starts and ends, and its signature per frame.

Stored in the pair's ``extra["spans"]`` (one undoable history row per change,
through :meth:`Project.set_pair_extra`) as a list sorted by start::

    {"start": S, "end": E, "signature": [[region_a, region_b], ...],
     "frames": {"F": [[region_a, region_b], ...]}}

``start``/``end`` are inclusive frame indices; ``signature`` holds for every
frame of the span except those in ``frames`` (signatures edited at one
frame). Spans of a pair never overlap.
"""

from __future__ import annotations

import dataclasses

from contactlab.errors import ContactLabError
from contactlab.video.item import item_video, project_file

SPANS_KEY = "spans"
Signature = list[tuple[int, int]]


@dataclasses.dataclass(frozen=True)
class Span:
    start: int
    end: int
    signature: tuple[tuple[int, int], ...]
    frames: dict[int, tuple[tuple[int, int], ...]] = dataclasses.field(default_factory=dict)

    def covers(self, frame: int) -> bool:
        return self.start <= frame <= self.end

    def signature_at(self, frame: int) -> tuple[tuple[int, int], ...]:
        return self.frames.get(frame, self.signature)

    def to_dict(self) -> dict:
        data = {"start": self.start, "end": self.end, "signature": [list(p) for p in self.signature]}
        if self.frames:
            data["frames"] = {str(f): [list(p) for p in sig] for f, sig in sorted(self.frames.items())}
        return data

    @classmethod
    def from_dict(cls, data: dict) -> "Span":
        return cls(int(data["start"]), int(data["end"]), _signature(data.get("signature", [])),
                   {int(f): _signature(sig) for f, sig in (data.get("frames") or {}).items()})


def _signature(pairs) -> tuple[tuple[int, int], ...]:
    signature = []
    for pair in pairs:
        a, b = (int(v) for v in pair)
        if not (0 <= a < 75 and 0 <= b < 75):
            raise ContactLabError(f"region pair {a}-{b} is outside the 75 regions", field="signature")
        signature.append((a, b))
    return tuple(dict.fromkeys(signature))


def parse_regions(text: str) -> tuple[tuple[int, int], ...]:
    """``"3-5,7-9"`` -> ((3, 5), (7, 9)): region of A, region of B."""
    try:
        pairs = [tuple(int(v) for v in part.split("-")) for part in text.split(",") if part.strip()]
    except ValueError:
        raise ContactLabError(f"regions must read A-B,A-B (ids 0..74), got {text!r}", field="--regions") from None
    if any(len(p) != 2 for p in pairs):
        raise ContactLabError(f"regions must read A-B,A-B (ids 0..74), got {text!r}", field="--regions")
    return _signature(pairs)


# ----------------------------------------------------------------- pure edits


def add_span(spans: list[Span], start: int, end: int, signature) -> list[Span]:
    new = Span(start, end, _signature(signature))
    if end < start:
        raise ContactLabError(f"span ends ({end}) before it starts ({start})", field="end")
    _check_free(spans, start, end)
    return sorted([*spans, new], key=lambda s: s.start)


def remove_span(spans: list[Span], frame: int) -> list[Span]:
    """Remove the span that covers ``frame``."""
    found = span_at(spans, frame, required=True)
    return [s for s in spans if s is not found]


def resize_span(spans: list[Span], frame: int, start: int | None = None, end: int | None = None) -> list[Span]:
    """Move the start and/or end of the span covering ``frame`` (its frames' own signatures outside go)."""
    found = span_at(spans, frame, required=True)
    start = found.start if start is None else start
    end = found.end if end is None else end
    if end < start:
        raise ContactLabError(f"span ends ({end}) before it starts ({start})", field="end")
    _check_free([s for s in spans if s is not found], start, end)
    frames = {f: sig for f, sig in found.frames.items() if start <= f <= end}
    changed = Span(start, end, found.signature, frames)
    return [changed if s is found else s for s in spans]


def set_frame_signature(spans: list[Span], frame: int, signature) -> list[Span]:
    """Edit the signature at one frame of a span (the span's own signature there: no entry)."""
    found = span_at(spans, frame, required=True)
    signature = _signature(signature)
    frames = {f: sig for f, sig in found.frames.items() if f != frame}
    if signature != found.signature:  # the span's own signature needs no entry of its own
        frames[frame] = signature
    changed = dataclasses.replace(found, frames=frames)
    return [changed if s is found else s for s in spans]


def copy_signature(spans: list[Span], source: int, target: int) -> list[Span]:
    """Copy the signature at frame ``source`` to every frame up to ``target`` (forward or back).

    The span grows to reach ``target`` when it ends (or starts) before it;
    growing into another span is refused.
    """
    found = span_at(spans, source, required=True)
    signature = found.signature_at(source)
    low, high = sorted((source, target))
    start, end = min(found.start, low), max(found.end, high)
    _check_free([s for s in spans if s is not found], start, end)
    frames = {f: sig for f, sig in found.frames.items() if not low <= f <= high}
    if signature != found.signature:
        frames |= {f: signature for f in range(low, high + 1)}
    changed = Span(start, end, found.signature, frames)
    return [changed if s is found else s for s in spans]


def span_at(spans: list[Span], frame: int, required: bool = False) -> Span | None:
    for span in spans:
        if span.covers(frame):
            return span
    if required:
        raise ContactLabError(f"no contact span covers frame {frame}", field="frame")
    return None


def signature_at(spans: list[Span], frame: int) -> tuple[tuple[int, int], ...]:
    """The contact signature at ``frame`` (empty outside every span)."""
    span = span_at(spans, frame)
    return () if span is None else span.signature_at(frame)


def _check_free(spans: list[Span], start: int, end: int) -> None:
    for other in spans:
        if other.start <= end and start <= other.end:
            raise ContactLabError(f"span {start}..{end} overlaps the span {other.start}..{other.end}",
                                  field="start")


# ----------------------------------------------------------------- the store


def pair_spans(pair) -> list[Span]:
    return [Span.from_dict(d) for d in (pair.extra or {}).get(SPANS_KEY, [])]


def save_spans(project, pair, spans: list[Span], action: str = "pair.extra"):
    """Store the pair's spans (one undoable history row named ``action``), after checking them against
    the video's length."""
    video = item_video(project, project.item(pair.item_id))
    count = int(video["frames"])
    for span in spans:
        if span.start < 0 or span.end >= count:
            raise ContactLabError(f"span {span.start}..{span.end} is outside the video (frames 0..{count - 1})",
                                  file=project_file(project, video["source"]), field="end")
    return project.set_pair_extra(pair.id, SPANS_KEY, [s.to_dict() for s in spans] or None, action)
