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
"""

from __future__ import annotations

from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

__all__ = ["take_block", "take_rows"]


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
