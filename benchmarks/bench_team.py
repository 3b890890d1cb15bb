"""A team on one PostgreSQL project: concurrent annotators, a FlickrCI3D-sized import, agreement.

Starts a throwaway local PostgreSQL server (fsync on, Unix socket; see
contactlab.io.store.local_server), then measures:

1. ten annotator processes adding correspondences to 200 shared pairs for
   60 s (0.5 s between one annotator's edits, ``--think``): every edit they were told is committed
   must be in the history and in the pairs (no edit lost), and the edit
   latency (p50, p95, max) seen by the annotators;
2. importing a FlickrCI3D-sized signature file (10,000 images, 15,000
   pairs) into the server project, and opening it (open, counts, items);
3. ``contactlab agreement`` over 2,000 double-annotated pairs (assigned,
   then the second annotators' versions perturbed; facets matched on the
   Anny surface).

    .venv/bin/python benchmarks/bench_team.py [--annotators 10] [--seconds 60] [--think 0.5] [--shared-pairs 200]
                                              [--images 10000] [--pairs 15000] [--doubles 2000]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_store import make_signatures  # noqa: E402

from contactlab.annotate.signature import Correspondence, PairAnnotation  # noqa: E402
from contactlab.io.importer import import_source  # noqa: E402
from contactlab.io.store import Project, team  # noqa: E402
from contactlab.io.store.local_server import LocalServer  # noqa: E402

TARGETS = {"p95_ms": 50.0, "import": 60.0, "open": 1.0, "agreement": 10.0}

ANNOTATOR = """
import json, random, sys, time
from contactlab.annotate.signature import Correspondence
from contactlab.io.store import Project

url, name, seconds, think, pairs = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
pairs = [int(p) for p in pairs.split(",")]
rng = random.Random(name)
latencies, ids, waits = [], [], []
with Project.open(url, actor=name) as project:
    begin = project._db._begin

    def timed_begin(write, *entity):  # how long an edit waits for the write lock
        start = time.perf_counter()
        begin(write, *entity)
        if write:
            waits.append(time.perf_counter() - start)

    project._db._begin = timed_begin
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pair_id = rng.choice(pairs)
        start = time.perf_counter()
        entry = project.add_correspondence(pair_id, Correspondence(rng.randrange(75), rng.randrange(75)))
        latencies.append(time.perf_counter() - start)
        ids.append(entry.id)
        time.sleep(think)
