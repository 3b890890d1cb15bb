"""``contact-maps``: the region-level contact of every pair as one ``contact_maps.npz``."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from contactlab.annotate.signature import NUM_REGIONS, UNSET_CLASS
from contactlab.atomic import atomic_path
from contactlab.io.formats.common import sample_names
from contactlab.io.formats.registry import ExportFormat, ExportOptions, Progress, register
from contactlab.io.store import Snapshot


def export_contact_maps(snapshot: Snapshot, out: Path, progress: Progress, options: ExportOptions) -> list[Path]:
    """Write ``contact_maps.npz`` (pairs with a chosen class); the maps are streamed into the archive one pair at a time."""
    rows = [row for row in sample_names(snapshot) if row[2].annotation.contact_class != UNSET_CLASS]
    advance = progress("contact-maps", len(rows))
    path = out / "contact_maps.npz"
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED, allowZip64=True) as archive:
        with archive.open("maps.npy", "w", force_zip64=True) as member:
            header = {"descr": np.lib.format.dtype_to_descr(np.dtype(bool)), "fortran_order": False,
                      "shape": (len(rows), NUM_REGIONS, NUM_REGIONS)}
            np.lib.format.write_array_header_1_0(member, header)
            for _, _, pair in rows:
                member.write(np.ascontiguousarray(pair.annotation.contact_map(), dtype=bool).tobytes())
                advance(1)
        arrays = {
            "samples": np.array([name for name, _, _ in rows], dtype=str),
            "person_ids": np.array([[p.annotation.person_a, p.annotation.person_b] for _, _, p in rows],
                                   dtype=np.int64).reshape(-1, 2),
            "contact_class": np.array([p.annotation.contact_class for _, _, p in rows], dtype=np.int64),
            "body_model": np.array(snapshot.body_model),
        }
        for name, array in arrays.items():
            with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, array, allow_pickle=False)
    return [path]


register(ExportFormat(
    name="contact-maps", order=2, write=export_contact_maps,
    description="75 x 75 region contact maps of every pair, for training",
    writes="`OUT/contact_maps.npz`: `maps` (N, 75, 75) bool, rows regions of `person_ids[0]`; `samples` (`<image>_<index>`), `person_ids` (N, 2), `contact_class` (N,); pairs whose class is unset are left out",
))
