"""``summary``: one CSV row per pair (or per item without pairs), for a spreadsheet."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any, Callable

from contactlab.annotate.review import review_state
from contactlab.atomic import atomic_path
from contactlab.io.formats.registry import ExportFormat, ExportOptions, Progress, register
from contactlab.io.store import Snapshot, current_fit

SUMMARY_COLUMNS = ["item", "image", "image_found", "item_status", "persons", "pair", "person_a", "person_b",
                   "contact_class", "correspondences", "facet_level", "review_status", "described", "fit_id",
                   "fit_kept", "metrics", "pair_review", "item_review"]
# fit_kept: the annotator kept that fit in the app; review_status: the reviewer's decision;
# pair_review / item_review: the review rule's states (contactlab.annotate.review).


def export_summary(snapshot: Snapshot, out: Path, progress: Progress, options: ExportOptions) -> list[Path]:
    advance = progress("summary", len(snapshot.items))
    path = out / "summary.csv"
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as fh:
        _write_rows(csv.writer(fh), snapshot, advance)
    return [path]


def _write_rows(writer: Any, snapshot: Snapshot, advance: Callable[[int], None]) -> None:
    writer.writerow(SUMMARY_COLUMNS)
    review = review_state(snapshot)
    for item in snapshot.items:
        advance(1)
        found = item.image is not None and (snapshot.folder / item.image).is_file()
        head = [item.name, item.image or "", int(found), item.status, len(snapshot.persons.get(item.id, []))]
        pairs = snapshot.pairs.get(item.id, [])
        if not pairs:
            writer.writerow(head + [""] * (len(SUMMARY_COLUMNS) - len(head)))
        for index, pair in enumerate(pairs):
            a = pair.annotation
            fit = current_fit(snapshot.fits.get(pair.id, []))
            writer.writerow(head + [
                index, a.person_a, a.person_b, a.contact_class, len(a.correspondences),
                sum(c.facet_level for c in a.correspondences), pair.review_status, int(bool(a.description)),
                "" if fit is None else fit.id, "" if fit is None else int(fit.accepted),
                "" if fit is None else json.dumps(fit.metrics, sort_keys=True),
                review.pairs[pair.id], review.items[item.id],
            ])


register(ExportFormat(
    name="summary", order=6, write=export_summary,
    description="a CSV of every pair: status, class, counts, review, fit and metrics",
    writes="`OUT/summary.csv`: one row per pair (or per item without pairs): status, class, counts, review, fit and metrics",
))
