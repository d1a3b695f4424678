"""Blocks of rows handed out to a kernel's threads as they finish the last (work sharing).

numba's ``prange`` splits its iterations into equal shares, one per thread, whatever the
chunk size set (``numba.set_parallel_chunksize`` changes how the share is cut, not who runs
it: measured with numba 0.68's omp layer). A thread on a core another process shares then
holds back the whole call with its half. A kernel of independent blocks instead runs one
``prange`` iteration per thread, and each thread takes the next block of rows with
:func:`take_rows` until none is left::

    taken = np.zeros(1, np.int64)
    for _ in prange(workers):
        ...  # the thread's buffers
        while True:
            y0, y1 = take_rows(taken, first, stop, per)
            if y0 >= y1:
                break
            ...  # rows y0..y1-1

Which thread runs a block changes from call to call; what a block computes does not, so the
bytes of a result never depend on the load.

Where a kernel runs as many threads as the process has cores, :func:`threads_on_own_cores`
binds each to its own core while it runs. Left to Linux, a worker woken while every core is
busy is put beside the thread that woke it: beside one busy process on 2 cores, the two
threads of a kernel then shared one core and ran no faster than one thread (DP on Motorcycle
0.95-1.02x its one-thread time). Bound, the busy process shares a core with one of them only,
and the blocks go to the thread with a core of its own (0.70-0.72x).
"""

from __future__ import annotations

import errno
import os
import sys
import threading
from contextlib import contextmanager

import numpy as np
from llvmlite import ir
from numba import get_thread_id, njit, prange, types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["take_block", "take_rows", "threads_on_own_cores", "BIND_THREADS_VARIABLE"]

#: set to 0 to leave the kernels' threads where the scheduler puts them
BIND_THREADS_VARIABLE = "ACTIVESTEREO_BIND_THREADS"
#: the user binds the threads already (OpenMP's own settings): they are left alone
_USER_BINDING = ("OMP_PROC_BIND", "OMP_PLACES", "GOMP_CPU_AFFINITY", "KMP_AFFINITY")
_binding_works = None  # whether the threads can be bound: unknown until _can_bind looks


@intrinsic
def take_block(typingctx, counter):
    """The next block's index: ``counter[0]`` (a 1-element int64 array, 0 at the start),
    incremented atomically; values from ``counter[0]``'s start upwards, each returned once."""
    if not (isinstance(counter, types.Array) and counter.dtype == types.int64
            and counter.ndim == 1):
        return None
    sig = types.int64(counter)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, value=args[0])
        one = ir.Constant(ir.IntType(64), 1)
        return builder.atomic_rmw("add", ary.data, one, "monotonic")

    return sig, codegen


@njit(cache=True, inline="always")
def take_rows(taken, first, stop, per):
    """(y0, y1): the next block of ``per`` rows of first..stop-1 (the last one shorter), by
    :func:`take_block` on ``taken``; y0 >= y1 once none is left."""
    y0 = first + take_block(taken) * per
    return y0, min(stop, y0 + per)


@intrinsic
def _own_tid(typingctx):
    """The calling thread's Linux thread id (glibc's ``gettid``)."""
    sig = types.int64()

    def codegen(context, builder, signature, args):
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(32), []),
                                            "gettid")
        return builder.sext(builder.call(fn, []), ir.IntType(64))

    return sig, codegen


@njit(parallel=True, cache=True)
def _team_tids(workers):
    """The Linux thread id of each of the ``workers`` threads of a parallel loop, by numba
    thread id (-1 for one that ran no iteration)."""
    tids = np.full(workers, -1, np.int64)
    for _ in prange(workers):
        tids[get_thread_id()] = _own_tid()
    return tids


def _binding_cores(workers: int) -> list[int] | None:
    """The cores, one per thread, to bind ``workers`` kernel threads to; None where they are
    left alone: off Linux, when the user binds threads or set :data:`BIND_THREADS_VARIABLE`
    to 0, and unless there are as many threads as cores in the calling thread's CPU set (with
    fewer, binding would stack several processes' threads on the first cores)."""
    if (workers < 2 or not sys.platform.startswith("linux")
            or os.environ.get(BIND_THREADS_VARIABLE, "1") == "0"
            or any(v in os.environ for v in _USER_BINDING)):
        return None
    try:
        cores = sorted(os.sched_getaffinity(0))
    except OSError:
        return None
    return cores if len(cores) == workers else None


def _can_bind() -> bool:
    """Whether this process can read its threads' ids (a C library with ``gettid``: glibc
    2.30, musl 1.2.2; with an older one numba could not link :func:`_team_tids`, a fatal LLVM
    error rather than an exception) under numba's omp layer, the one whose team of threads is
    fixed from call to call; looked up once."""
    global _binding_works
    if _binding_works is None:
        import ctypes

        try:
            _binding_works = hasattr(ctypes.CDLL(None), "gettid")
        except OSError:
            _binding_works = False
    return _binding_works


@contextmanager
def threads_on_own_cores(workers: int):
    """Bind each of the ``workers`` threads of the numba kernel called inside the block to its
    own core of the calling thread's CPU set while it runs (the module docstring says why);
    their CPU sets are restored after, however the block ends. Yields whether they were bound
    (:func:`_binding_cores` and :func:`_can_bind` say when they are not).

    The block should hold the kernel call only: a thread started inside it would inherit the
    caller's one core, and :func:`stereo.numba_policy.free_cores` called inside it would see
    one core."""
    global _binding_works
    cores = _binding_cores(workers) if _binding_works is not False else None
    bound = []  # (thread id, its CPU set before, its core)
    failed = False
    try:
        if cores is not None and _can_bind():
            import numba

            tids = _team_tids(workers).tolist()
            if numba.threading_layer() != "omp":
                _binding_works = False  # tbb and workqueue teams change from call to call
            # one iteration a thread, the caller's first
            elif (len(set(tids)) == workers and min(tids) > 0
                  and tids[0] == threading.get_native_id()):
                for tid, core in zip(tids, cores, strict=True):
                    try:
                        bound.append((tid, os.sched_getaffinity(tid), core))
                        os.sched_setaffinity(tid, (core,))
                    except OSError:
                        failed = True
                        break
        yield len(bound) == workers and not failed
    finally:
        for tid, before, core in bound:
            _restore(tid, before, core)


def _restore(tid: int, before, core: int) -> None:
    """Give thread ``tid`` back its CPU set ``before``, unless something else changed it from
    ``core`` meanwhile; where ``before`` is no longer allowed (a cpuset that shrank), every
    core the system allows."""
    try:
        if os.sched_getaffinity(tid) != {core}:
            return
        try:
            os.sched_setaffinity(tid, before)
        except OSError as exc:
            if exc.errno != errno.EINVAL:
                raise
            os.sched_setaffinity(tid, range(os.cpu_count() or 1))
    except ProcessLookupError:  # the thread ended
        pass
