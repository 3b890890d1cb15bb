"""Helpers the benchmarks share (run as scripts, so ``benchmarks/`` is on the path)."""

from __future__ import annotations


def rss_mb() -> float:
    """This process's resident memory in MB (Linux /proc)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")
