"""omnivo.allocator: the glibc limits are set, a user's environment wins, and freed maps are reused."""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import pytest

from omnivo import allocator

GLIBC = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"
needs_glibc = pytest.mark.skipif(not GLIBC, reason="mallopt limits are glibc's")

FRAME_PATTERN = """
import resource, sys
import numpy as np
if sys.argv[1] == "tuned":
    from omnivo.allocator import keep_freed_memory
    assert all(keep_freed_memory().values())
def frame():  # twenty 1 MB maps alive at once, then all freed: one frame's worth
    maps = [np.ones(1 << 17) for _ in range(20)]
    del maps
for _ in range(3):
    frame()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(10):
    frame()
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) // 10)
"""
"""Prints the minor page faults per frame once the allocator has settled."""

PAGES_PER_FRAME = 20 * (1 << 20) // 4096


def _faults_per_frame(mode: str) -> int:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    out = subprocess.run([sys.executable, "-c", FRAME_PATTERN, mode], capture_output=True, text=True, check=True,
                         env=env).stdout
    return int(out.split()[-1])


class TestKeepFreedMemory:
    @needs_glibc
    def test_sets_both_limits(self, monkeypatch):
        for name in ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_"):
            monkeypatch.delenv(name, raising=False)
        assert allocator.keep_freed_memory() == {"MALLOC_MMAP_THRESHOLD_": True, "MALLOC_TRIM_THRESHOLD_": True}

    @needs_glibc
    def test_an_environment_variable_wins(self, monkeypatch):
        monkeypatch.delenv("MALLOC_MMAP_THRESHOLD_", raising=False)
        monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", str(1 << 20))
        assert allocator.keep_freed_memory() == {"MALLOC_MMAP_THRESHOLD_": True, "MALLOC_TRIM_THRESHOLD_": False}

    def test_nothing_is_set_without_mallopt(self, monkeypatch):
        monkeypatch.setattr(allocator, "_mallopt", lambda: None)
        assert allocator.keep_freed_memory() == {"MALLOC_MMAP_THRESHOLD_": False, "MALLOC_TRIM_THRESHOLD_": False}

    @needs_glibc
    def test_freed_maps_are_reused_instead_of_faulted_in_again(self):
        default, tuned = _faults_per_frame("default"), _faults_per_frame("tuned")
        # glibc's defaults give the freed 20 MB back at once and fault it in again next frame
        assert default > 0.8 * PAGES_PER_FRAME
        assert tuned < 0.05 * PAGES_PER_FRAME


def test_every_command_sets_the_limits_first():
    code = ("import omnivo.allocator as a, omnivo.cli.main as m; calls = []; "
            "a.keep_freed_memory = lambda: calls.append(1) or {}; m.main(['--version']); print('calls', len(calls))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "calls 1"
