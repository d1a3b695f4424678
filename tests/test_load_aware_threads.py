"""The engines' thread count follows the cores this process gets (stereo.numba_policy): the
arithmetic of free cores, what /proc says beside a busy process, and results whose bytes do
not depend on how many threads ran them."""

import subprocess
import sys
import time
from contextlib import contextmanager

import numba
import numpy as np
import pytest
from numba import njit, prange
from test_stereo_optim import noisy_flat_pair

from stereo import block_match, numba_policy, scanline_dp, sgm, spacetime_sequence
from stereo.sharing import take_block


@pytest.mark.parametrize(("cores", "machine", "runnable", "own", "free"), [
    (2, 2, 1, 1, 2),   # only the caller runs: both cores free
    (2, 2, 2, 1, 1),   # one busy process on a 2-core machine
    (2, 2, 5, 1, 1),   # four of them: never fewer than one
    (2, 64, 30, 1, 2),  # a busy 64-core host leaves a 2-core container its cores
    (16, 16, 4, 2, 14),  # two of our threads run (one spinning worker): three others
    (4, 8, 1, 3, 4),   # more of ours running than the machine counts (a race): no others
])
def test_usable_cores_subtracts_only_other_processes(cores, machine, runnable, own, free):
    assert numba_policy.usable_cores(cores, machine, runnable, own) == free


def test_process_cores_is_the_affinity_set():
    import os

    assert 1 <= numba_policy.process_cores() <= len(os.sched_getaffinity(0))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads Linux's /proc")
def test_a_busy_process_is_seen_as_a_runnable_other():
    """/proc counts a spinning child as runnable and not as one of ours; free_cores drops by
    one where the machine has no spare core for it."""
    counts = numba_policy._runnable_threads()
    assert counts is not None and counts[1] >= 1 and counts[0] >= counts[1]
    child = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.3)
        others = []
        for _ in range(20):
            running, own = numba_policy._runnable_threads()
            others.append(running - own)
            time.sleep(0.01)
        assert max(others) >= 1  # the child, running on its core
        if numba_policy.process_cores() == 2 == __import__("os").cpu_count():
            assert min(numba_policy.free_cores() for _ in range(5)) == 1
    finally:
        child.kill()
        child.wait()


def test_load_aware_threads_restores_the_callers_settings():
    asked = numba.get_num_threads()
    with numba_policy.load_aware_threads(follow_load=True) as used:
        assert 1 <= used <= asked
        assert numba.get_num_threads() == used
    assert numba.get_num_threads() == asked


@njit(parallel=True)
def _share_blocks(owner, work, workers):
    """owner[b] = the thread that ran block b; block b spins work[b] steps."""
    taken = np.zeros(1, np.int64)
    for _ in prange(workers):
        while True:
            b = take_block(taken)
            if b >= owner.shape[0]:
                break
            owner[b] = numba.get_thread_id()
            s = 0.0
            for i in range(work[b]):
                s += np.sqrt(i + 1.0)
            work[b] = int(s) % 7


def test_blocks_are_taken_once_each_by_the_threads_that_are_free():
    """A thread busy with a long block takes no more while the others take the rest: numba's
    prange alone gives each thread half the blocks whatever the chunk size (measured: the
    first 8 of 16 to thread 0 with set_parallel_chunksize(1))."""
    owner = np.full(16, -1, np.int64)
    work = np.full(16, 20_000, np.int64)
    _share_blocks(owner, work.copy(), 1)
    assert (owner == 0).all()  # one thread: every block, in turn
    if numba.get_num_threads() < 2:
        pytest.skip("needs two numba threads")
    work[0] = 200 * 20_000  # block 0 takes 200 times the others
    owner[:] = -1
    _share_blocks(owner, work.copy(), 2)
    assert (owner >= 0).all() and set(owner) <= {0, 1}
    slow = owner[0]
    assert np.sum(owner == slow) <= 3  # the other thread took (nearly) all the others


def _inputs():
    left, right, _ = noisy_flat_pair(3, h=40, w=72)
    rng = np.random.default_rng(0)
    left = np.clip(left + rng.normal(0, 1e-3, left.shape), 0, 1).astype(np.float32)
    return left, right


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two numba threads")
@pytest.mark.parametrize("paths, cost", [(5, "zncc"), (8, "sad"), (4, "census")])
def test_sgm_gives_the_same_bytes_on_the_cores_it_gets(paths, cost, monkeypatch):
    """SGM follows the load: one thread on a busy machine, two on a quiet one, the same bytes
    (non-8-bit zncc sums are where a layout that followed the load would show)."""
    left, right = _inputs()
    monkeypatch.setattr(numba_policy, "free_cores", lambda: 64)
    two = sgm(left, right, 16, (5, 5), paths=paths, cost=cost)
    monkeypatch.setattr(numba_policy, "free_cores", lambda: 1)
    one = sgm(left, right, 16, (5, 5), paths=paths, cost=cost)
    assert one.tobytes() == two.tobytes()


