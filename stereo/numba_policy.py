"""How this project compiles and threads its numba kernels (used by :mod:`stereo` and :mod:`sim`).

Fast-math flag sets (numba takes a plain ``set``; never mutate these):

- :data:`FASTMATH`: cost accumulation, box aggregation, winner-take-all and scanline DP
  kernels (their speed was measured with it). No ``nnan`` / ``ninf``: the kernels compare
  against large finite sentinels and need IEEE semantics. ``reassoc`` lets LLVM reorder
  float arithmetic, and it does so differently when a kernel is compiled fresh than when it
  is loaded from numba's cache: exact integer costs (SAD and census, SSD of 8-bit images)
  give the same bytes either way, zncc costs and SSD of non-integer images can differ in
  the last bit (and so in a winner or a sub-pixel fit) between a first run and later ones.
- :data:`FASTMATH_NO_REASSOC`: SGM's path kernels (and the grey-level conversion at the
  door). With ``reassoc``, LLVM summed SGM's path costs in a different order when a kernel
  was compiled fresh than when it was loaded from numba's cache (1-ulp sub-pixel differences
  between the first run and later ones, even for SAD); without it they are as fast and the
  path sums give the same bytes every run.
"""

from __future__ import annotations

import os

__all__ = ["FASTMATH", "FASTMATH_NO_REASSOC", "GOMP_SPINCOUNT", "apply_thread_policy"]

FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
FASTMATH_NO_REASSOC = FASTMATH - {"reassoc"}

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
