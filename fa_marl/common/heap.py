"""Keep freed memory in the process's heap (glibc's ``mallopt``), on by default.

A simulator step allocates and frees arrays of 0.1-2 MB (rollouts, clearance queries, lidar
directions). glibc hands allocations above its mmap threshold (128 kB at first) fresh pages
from the kernel and returns the top of the heap once more than twice that is free, so each
such array costs a page fault per 4 kB on first touch, which on the virtual machines this
project is measured on costs more than the arithmetic written into it. Raising both
thresholds keeps those pages mapped and reused (``experiments/scale/heap_effect.py``
measures both effects; the README gives its figures).

Importing ``fa_marl.envs`` calls ``keep_freed_memory()``, for the whole process (freed
memory up to ``TRIM_THRESHOLD`` stays mapped: a long run's resident size stays near its
peak). It leaves the C library's settings alone where ``FA_MARL_KEEP_FREED_MEMORY=0`` or the
user set malloc's own (``GLIBC_TUNABLES`` with ``glibc.malloc.``, ``MALLOC_*_``
variables); elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import os

_M_TRIM_THRESHOLD = -1  #: mallopt parameters (glibc's malloc.h)
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 32 * 2**20  #: bytes: allocations below this come from the heap
TRIM_THRESHOLD = 256 * 2**20  #: bytes of free heap top kept before returning it to the system


def keep_freed_memory() -> bool:
    """Set glibc's mmap and trim thresholds (above); True if both were set."""
    if os.environ.get("FA_MARL_KEEP_FREED_MEMORY", "1") == "0" or _user_set_malloc():
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the C library the interpreter runs on
    except (OSError, AttributeError, TypeError):  # not glibc (musl, macOS, Windows)
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    )


def _user_set_malloc() -> bool:
    """Whether the environment already tunes glibc's malloc."""
    tunables = "glibc.malloc." in os.environ.get("GLIBC_TUNABLES", "")
    return tunables or any(name.startswith("MALLOC_") for name in os.environ)
