"""A process's CPU time and resident memory, read from /proc (Linux), for the benchmarks."""

from __future__ import annotations

import os


def cpu_seconds(pid: int | str = "self") -> float:
    """User + system CPU time (s) the process has used."""
    with open(f"/proc/{pid}/stat") as stat:
        fields = stat.read().rsplit(")", 1)[1].split()  # the name, in parentheses, may hold spaces
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def parent_pid(pid: int | str) -> int:
    with open(f"/proc/{pid}/stat") as stat:
        return int(stat.read().rsplit(")", 1)[1].split()[1])


def rss_mib(pid: int | str = "self") -> float:
    """Resident set size (MiB)."""
    with open(f"/proc/{pid}/status") as status:
        line = next(line for line in status if line.startswith("VmRSS:"))
    return int(line.split()[1]) / 1024
