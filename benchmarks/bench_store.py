"""Project store at FlickrCI3D Signatures size: 10,000 images, 15,000 pairs.

Generates a signature file in that format (boxes, licences, ``ghum`` and
``smplx`` blocks with 3 to 18 correspondences per pair), then times: creating
a project, importing the file, opening the project, reading it whole, single
edits, and exporting it. Prints the figures and the database size.

    .venv/bin/python benchmarks/bench_store.py [--images 10000] [--pairs 15000]
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import random
import tempfile
import time
from pathlib import Path

from contactlab.annotate.signature import Correspondence
from contactlab.io.export import export_project
from contactlab.io.importer import import_source
from contactlab.io.store import DB_NAME, Project

TARGETS = {"open": 1.0, "import": 30.0, "export": 10.0}


def block(rng: random.Random, count: int, faces: int, vertices: int) -> dict:
    return {
        "face_id": [[rng.randrange(faces), rng.randrange(faces)] for _ in range(count)],
        "vertex_id": [[rng.randrange(vertices), rng.randrange(vertices)] for _ in range(count)],
        "region_id": [[rng.randrange(75), rng.randrange(75)] for _ in range(count)],
    }


def make_signatures(path: Path, num_images: int, num_pairs: int, seed: int = 0) -> None:
    """A FlickrCI3D-format signature file with ``num_pairs`` pairs over ``num_images`` images."""
    rng = random.Random(seed)
    pairs_per_image = [1] * num_images
    for _ in range(num_pairs - num_images):
        pairs_per_image[rng.randrange(num_images)] += 1
    data = {}
    for k, pairs in enumerate(pairs_per_image):
        people = max(2, pairs + 1) + rng.randrange(3)
        boxes = [[round(rng.uniform(0, 300), 3), round(rng.uniform(0, 300), 3),
                  round(rng.uniform(300, 600), 3), round(rng.uniform(300, 600), 3)] for _ in range(people)]
        signs = []
        for p in range(pairs):
            count = rng.randint(3, 18)
            signs.append({"person_ids": [p, p + 1], "ghum": block(rng, count, 20000, 10000),
                          "smplx": block(rng, count, 20908, 10475)})
        data[f"image_{k:05d}"] = {
            "bbxes": boxes,
            "license": {"original_url": f"http://example.org/{k}", "original_license_url": "cc-by-2.0",
                        "original_user_nickname": f"user{k}"},
            "ci_sign": signs,
        }
    path.write_text(json.dumps(data))


def timed(label: str, figures: dict, fn):
    """Run ``fn``; keep its wall-clock time and, as ``<label>_cpu``, this process's CPU time."""
    start, cpu = time.perf_counter(), time.process_time()
    result = fn()
    figures[label] = time.perf_counter() - start
    figures[f"{label}_cpu"] = time.process_time() - cpu
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=10000)
    parser.add_argument("--pairs", type=int, default=15000)
    args = parser.parse_args()
    figures: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        source = tmp / "interaction_contact_signature.json"
        timed("generate", figures, lambda: make_signatures(source, args.images, args.pairs))
        folder = tmp / "project"
        timed("create", figures, lambda: Project.create(folder).close())
        with Project.open(folder) as project:
            batch, stats = timed("import", figures, lambda: import_source(project, source, "flickrci3d"))
        missing = len(batch.missing_images)
        del batch  # what follows runs as in a fresh session, without the import's objects
        gc.collect()
        project = timed("open", figures, lambda: Project.open(folder))
        counts = timed("open_counts", figures, project.counts)
        timed("open_items", figures, project.items)
        timed("read_all", figures, project.snapshot)
        pair_id = project.pairs(project.item_by_name("image_00042").id)[0].id
        start = time.perf_counter()
        edits = 50
        for k in range(edits):
            project.add_correspondence(pair_id, Correspondence(k % 75, 3))
        figures["edit_ms"] = (time.perf_counter() - start) / edits * 1000
        formats = ["flickrci3d", "classification", "contact-maps", "descriptions", "summary"]
        timed("export", figures, lambda: export_project(project, tmp / "out", formats))
        project.close()
        db_size = sum(p.stat().st_size for p in folder.iterdir() if p.name.startswith(DB_NAME))
        sig_size = (tmp / "out" / "interaction_contact_signature.json").stat().st_size
        print(f"project of {counts['items']} images, {counts['pairs']} pairs, {counts['correspondences']} "
              f"correspondences, {counts['persons']} persons (source file {source.stat().st_size / 1e6:.1f} MB)")
        for label in ("create", "import", "open", "open_counts", "open_items", "read_all", "export"):
            target = TARGETS.get(label)
            note = f"  (target < {target:.0f} s: {'ok' if figures[label] < target else 'MISSED'})" if target else ""
            print(f"{label:12s} {figures[label]:7.3f} s wall, {figures[label + '_cpu']:7.3f} s CPU{note}")
        print(f"{'edit':12s} {figures['edit_ms']:7.1f} ms per edit (one transaction + history row, fsync)")
        print(f"database     {db_size / 1e6:7.1f} MB; exported signature file {sig_size / 1e6:.1f} MB")
        print(f"missing images reported: {missing}")
        print(f"machine load average during the run: {os.getloadavg()[0]:.1f} (wall > CPU when cores are shared)")


if __name__ == "__main__":
    main()
