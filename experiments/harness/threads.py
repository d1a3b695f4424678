"""Thread control that works in any host process: a pool worker, a Dask worker (with or without
a nanny), a user's own process calling the runner or the engines.

numba reads ``NUMBA_NUM_THREADS`` when it starts its thread pool and again before every compile,
and refuses a value that differs from the pool it launched ("Cannot set NUMBA_NUM_THREADS to a
different value once the threads have been launched"). So the variable is only ever written in
a process that has not imported numba yet (:func:`prepare_process`, a spawned pool worker's
first step); everywhere else :func:`limit_threads` asks numba for at most ``n`` of the threads
it launched (``numba.set_num_threads``, per calling thread), and OpenCV and drjit through their
own calls. BLAS reads its variables when it loads (numpy loads it at import): the variables
are set for the libraries still to come, and the project's kernels do not use BLAS.
"""

from __future__ import annotations

import os
import sys

__all__ = ["THREAD_ENV", "available_cores", "limit_threads", "prepare_process"]

#: the variables the thread pools of numba (its OpenMP layer), OpenCV and BLAS read at start
THREAD_ENV = ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "OPENCV_FOR_THREADS_NUM")
#: the ones that may be set at any time: the libraries that read them later do so at load
_LATE_ENV = tuple(v for v in THREAD_ENV if v != "NUMBA_NUM_THREADS")

_library_threads: int | None = None


def available_cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def prepare_process(n: int) -> None:
    """Start this process's thread pools with ``n`` threads: the variables of
    :data:`THREAD_ENV`, numba's only while numba is not imported yet (a fresh process)."""
    names = THREAD_ENV if "numba" not in sys.modules else _LATE_ENV
    for var in names:
        os.environ[var] = str(n)


def limit_threads(n: int) -> int:
    """Run this thread's numba kernels, and this process's OpenCV and drjit (Mitsuba's LLVM
    backend), on at most ``n`` threads; returns the numba threads granted (at most the pool
    numba launched). Never changes numba's configured pool, so it works in any process, a Dask
    worker whose numba threads already run included; numba's count is per calling thread, so
    it is set on every call."""
    global _library_threads
    if n < 1:
        raise ValueError(f"threads must be >= 1, got {n}")
    import numba

    if _library_threads != n:
        for var in _LATE_ENV:
            os.environ[var] = str(n)
        import cv2
        import drjit

        cv2.setNumThreads(n)
        drjit.set_thread_count(n)
        _library_threads = n
    granted = min(n, numba.config.NUMBA_NUM_THREADS)
    numba.set_num_threads(granted)
    return granted