@contextmanager
def _one_worker(**_):
    yield 1


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two numba threads")
@pytest.mark.parametrize("engine", ["bm-zncc", "dp", "sequence"])
def test_block_kernels_give_the_same_bytes_however_the_blocks_are_shared(engine, monkeypatch):
    """The blocks shared out to two threads (in an order that changes from call to call) give
    the bytes of one thread taking them all in turn (the same blocks: their layout follows
    numba.get_num_threads(), not the load)."""
    import stereo.dp
    import stereo.local

    left, right = _inputs()
    run = {
        "bm-zncc": lambda: block_match(left, right, 16, (5, 5), cost="zncc"),
        "dp": lambda: scanline_dp(left, right, 16, (5, 5)),
        "sequence": lambda: spacetime_sequence(np.stack([left] * 4), np.stack([right] * 4), 16,
                                               (5, 3, 3), cost="zncc"),
    }[engine]
    shared = [run().tobytes() for _ in range(3)]
    for module in (stereo.local, stereo.dp):
        monkeypatch.setattr(module, "load_aware_threads", _one_worker)
    alone = run().tobytes()
    assert all(b == alone for b in shared)


def _cpu_sets() -> dict[int, set[int]]:
    """{thread id: CPU set} of this process's threads now (numba's started first)."""
    import os

    from stereo import sharing

    sharing._team_tids(numba.get_num_threads())
    return {int(t): os.sched_getaffinity(int(t)) for t in os.listdir("/proc/self/task")}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux thread affinity")
def test_kernel_threads_are_bound_one_to_a_core_while_they_run_and_restored_after(monkeypatch):
    """With as many numba threads as cores, each kernel thread runs on its own core (the caller
    on the first) and gets its CPU set back after; with fewer, or switched off, none is
    bound."""
    import os
    import threading

    from stereo import sharing

    cores = sorted(os.sched_getaffinity(0))
    n = numba.get_num_threads()
    if len(cores) < 2 or n != len(cores):
        pytest.skip("needs as many numba threads as cores, at least two")
    monkeypatch.delenv(sharing.BIND_THREADS_VARIABLE, raising=False)
    for v in ("OMP_PROC_BIND", "OMP_PLACES", "GOMP_CPU_AFFINITY", "KMP_AFFINITY"):
        monkeypatch.delenv(v, raising=False)
    before = _cpu_sets()
    with sharing.threads_on_own_cores(n) as bound:
        inside = _cpu_sets()
        tids = sharing._team_tids(n).tolist()
    assert bound
    assert [inside[t] for t in tids] == [{c} for c in cores]
    assert tids[0] == threading.get_native_id()
    assert _cpu_sets() == before
    with sharing.threads_on_own_cores(n - 1) as bound:  # fewer threads than cores
        assert not bound and _cpu_sets() == before
    monkeypatch.setenv(sharing.BIND_THREADS_VARIABLE, "0")
    with sharing.threads_on_own_cores(n) as bound:
        assert not bound and _cpu_sets() == before


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux thread affinity")
def test_bound_threads_give_the_same_bytes_and_are_restored_after_an_error(monkeypatch):
    """An engine gives the same bytes with its threads bound or not, and a kernel that raises
    inside, bound, leaves every thread's CPU set as it was."""
    from stereo import sharing

    left, right = _inputs()
    monkeypatch.delenv(sharing.BIND_THREADS_VARIABLE, raising=False)
    before = _cpu_sets()
    bound = scanline_dp(left, right, 16, (5, 5)).tobytes()
    n = numba.get_num_threads()
    with pytest.raises(RuntimeError), sharing.threads_on_own_cores(n) as bound_inside:
        assert bound_inside or n != len(__import__("os").sched_getaffinity(0))
        raise RuntimeError("inside the kernel")
    assert _cpu_sets() == before
    monkeypatch.setenv(sharing.BIND_THREADS_VARIABLE, "0")
    assert scanline_dp(left, right, 16, (5, 5)).tobytes() == bound
