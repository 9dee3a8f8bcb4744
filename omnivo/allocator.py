"""The C allocator's settings for a process that makes and frees the same large per-frame maps.

Every frame of a run allocates dozens of image-sized maps (0.1–10 MB each: numpy arrays, OpenCV
outputs) and frees them again.  glibc's malloc serves such blocks with ``mmap`` (above a threshold
it raises on its own only as blocks are freed) and gives freed memory at the top of a heap back to
the system beyond a trim threshold; either way the next frame's maps come as fresh pages, and each
fresh page costs a page fault and the kernel zeroing it.  :func:`keep_freed_memory` raises both
limits, so that freed maps are reused: the minor page faults of a 40-frame 512×256 ``omnivo run``
halve (about 66,000 → 32,000, most of the rest are its imports) and its CPU time per frame drops by
2–4 % at 512×256, 1024×512 and 2048×1024 (``tools/bench_vo.py``; README, "Speed and resolution").
The outputs are the same: only where the memory comes from changes.

The cost is memory kept: up to :data:`TRIM_THRESHOLD_BYTES` of freed memory per heap stays with the
process instead of going back to the system, and blocks reused from a heap fragment it a little: the
peak resident memory of a 12-frame 2048×1024 run rose from 1168 to 1264 MB (+8 %), of a 512×256 run
by 1–3 MB.  An environment variable that sets either limit (``MALLOC_MMAP_THRESHOLD_``,
``MALLOC_TRIM_THRESHOLD_``) wins; elsewhere than on glibc nothing is changed.
"""

from __future__ import annotations

import ctypes
import os
import sys

MMAP_THRESHOLD_BYTES = 32 << 20
"""Blocks from this size up are still mapped on their own (glibc's largest allowed threshold on
64-bit): a 2048×1024 frame's float64 ray grids (48 MB) go straight back to the system when freed."""

TRIM_THRESHOLD_BYTES = 256 << 20
"""Free memory at the top of a heap is given back to the system only beyond this."""

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
"""``mallopt`` parameter numbers (glibc's malloc.h)."""

_LIMITS = (("MALLOC_MMAP_THRESHOLD_", _M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES),
           ("MALLOC_TRIM_THRESHOLD_", _M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
"""(the environment variable that sets it too, ``mallopt`` parameter, value) of each limit."""


def keep_freed_memory() -> dict[str, bool]:
    """Apply :data:`MMAP_THRESHOLD_BYTES` and :data:`TRIM_THRESHOLD_BYTES` (process-wide, every thread)
    → {environment variable name: whether this call set that limit}.

    A limit whose environment variable is set is left as the user chose; on a C library without
    glibc's ``mallopt`` (macOS, Windows) or one that ignores it (musl) nothing is set.
    """
    mallopt = _mallopt()
    return {name: mallopt is not None and name not in os.environ and mallopt(param, value) == 1
            for name, param, value in _LIMITS}


def _mallopt():
    """glibc's ``int mallopt(int, int)``, or None where there is none."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        fn = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return None
    fn.argtypes, fn.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return fn
