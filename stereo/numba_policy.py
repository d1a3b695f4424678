"""How this project compiles and threads its numba kernels (used by :mod:`stereo` and :mod:`sim`).

:data:`FASTMATH` is the one fast-math flag set of the stereo kernels that use one (numba takes a
plain ``set``; never mutate it). No ``nnan`` / ``ninf``: the kernels compare against large finite
sentinels and need IEEE semantics. No ``reassoc``: with it LLVM reordered float sums
differently when a kernel was compiled fresh than when it was loaded from numba's cache, so
the first run after a compile gave other bytes than later runs (SGM's path sums even for SAD,
and every zncc cost or SSD of non-integer images, by an ulp and so sometimes in a winner or a
sub-pixel fit). Without it the kernels were as fast (``activestereo bench stereo``, every
engine within 1 %), and fresh and cached compiles give the same bytes
(``tests/test_stereo_optim.py``).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = ["FASTMATH", "GOMP_SPINCOUNT", "apply_policy", "apply_thread_policy",
           "apply_cache_policy", "numba_cache_dir"]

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


def numba_cache_dir(root: Path | None = None) -> Path:
    """Where numba caches this project's compiled kernels: a folder named after a hash of the
    source files that define numba kernels (in :mod:`stereo` and :mod:`sim`; a kernel can only
    call kernels), under ``$XDG_CACHE_HOME/activestereo/numba`` (default
    ``~/.cache/activestereo/numba``).

    numba keys a cached kernel on its own file only, while the kernel holds the compiled code
    of the functions it calls from other files: after an edit or an upgrade of a callee, the
    caller's stale cache would run the old code. One folder per source hash never mixes them.
    ``root``: the folder holding the packages (default: this installation's).
    """
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent.parent if root is None else Path(root)
    for package in ("stereo", "sim"):
        for path in sorted((root / package).rglob("*.py")):
            source = path.read_bytes()
            if b"njit" in source:
                h.update(path.relative_to(root).as_posix().encode())
                h.update(source)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "activestereo" / "numba" / h.hexdigest()[:16]


def apply_cache_policy() -> None:
    """Point ``NUMBA_CACHE_DIR`` at :func:`numba_cache_dir` unless it is already set (a value
    the user set is kept). numba reads it when it is first imported, so this must run before
    (importing :mod:`stereo` or :mod:`sim` does, before they import numba)."""
    if "NUMBA_CACHE_DIR" not in os.environ:
        os.environ["NUMBA_CACHE_DIR"] = str(numba_cache_dir())


def apply_policy() -> None:
    """:func:`apply_thread_policy` and :func:`apply_cache_policy`."""
    apply_thread_policy()
    apply_cache_policy()
