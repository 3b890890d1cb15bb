"""``contact-maps``: the region-level contact of every pair as one ``contact_maps.npz``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from contactlab.annotate.signature import NUM_REGIONS
from contactlab.atomic import atomic_path
from contactlab.io.formats.common import sample_names
from contactlab.io.formats.registry import ExportFormat, ExportOptions, Progress, register
from contactlab.io.store import Snapshot


def export_contact_maps(snapshot: Snapshot, out: Path, progress: Progress, options: ExportOptions) -> list[Path]:
    rows = list(sample_names(snapshot))
    advance = progress("contact-maps", len(rows))
    maps = np.zeros((len(rows), NUM_REGIONS, NUM_REGIONS), dtype=bool)
    for k, (_, _, pair) in enumerate(rows):
        maps[k] = pair.annotation.contact_map()
        advance(1)
    path = out / "contact_maps.npz"
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(
                fh,
                maps=maps,
                samples=np.array([name for name, _, _ in rows], dtype=str),
                person_ids=np.array([[p.annotation.person_a, p.annotation.person_b] for _, _, p in rows],
                                    dtype=np.int64).reshape(-1, 2),
                contact_class=np.array([p.annotation.contact_class for _, _, p in rows], dtype=np.int64),
                body_model=np.array(snapshot.body_model),
            )
    return [path]


register(ExportFormat(
    name="contact-maps", order=2, write=export_contact_maps,
    description="75 x 75 region contact maps of every pair, for training",
    writes="`OUT/contact_maps.npz`: `maps` (N, 75, 75) bool, rows regions of `person_ids[0]`; `samples` (`<image>_<index>`), `person_ids` (N, 2), `contact_class` (N,)",
))
