"""Project store at FlickrCI3D Signatures size: 10,000 images, 15,000 pairs.

Generates a signature file in that format (boxes, licences, ``ghum`` and
``smplx`` blocks with 3 to 18 correspondences per pair), then times: creating
a project, importing the file, opening the project (and the quick check it
runs), reading it whole, single edits, exporting it, and ``contactlab
check``. Prints the figures and the database size. Then, unless ``--big-mb
0``, the peak memory of ``contactlab import`` and ``contactlab export`` (run
as processes) on a signature file of about ``--big-mb`` MB.

    .venv/bin/python benchmarks/bench_store.py [--images 10000] [--pairs 15000] [--big-mb 200]
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from contactlab.annotate.signature import Correspondence
from contactlab.io.export import export_project
from contactlab.io.importer import import_source
from contactlab.io.store import DB_NAME, Project
from contactlab.io.store.connection import QUICK_CHECK_BUDGET_S, quick_check

TARGETS = {"open": 1.0, "import": 30.0, "export": 10.0, "quick_check": 0.2}
MEMORY_TARGET_MB = 1000
IMAGES_PER_MB = 10000 / 17.0  # the default file is 17 MB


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
    parser.add_argument("--big-mb", type=float, default=200, help="size of the memory test file (0: skip)")
    parser.add_argument("--make-only", metavar="FILE", help=argparse.SUPPRESS)  # used by peak_memory
    args = parser.parse_args()
    if args.make_only:
        make_signatures(Path(args.make_only), args.images, args.pairs, seed=1)
        return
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
        timed("quick_check", figures, lambda: quick_check(project._db.connection, folder / DB_NAME))
        timed("quick_check_full", figures, lambda: quick_check(project._db.connection, folder / DB_NAME, None))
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
        problems = timed("check", figures, project.check)
        assert not problems, problems
        project.close()
        db_size = sum(p.stat().st_size for p in folder.iterdir() if p.name.startswith(DB_NAME))
        sig_size = (tmp / "out" / "interaction_contact_signature.json").stat().st_size
        print(f"project of {counts['items']} images, {counts['pairs']} pairs, {counts['correspondences']} "
              f"correspondences, {counts['persons']} persons (source file {source.stat().st_size / 1e6:.1f} MB)")
        for label in ("create", "import", "open", "quick_check", "quick_check_full", "open_counts", "open_items",
                      "read_all", "export", "check"):
            target = TARGETS.get(label)
            note = f"  (target < {target:g} s: {'ok' if figures[label] < target else 'MISSED'})" if target else ""
            print(f"{label:12s} {figures[label]:7.3f} s wall, {figures[label + '_cpu']:7.3f} s CPU{note}")
        print(f"{'edit':12s} {figures['edit_ms']:7.1f} ms per edit (one transaction + history row, fsync)")
        print(f"database     {db_size / 1e6:7.1f} MB; exported signature file {sig_size / 1e6:.1f} MB")
        print(f"missing images reported: {missing}")
        print(f"  (quick_check: the open-time check, budget {QUICK_CHECK_BUDGET_S} s; quick_check_full: without "
              "budget, as a bulk import runs it; check: `contactlab check`)")
        print(f"machine load average during the run: {os.getloadavg()[0]:.1f} (wall > CPU when cores are shared)")
        if args.big_mb:
            peak_memory(tmp, args.big_mb)


# A child inherits its parent's memory high-water mark through fork and exec, so each measured command
# is started by this small launcher process, which reports the command's own peak (KB).
LAUNCHER = ("import os, subprocess, sys; p = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL); "
            "_, status, usage = os.wait4(p.pid, 0); print(usage.ru_maxrss); sys.exit(1 if status else 0)")


def peak_memory(tmp: Path, size_mb: float) -> None:
    """Peak resident memory of `contactlab import` and `export` (processes) on a ~``size_mb`` MB file."""
    source = tmp / "big" / "interaction_contact_signature.json"
    source.parent.mkdir()
    images = int(size_mb * IMAGES_PER_MB)
    subprocess.run([sys.executable, __file__, "--make-only", str(source), "--images", str(images),
                    "--pairs", str(int(images * 1.5))], check=True)
    command = [sys.executable, "-m", "contactlab"]
    folder, out = tmp / "big_project", tmp / "big_out"
    figures = {}
    for label, argv in (("import", ["import", str(folder), str(source), "--format", "flickrci3d"]),
                        ("export", ["export", str(folder), str(out), "--format",
                                    "flickrci3d,classification,contact-maps,summary"])):
        start = time.perf_counter()
        result = subprocess.run([sys.executable, "-c", LAUNCHER, *command, *argv], capture_output=True, text=True)
        if result.returncode:
            raise SystemExit(f"{label} failed: {result.stderr}")
        figures[label] = (time.perf_counter() - start, int(result.stdout.split()[-1]) / 1024)
    print(f"peak memory on a {source.stat().st_size / 1e6:.0f} MB signature file ({images} images):")
    for label, (seconds, peak) in figures.items():
        verdict = "ok" if peak <= MEMORY_TARGET_MB else "MISSED"
        print(f"  {label:8s} {peak:7.0f} MB peak RSS, {seconds:6.1f} s  (target <= {MEMORY_TARGET_MB} MB: {verdict})")

if __name__ == "__main__":
    main()
