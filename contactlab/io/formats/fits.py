"""``fits``: the current fit of every pair as ``fits/<image>/pair_<a>_<b>.npz`` plus ``fits/fits.jsonl``.

A video's pair has a current fit per fitted frame (:func:`current_frame_fits`):
``fits/<video>/pair_<a>_<b>_frame_<k>.npz``, its row with ``"frame": k``."""

from __future__ import annotations

import json
from pathlib import Path

from contactlab.atomic import write_text_atomic
from contactlab.io.formats.common import inside, sample_names, unique_file_names
from contactlab.io.formats.registry import ExportFormat, ExportOptions, Progress, register
from contactlab.io.store import Fit, Pair, Snapshot, current_fit, current_frame_fits


def fit_params(fit: Fit, pair: Pair):
    """The fit's BodyParams of the pair's persons a then b."""
    from contactlab.body.posing import stored_params

    return stored_params(fit.params, (pair.annotation.person_a, pair.annotation.person_b), source=f"fit {fit.id}")


def export_fits(snapshot: Snapshot, out: Path, progress: Progress, options: ExportOptions) -> list[Path]:
    rows = list(sample_names(snapshot))
    advance = progress("fits", len(rows))
    written, index = [], []
    folders = unique_file_names(item.name for item in snapshot.items)
    for name, item, pair in rows:
        advance(1)
        fits = snapshot.fits.get(pair.id, [])
        a, b = pair.annotation.person_a, pair.annotation.person_b
        current = {None: current_fit(fits)} | current_frame_fits(fits)
        for frame, fit in current.items():
            if fit is None:
                continue
            tail = "" if frame is None else f"_frame_{frame:06d}"
            path = inside(out, out / "fits" / folders[item.name] / f"pair_{a}_{b}{tail}.npz")
            fit_params(fit, pair).save_npz(path)
            written.append(path)
            index.append({"sample": name, "image": item.name, "person_ids": [a, b], "fit_id": fit.id,
                          "body_model": fit.body_model, "accepted": fit.accepted, "metrics": fit.metrics,
                          "file": str(path.relative_to(out)), **({} if frame is None else {"frame": frame})})
    listing = out / "fits" / "fits.jsonl"
    write_text_atomic(listing, "".join(json.dumps(row) + "\n" for row in index))
    return written + [listing]


register(ExportFormat(
    name="fits", order=4, write=export_fits,
    description="body parameters of each pair's current fit",
    writes="`OUT/fits/<image>/pair_<a>_<b>.npz` (BodyParams of a then b: the latest accepted fit, else the latest) and `OUT/fits/fits.jsonl` (the image's name as imported, and the `file` written)",
))