print(json.dumps({"name": name, "ids": ids, "latencies": latencies, "waits": waits}))
"""


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))] if ordered else float("nan")


def concurrent_edits(server: LocalServer, annotators: int, seconds: float, think: float, pair_count: int) -> dict:
    url = server.create_database("team_edits")
    with Project.create(url, actor="lead") as project:
        pairs = []
        for k in range(pair_count):
            item = project.add_item(f"img{k}")
            project.add_person(item)
            project.add_person(item)
            pairs.append(project.add_pair(item, PairAnnotation(0, 1)))
    shared = ",".join(map(str, pairs))
    procs = [subprocess.Popen([sys.executable, "-c", ANNOTATOR, url, f"annotator{n}", str(seconds), str(think), shared],
                              stdout=subprocess.PIPE, text=True) for n in range(annotators)]
    results = [json.loads(p.communicate(timeout=seconds + 300)[0]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    reported = {r["name"]: set(r["ids"]) for r in results}
    latencies = [x for r in results for x in r["latencies"]]
    waits = [x for r in results for x in r["waits"]]
    with Project.open(url) as project:
        logged: dict[str, set[int]] = {}
        for entry in project.history(entity="pair"):
            if entry.action == "pair.add_correspondence":
                logged.setdefault(entry.actor, set()).add(entry.id)
        stored = sum(len(pair.annotation.correspondences) for pair in project.pairs())
    total = sum(len(ids) for ids in reported.values())
    lost = sum(len(ids - logged.get(name, set())) for name, ids in reported.items())
    return {"edits": total, "lost": lost, "stored": stored, "edits_per_s": total / seconds,
            "p50_ms": percentile(latencies, 0.5) * 1000, "p95_ms": percentile(latencies, 0.95) * 1000,
            "max_ms": max(latencies) * 1000, "wait_p50_ms": percentile(waits, 0.5) * 1000,
            "wait_p95_ms": percentile(waits, 0.95) * 1000}


def flickr_sized(server: LocalServer, tmp: Path, images: int, pairs: int) -> tuple[str, dict]:
    source = tmp / "interaction_contact_signature.json"
    make_signatures(source, images, pairs)
    url = server.create_database("team_flickr")
    figures = {}
    with Project.create(url) as project:
        start = time.perf_counter()
        import_source(project, source, "flickrci3d")
        figures["import"] = time.perf_counter() - start
    start = time.perf_counter()
    project = Project.open(url)
    figures["open"] = time.perf_counter() - start
    start = time.perf_counter()
    figures["counts"] = project.counts()
    project.items()
    figures["open_items"] = time.perf_counter() - start
    project.close()
    return url, figures


def double_annotate(url: str, doubles: int, seed: int = 0) -> int:
    """Assign with enough overlap for ``doubles`` double pairs; give both annotators facets, perturb the second's."""
    rng = random.Random(seed)
    with Project.open(url, actor="lead") as project:
        counts = project.counts()
        overlap = min(1.0, 1.2 * doubles / counts["pairs"])  # items hold 1.5 pairs on average, unevenly
        team.assign(project, ["ann", "ben", "cat", "dan"], overlap=overlap, seed=seed)
        faces = project.topology_size()[0]
        found = team.double_annotated(project)[:doubles]
        with project._tx(write=True):
            for double in found:
                first = tuple(Correspondence(c.region_a, c.region_b, rng.randrange(faces), rng.randrange(faces))
                              for c in double.first_annotation.correspondences)
                project.update_annotation(double.pair.id, lambda a, f=first: a.replace(correspondences=f))
                second = [Correspondence(c.region_a, c.region_b, min(faces - 1, c.face_a + rng.randrange(3)),
                                         c.face_b) for c in first if rng.random() > 0.2]
                if rng.random() < 0.2:
                    second.append(Correspondence(rng.randrange(75), rng.randrange(75)))
                team.update_for(project, double.pair.id,
                                lambda a, s=tuple(second): a.replace(correspondences=s,
                                                                     contact_class=rng.choice([2, 2, 2, 1])),
                                annotator=double.second)
        return len(found)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--annotators", type=int, default=10)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--think", type=float, default=0.5,
                        help="pause between one annotator's edits (s; 0.5: two clicks a second each)")
    parser.add_argument("--shared-pairs", type=int, default=200, help="pairs the annotators edit (all share them)")
    parser.add_argument("--images", type=int, default=10000)
    parser.add_argument("--pairs", type=int, default=15000)
    parser.add_argument("--doubles", type=int, default=2000)
    parser.add_argument("--only-edits", action="store_true", help="measure the concurrent edits only (1.)")
    args = parser.parse_args()

    def verdict(key: str, value: float) -> str:
        return f"(target <= {TARGETS[key]:g}: {'ok' if value <= TARGETS[key] else 'MISSED'})"

    with LocalServer(fsync=True) as server, tempfile.TemporaryDirectory() as tmp:
        edits = concurrent_edits(server, args.annotators, args.seconds, args.think, args.shared_pairs)
        print(f"{args.annotators} annotators x {args.seconds:.0f} s: {edits['edits']} edits "
              f"({edits['edits_per_s']:.0f}/s), lost {edits['lost']}, correspondences stored {edits['stored']} "
              f"({'all' if edits['stored'] == edits['edits'] else 'MISMATCH'})")
        print(f"edit latency p50 {edits['p50_ms']:.1f} ms, p95 {edits['p95_ms']:.1f} ms "
              f"{verdict('p95_ms', edits['p95_ms'])}, max {edits['max_ms']:.1f} ms")
        print(f"  of which waiting to begin (the write lock, or an entity's lock): p50 {edits['wait_p50_ms']:.1f} ms, "
              f"p95 {edits['wait_p95_ms']:.1f} ms")
        if args.only_edits:
            print(f"machine load average at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
            return
        url, figures = flickr_sized(server, Path(tmp), args.images, args.pairs)
        counts = figures["counts"]
        print(f"import {counts['items']} images, {counts['pairs']} pairs, {counts['correspondences']} "
              f"correspondences: {figures['import']:.1f} s {verdict('import', figures['import'])}")
        print(f"open {figures['open']:.3f} s {verdict('open', figures['open'])}; counts + items "
              f"{figures['open_items']:.3f} s")
        doubles = double_annotate(url, args.doubles)
        from contactlab.cli.team import agreement_of_project

        with Project.open(url) as project:
            start = time.perf_counter()
            report = agreement_of_project(project, 0.05)
            seconds = time.perf_counter() - start
        overall = report["overall"]
        print(f"agreement over {overall['pairs']} double-annotated pairs ({doubles} perturbed): {seconds:.1f} s "
              f"{verdict('agreement', seconds)}; class kappa {overall['contact_class']['kappa']:.3f}, "
              f"75-map F1 {overall['regions']['75']['f1']:.3f}, facet F1 {overall['facets']['f1']:.3f}")
    print(f"machine load average at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
