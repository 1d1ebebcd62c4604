"""Which C allocator a process runs on, and the environment that starts one on jemalloc.

The recorder is the one service that frees, on its writing thread, what zenoh's and the bus's
threads allocated, thousands of times a second, and the one whose memory crept on glibc's
malloc (fragmentation, most likely from that pattern). Fed a 5x stack's stream (3,000
messages/s) on its own with both cores busy, it grew 65.0 -> 80.6 MiB in 10 minutes, its
writer never more than 529 messages behind; with jemalloc preloaded it stayed at 64.4-65.3 MiB
(``bench/bench_recorder_allocator.py`` measures both). So ``railstep up`` and the container
start the recorder on jemalloc where it is installed (Debian/Ubuntu: ``libjemalloc2``), and the
recorder says which allocator it got. The api runs its Python objects on glibc's malloc
instead (``small_objects_environment``) and hands free pages back after a connection flood.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from collections.abc import Mapping
from pathlib import Path

JEMALLOC = "libjemalloc.so.2"  # a soname: the dynamic loader finds it on its usual path


def jemalloc_installed() -> bool:
    """Whether the dynamic loader can find jemalloc here."""
    return ctypes.util.find_library("jemalloc") is not None


def jemalloc_environment(environ: Mapping[str, str]) -> dict[str, str]:
    """Variables to add to ``environ`` so that a child process runs on jemalloc; none if
    jemalloc is not installed or the child preloads something already (that is kept)."""
    if not jemalloc_installed() or environ.get("LD_PRELOAD"):
        return {}
    return {"LD_PRELOAD": JEMALLOC}


def small_objects_environment(environ: Mapping[str, str]) -> dict[str, str]:
    """Variables to add to ``environ`` so that a child Python takes its small objects from
    the C allocator (``PYTHONMALLOC=malloc``) instead of pymalloc; none if the child's
    allocator is chosen already (that is kept).

    For the api: pymalloc frees a 1 MiB arena only once every object in it is gone, so the
    HTTP protocols of a flood of slow-body connections, interleaved with the api's own
    objects, left it 50 % larger after the flood; from glibc's malloc, whose free pages the
    api hands back after a churn of connections (``release_free_memory``), 4 %
    (``bench/bench_api_flood.py``)."""
    if environ.get("PYTHONMALLOC"):
        return {}
    return {"PYTHONMALLOC": "malloc"}


def allocator_in_use(maps: Path = Path("/proc/self/maps")) -> str:
    """ "jemalloc" if this process has it mapped, else "glibc malloc" (or "unknown" where
    /proc is not there to tell)."""
    try:
        mapped = maps.read_text()
    except OSError:
        return "unknown"
    return "jemalloc" if "libjemalloc" in mapped else "glibc malloc"


def release_free_memory() -> bool:
    """Hand the C allocator's free memory back to the system: glibc's ``malloc_trim(0)``
    (glibc keeps freed heap pages until then); True if it did. jemalloc returns its own
    free pages in time, so under it (or without glibc) this does nothing and says False."""
    if allocator_in_use() != "glibc malloc":
        return False
    try:
        libc = ctypes.CDLL(None)
        trim = libc.malloc_trim
    except (OSError, AttributeError):
        return False
    trim.argtypes = [ctypes.c_size_t]
    trim(0)
    return True
