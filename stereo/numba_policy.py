"""How this project compiles and threads its numba kernels (used by :mod:`stereo` and :mod:`sim`).

:data:`FASTMATH` is the one fast-math flag set of every stereo kernel (numba takes a plain
``set``; never mutate it). No ``nnan`` / ``ninf``: the kernels compare against large finite
sentinels and need IEEE semantics. No ``reassoc``: with it LLVM reordered float sums
differently when a kernel was compiled fresh than when it was loaded from numba's cache, so
the first run after a compile gave other bytes than later runs (SGM's path sums even for SAD,
and every zncc cost or SSD of non-integer images, by an ulp and so sometimes in a winner or a
sub-pixel fit). Without it the kernels were as fast (``experiments/bench_stereo.py``, every
engine within 1 %), and fresh and cached compiles give the same bytes
(``tests/test_stereo_optim.py``).
"""

from __future__ import annotations

import os

__all__ = ["FASTMATH", "GOMP_SPINCOUNT", "apply_thread_policy"]

FASTMATH = {"nsz", "arcp", "contract", "afn"}

# libgomp's workers (numba's 'omp' threading layer) spin 300 000 pause instructions (several ms
# on recent x86) after each parallel loop, taking a core from the Mitsuba ray casts that follow
# the renderer's numba kernels. 30 000 (about 1 ms) keeps the stereo kernels' back-to-back loops
# as fast.
GOMP_SPINCOUNT = "30000"


def apply_thread_policy() -> None:
    """Set the process's ``GOMP_SPINCOUNT`` to :data:`GOMP_SPINCOUNT` unless already set.

    libgomp reads it when numba first starts its threads, so call this before the first
    parallel kernel runs (importing :mod:`stereo` does). Idempotent; a value the user set is
    kept.
    """
    os.environ.setdefault("GOMP_SPINCOUNT", GOMP_SPINCOUNT)
