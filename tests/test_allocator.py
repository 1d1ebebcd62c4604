"""The recorder runs on jemalloc where it is installed (services/common/allocator.py)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from services.common import allocator
from services.common.allocator import allocator_in_use, jemalloc_environment, jemalloc_installed


def test_a_process_map_with_jemalloc_says_jemalloc_and_one_without_says_glibc(tmp_path: Path):
    with_it, without = tmp_path / "with", tmp_path / "without"
    with_it.write_text("7f00-7f01 r-xp 0 08:01 1 /usr/lib/x86_64-linux-gnu/libjemalloc.so.2\n")
    without.write_text("7f00-7f01 r-xp 0 08:01 1 /usr/lib/x86_64-linux-gnu/libc.so.6\n")
    assert allocator_in_use(with_it) == "jemalloc"
    assert allocator_in_use(without) == "glibc malloc"
    assert allocator_in_use(tmp_path / "no such file") == "unknown"


def test_no_jemalloc_installed_means_nothing_preloaded(monkeypatch):
    monkeypatch.setattr(allocator.ctypes.util, "find_library", lambda _name: None)
    assert jemalloc_environment({}) == {}


def test_a_preload_already_asked_for_is_kept(monkeypatch):
    monkeypatch.setattr(allocator.ctypes.util, "find_library", lambda _name: "libjemalloc.so.2")
    assert jemalloc_environment({"LD_PRELOAD": "libasan.so"}) == {}
    assert jemalloc_environment({}) == {"LD_PRELOAD": "libjemalloc.so.2"}


@pytest.mark.skipif(not jemalloc_installed(), reason="jemalloc is not installed (libjemalloc2)")
def test_a_process_started_with_that_environment_runs_on_jemalloc():
    env = {**os.environ, **jemalloc_environment(os.environ)}
    code = "from services.common.allocator import allocator_in_use; print(allocator_in_use())"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "jemalloc", out.stderr
