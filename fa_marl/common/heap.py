"""Keep freed memory in the process's heap (glibc's ``mallopt``), on by default.

A simulator step allocates and frees arrays of 0.1-2 MB (rollouts, clearance queries, lidar
directions). glibc hands allocations above its mmap threshold (128 kB at first) fresh pages
from the kernel and returns the top of the heap once more than twice that is free, so each
such array costs a page fault per 4 kB on first touch; on the virtual machines this project
is measured on that was up to 1.5 ms for four 0.6 MB arrays, more than the arithmetic
written into them. Raising both thresholds keeps those pages mapped and reused: ``fa-marl
bench --only batched`` measured 1.3-1.5x more env-steps/s with both agents planning at
N = 64 (the numbers are in the README).

Importing ``fa_marl.envs`` calls ``keep_freed_memory()``; set ``FA_MARL_KEEP_FREED_MEMORY=0``
to leave the C library's defaults. Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

_M_TRIM_THRESHOLD = -1  #: mallopt parameters (glibc's malloc.h)
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 32 * 2**20  #: bytes: allocations below this come from the heap
TRIM_THRESHOLD = 256 * 2**20  #: bytes of free heap top kept before returning it to the system


def keep_freed_memory() -> bool:
    """Set glibc's mmap and trim thresholds (above); True if both were set."""
    if os.environ.get("FA_MARL_KEEP_FREED_MEMORY", "1") == "0":
        return False
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):  # not glibc (musl, macOS, Windows)
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    )
