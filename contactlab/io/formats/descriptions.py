"""``descriptions``: each described pair twice (as is, and with A and B swapped) as ``descriptions.jsonl``."""

from __future__ import annotations

import json
from pathlib import Path

from contactlab.annotate.signature import swap_roles
from contactlab.atomic import write_text_atomic
from contactlab.io.formats.common import sample_names
from contactlab.io.formats.registry import ExportFormat, ExportOptions, Progress, register
from contactlab.io.store import Snapshot


def export_descriptions(snapshot: Snapshot, out: Path, progress: Progress, options: ExportOptions) -> list[Path]:
    rows = list(sample_names(snapshot))
    advance = progress("descriptions", len(rows))
    lines = []
    for name, item, pair in rows:
        advance(1)
        a = pair.annotation
        if not a.description:
            continue
        base = {"sample": name, "image": item.name, "contact_class": a.contact_class}
        lines.append({**base, "person_ids": [a.person_a, a.person_b], "description": a.description, "swapped": False})
        lines.append({**base, "person_ids": [a.person_b, a.person_a], "description": swap_roles(a.description),
                      "swapped": True})
    path = out / "descriptions.jsonl"
    write_text_atomic(path, "".join(json.dumps(line, ensure_ascii=False) + "\n" for line in lines))
    return [path]


register(ExportFormat(
    name="descriptions", order=3, write=export_descriptions,
    description="the pairs' text descriptions, each also with A and B swapped",
    writes="`OUT/descriptions.jsonl`: each described pair twice, as is and swapped (`person_ids` reversed, \"person A\"/\"person B\" and \"A's\"/\"B's\" exchanged in the text)",
))
