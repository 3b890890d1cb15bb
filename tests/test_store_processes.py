"""The store under real processes, on both back ends: kill -9 in the middle of edits, two concurrent writers."""

from __future__ import annotations

import os
import random
import signal
import sqlite3
import subprocess
import sys
import time

from contactlab.annotate.signature import PairAnnotation
from contactlab.io.store import DB_NAME, Project
from contactlab.io.store.postgres import is_url

WRITER = """
import sys
from contactlab.annotate.signature import Correspondence
from contactlab.io.store import Project

import os, time
folder, pair_id, count, region = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
with Project.open(folder, actor=f"writer{region}") as project:
    while len(sys.argv) > 5 and not os.path.exists(sys.argv[5]):
        time.sleep(0.01)
    for k in range(count):
        entry = project.add_correspondence(pair_id, Correspondence(region, k % 75))
        print(entry.id, flush=True)
        time.sleep(0.002)  # as an app or a batch job does between edits: gives the other writer a turn
"""


def _project_with_pair(folder) -> int:
    with Project.create(folder) as project:
        item = project.add_item("img")
        project.add_person(item)
        project.add_person(item)
        return project.add_pair(item, PairAnnotation(0, 1))


def _writer(folder, pair_id: int, count: int, region: int, go=None) -> subprocess.Popen:
    args = [str(folder), str(pair_id), str(count), str(region)] + ([str(go)] if go else [])
    return subprocess.Popen([sys.executable, "-c", WRITER, *args], stdout=subprocess.PIPE, text=True)


def test_kill_9_loses_no_committed_edit(store_location):
    folder = store_location
    pair_id = _project_with_pair(folder)
    rng = random.Random(3)
    reported: list[int] = []
    for round_ in range(3):
        writer = _writer(folder, pair_id, 100000, round_)
        for _ in range(rng.randint(5, 40)):
            reported.append(int(writer.stdout.readline()))
        time.sleep(rng.random() * 0.05)  # kill at an arbitrary point of a later edit
        os.kill(writer.pid, signal.SIGKILL)
        writer.wait()
        reported += [int(line) for line in writer.stdout.read().split()]
        writer.stdout.close()
        if not is_url(folder):
            check = sqlite3.connect(os.path.join(folder, DB_NAME))
            assert check.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
            check.close()
        with Project.open(folder) as project:
            logged = [e.id for e in project.history(pair_id) if e.action == "pair.add_correspondence"]
            assert set(reported) <= set(logged)
            assert len(logged) - len(reported) <= 1  # at most the edit done just before the kill, unreported
            assert len(project.annotation(pair_id).correspondences) == len(logged)
        reported = logged  # the one committed but unreported edit counts from now on


def test_two_writers_lose_nothing(store_location, tmp_path):
    folder = store_location
    pair_id = _project_with_pair(folder)
    count = 100
    go = tmp_path / "go"
    writers = [_writer(folder, pair_id, count, region, go) for region in (10, 20)]
    time.sleep(1.5)  # both processes open the project, then start together
    go.touch()
    outputs = [w.communicate(timeout=300)[0] for w in writers]
    assert [w.returncode for w in writers] == [0, 0]
    assert all(len(out.split()) == count for out in outputs)
    with Project.open(folder) as project:
        corrs = project.annotation(pair_id).correspondences
        assert len(corrs) == 2 * count
        for region in (10, 20):
            mine = [c.region_b for c in corrs if c.region_a == region]
            assert mine == [k % 75 for k in range(count)]
        actors = [e.actor for e in project.history(pair_id) if e.action == "pair.add_correspondence"]
        runs = 1 + sum(a != b for a, b in zip(actors, actors[1:]))
        assert runs > 2, "the two writers did not overlap in time"
