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
import math
import os
import sys
import time
from contextlib import contextmanager
from pathlib import Path

__all__ = ["FASTMATH", "GOMP_SPINCOUNT", "apply_policy", "apply_thread_policy",
           "apply_cache_policy", "numba_cache_dir", "process_cores", "free_cores",
           "usable_cores", "load_aware_threads", "kernel_running", "in_kernel"]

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


#: files without kernels whose constants kernels compile in (the costs' kernel codes)
_KERNEL_CONSTANTS = ("stereo/cost_catalog.py",)


def numba_cache_dir(root: Path | None = None) -> Path:
    """Where numba caches this project's compiled kernels: a folder named after a hash of the
    source files that define numba kernels or intrinsics (in :mod:`stereo` and :mod:`sim`; a
    kernel can only call kernels) and of those whose constants they compile in
    (:data:`_KERNEL_CONSTANTS`),
    under ``$XDG_CACHE_HOME/activestereo/numba`` (default ``~/.cache/activestereo/numba``).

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
            name = path.relative_to(root).as_posix()
            if b"njit" in source or b"@intrinsic" in source or name in _KERNEL_CONSTANTS:
                h.update(name.encode())
                h.update(source)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "activestereo" / "numba" / h.hexdigest()[:16]


def apply_cache_policy() -> None:
    """Point ``NUMBA_CACHE_DIR`` at :func:`numba_cache_dir` unless it is already set (a value
    the user set is kept). numba reads it when it is first imported; where numba was imported
    first (a script or notebook that imports it before :mod:`stereo`), its read setting is
    changed too. Without that, this project's kernels were cached beside their source files,
    keyed on their own file only, and a kernel could run a callee's old code after the
    callee changed. Must run before the kernels are defined (importing :mod:`stereo` or
    :mod:`sim` does)."""
    if "NUMBA_CACHE_DIR" in os.environ:
        return
    os.environ["NUMBA_CACHE_DIR"] = str(numba_cache_dir())
    config = sys.modules.get("numba.core.config")
    if config is not None and not config.CACHE_DIR:
        config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]


def apply_policy() -> None:
    """:func:`apply_thread_policy` and :func:`apply_cache_policy`."""
    apply_thread_policy()
    apply_cache_policy()


# ---------------------------------------------------------------------------------------------
# Threads that follow the cores this process actually gets
# ---------------------------------------------------------------------------------------------

def _cgroup_quota_cores() -> float:
    """The cgroup v2 CPU quota (``cpu.max``) of this process in cores; inf without one."""
    try:
        with open("/proc/self/cgroup", encoding="ascii") as f:
            rel = next((ln.strip().split(":", 2)[2] for ln in f if ln.startswith("0::")), None)
        if rel is None:
            return math.inf
        with open(f"/sys/fs/cgroup{rel.rstrip('/')}/cpu.max", encoding="ascii") as f:
            quota, period = f.read().split()
        return math.inf if quota == "max" else max(1.0, int(quota) / int(period))
    except (OSError, ValueError, IndexError):
        return math.inf


def process_cores() -> int:
    """The cores this process may run on: its CPU affinity, capped by its cgroup's CPU quota."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    quota = _cgroup_quota_cores()
    return max(1, cores if quota == math.inf else min(cores, math.floor(quota)))


def _runnable_threads() -> tuple[int, int] | None:
    """(runnable threads on the machine, runnable threads of this process) now, from Linux's
    /proc; None where it cannot be read."""
    try:
        with open("/proc/stat", "rb") as f:
            running = next(int(ln.split()[1]) for ln in f if ln.startswith(b"procs_running"))
        own = 0
        for tid in os.listdir("/proc/self/task"):
            try:
                with open(f"/proc/self/task/{tid}/stat", "rb") as f:
                    stat = f.read()
            except OSError:  # the thread ended while we listed them
                continue
            own += stat[stat.rindex(b")") + 2:][:1] == b"R"
        return running, own
    except (OSError, StopIteration, ValueError):
        return None


def usable_cores(cores: int, machine_cpus: int, runnable: int, own_runnable: int) -> int:
    """The cores free for this process's kernels: ``cores`` (:func:`process_cores`) less the
    machine's cores that the runnable threads of other processes take
    (``runnable - own_runnable``); at least 1. ``machine_cpus``: the cores those threads share
    (``os.cpu_count()``), so that a busy 64-core host does not take a 2-core container's cores."""
    others = max(0, runnable - own_runnable)
    return max(1, min(cores, machine_cpus - others))


def free_cores(confirm: int = 2, wait_s: float = 0.001) -> int:
    """:func:`usable_cores` now: a core counts as taken only if it is taken in the first look
    and in ``confirm`` more, ``wait_s`` apart (a kernel worker that runs for microseconds
    does not take a core; a process that spins does). About 40 us on a quiet machine, 2 ms
    on a busy one; :func:`process_cores` where /proc cannot be read."""
    cores = process_cores()
    machine = os.cpu_count() or cores
    best = 0
    for look in range(1 + confirm):
        if look:
            time.sleep(wait_s)
        counts = _runnable_threads()
        if counts is None:
            return cores
        # the calling thread is running and is one of ours; a numba worker still spinning
        # after the last parallel loop (GOMP_SPINCOUNT) is ours too
        best = max(best, usable_cores(cores, machine, *counts))
        if best >= cores:
            break
    return best


@contextmanager
def load_aware_threads(*, follow_load: bool):
    """Run the numba kernels called inside so that other processes' load costs them least.

    ``follow_load``: on at most :func:`free_cores` of the calling thread's numba threads (for
    kernels whose threads meet often, SGM's three times a row: a thread that waits for one
    descheduled by another process loses its time slice). Kernels of independent blocks
    keep every thread and share the blocks out as the threads finish them
    (:mod:`stereo.sharing`), so that a thread on a core another process shares does less of
    the work. Where they are as many as this process's cores, each is bound to its own core
    while they run (:func:`stereo.sharing.threads_on_own_cores`). Yields the threads to use:
    the caller lays its work out by the thread count it read before
    (``numba.get_num_threads()``) or by blocks, so the bytes of a result never depend on the
    load.
    """
    import numba

    from .sharing import threads_on_own_cores

    asked = numba.get_num_threads()
    use = min(asked, free_cores()) if follow_load else asked
    if use != asked:
        numba.set_num_threads(use)
    try:
        with threads_on_own_cores(use):
            yield use
    finally:
        if use != asked:
            numba.set_num_threads(asked)


_kernels_running = 0


@contextmanager
def kernel_running():
    """Mark the engine kernel called inside as running (the kernels release the GIL): a Ctrl-C
    reaches Python's handler only when the kernel returns, seconds at large sizes, and a
    watcher (the command line's) may end the process at once while :func:`in_kernel`."""
    global _kernels_running
    _kernels_running += 1
    try:
        yield
    finally:
        _kernels_running -= 1


def in_kernel() -> bool:
    """Whether an engine kernel is running (:func:`kernel_running`)."""
    return _kernels_running > 0
