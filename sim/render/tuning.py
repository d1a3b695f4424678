"""Process tuning for fast captures: glibc's malloc keeps freed memory, drjit's idle workers
are parked. Both are process-wide and measured on the 2-core reference machine
(docs/rendering.md, "How it renders"); the numba threading policy is
:mod:`stereo.numba_policy`'s.
"""

from __future__ import annotations

import ctypes
import os
import sys

__all__ = ["ENV_KEEP_FREED_MEMORY", "keep_freed_memory", "park_workers"]

ENV_KEEP_FREED_MEMORY = "ACTIVESTEREO_KEEP_FREED_MEMORY"
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters
_memory_kept = False


def keep_freed_memory() -> None:
    """Ask glibc's malloc to keep up to 256 MB of freed memory for reuse (arrays up to 32 MB
    from its heap), once per process; ``ACTIVESTEREO_KEEP_FREED_MEMORY=0`` leaves malloc alone.

    A capture returns ~30 MB of fresh arrays (640 x 480). With glibc's defaults the freed
    arrays of the previous capture go back to the OS and every page of the next one is
    faulted in again (1.2 us a page on the reference VM: ~6 ms a capture)."""
    global _memory_kept
    if _memory_kept or os.environ.get(ENV_KEEP_FREED_MEMORY, "1") == "0":
        return
    _memory_kept = True
    if not sys.platform.startswith("linux"):
        return
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc
        return
    mallopt(_M_MMAP_THRESHOLD, 32 << 20)  # glibc's largest; setting it fixes both thresholds
    mallopt(_M_TRIM_THRESHOLD, 256 << 20)


def park_workers() -> None:
    """Stop drjit's idle workers spinning (they busy-wait ~20 ms after a kernel, taking a core
    from the numba kernels that follow): restarting the pool (~0.1 ms) puts them to sleep."""
    import drjit as dr

    n = dr.thread_count()
    if n > 0:
        dr.set_thread_count(0)
        dr.set_thread_count(n)
