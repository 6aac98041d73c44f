"""Keep freed heap memory in the process for reuse (glibc malloc tuning), once per process.

A build allocates and frees the same large arrays for every episode (tens of MB per camera clip).
By default glibc serves those with mmap and returns them to the kernel when freed, so every
episode touches fresh pages again. On virtual machines with free-page reporting (Firecracker,
balloon drivers: most cloud VMs, CI's machine among them) a fresh page costs a hypervisor fault,
about 10 us per 4 KiB page here: ~2 ms per 256x256 camera-frame of output arrays, a third of the
source's own conversion cost (benchmarks/generate.py). Serving large blocks from the heap and never
trimming it lets later episodes reuse pages that are already mapped. The cost is that a worker
keeps its peak heap until it exits.

Set DATAENGINE_MALLOC_TUNING=0 to leave malloc alone. No-op where glibc is not the C library.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3     # mallopt parameter numbers (malloc.h)
MMAP_THRESHOLD = 1 << 30                        # blocks below 1 GiB come from the heap
TRIM_THRESHOLD = (1 << 31) - 1                  # never give the heap's top back to the kernel

_applied: bool | None = None


def retain_freed_memory() -> bool:
    """Apply the tuning in this process (idempotent). Returns whether it is in effect."""
    global _applied
    if _applied is None:
        _applied = False
        if os.environ.get("DATAENGINE_MALLOC_TUNING", "1") != "0":
            try:
                libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
                mallopt = libc.mallopt
            except (OSError, AttributeError):
                return False
            _applied = bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and \
                bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    return _applied
