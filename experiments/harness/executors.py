"""Executors of points: in this process, on a local process pool, or on a Dask cluster; each yields
(point, row) as points finish, and a point that raises or a worker that dies is an error row."""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence

from experiments.harness.interrupts import reraise_interrupt
from experiments.harness.plan import Point
from experiments.harness.provenance import package_fingerprint
from experiments.harness.threads import available_cores, limit_threads, prepare_process
from sim.io import json_text

__all__ = ["SchedulerError", "error_row", "execute_point", "SerialExecutor", "PoolExecutor",
           "available_cores",
           "DaskExecutor"]

CONNECT_TIMEOUT_S = 10.0  # how long to try reaching a Dask scheduler


ERROR_CHARS = 400  # an error row keeps this much of the exception's message


class SchedulerError(RuntimeError):
    """The Dask scheduler cannot be reached: one line naming the address."""


def _exit_with_parent(parent: int) -> None:
    """Have the kernel kill this process when its parent dies (Linux), so that a sweep killed
    with ``kill -9`` leaves no idle workers behind."""
    import ctypes
    import signal

    pr_set_pdeathsig = 1
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGKILL))
    if os.getppid() != parent:  # the parent died before the call
        os._exit(1)


def _init_pool_worker(threads: int | None, parent: int | None = None) -> None:
    """A pool worker's start: it dies with its parent; Ctrl-C is the parent's to handle;
    threads limited."""
    import signal

    if parent is not None and sys.platform.startswith("linux"):
        _exit_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if threads is not None:
        prepare_process(threads)  # before numba is imported: it then starts only these
        limit_threads(threads)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or "(no message)"
    if len(text) > ERROR_CHARS:
        text = text[:ERROR_CHARS - 3] + "..."
    return f"{type(exc).__name__}: {text}"


def error_row(point: Point, message: str, seconds: float | None = None) -> dict:
    """The row of a point that failed: its key, parameters, ``status: "error"`` and the
    one-line ``error``."""
    timing = {} if seconds is None else {"wall_s": seconds}
    row = {"key": point.key, "params": point.params, "status": "error", "error": message,
           "timing": timing}
    if point.labels:
        row["labels"] = dict(point.labels)
    return row


def execute_point(run: Callable[[dict], dict], point: Point, threads: int | None = None,
                  fingerprint: str | None = None) -> dict:
    """Run one point (in a worker): the row of ``run(point.params)`` with ``key`` and
    ``params`` set and ``timing.wall_s`` added, or an error row if it raised an Exception
    (KeyboardInterrupt and SystemExit propagate) or if this process runs another version of
    the package than ``fingerprint`` (the client's, :func:`package_fingerprint`)."""
    if fingerprint is not None and package_fingerprint() != fingerprint:
        return error_row(point, f"this worker runs {package_fingerprint()}, the client "
                                f"{fingerprint}; install the same version on every worker")
    if threads is not None:
        limit_threads(threads)
    t0 = time.perf_counter()
    try:
        row = dict(run(dict(point.params)))
    except Exception as exc:
        reraise_interrupt(exc)  # Ctrl-C inside a kernel stops the run, it is no failed point
        return error_row(point, _one_line(exc), time.perf_counter() - t0)
    row["key"] = point.key
    if point.labels:  # the names of its bundles (pointfile)
        row["labels"] = dict(point.labels)
    row.setdefault("params", point.params)
    row.setdefault("status", "ok")
    timing = dict(row.get("timing") or {})
    timing["wall_s"] = time.perf_counter() - t0
    row["timing"] = timing
    try:
        json_text(row, indent=None)
    except (TypeError, ValueError) as exc:
        return error_row(point, f"the point's row is not JSON-able: {_one_line(exc)}",
                         timing["wall_s"])
    return row


class SerialExecutor:
    """Runs the points one after another in this process (``threads``: limit them, or None to
    leave the libraries' defaults)."""

    def __init__(self, threads: int | None = None):
        self.threads = threads

    def describe(self) -> dict:
        """What sweep.json records of this executor."""
        return {"executor": "serial", "jobs": 1, "threads_per_job": self.threads}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def close(self, *, kill: bool = False) -> None:
        """Nothing to release."""

    def map_unordered(self, run, points: Sequence[Point]) -> Iterator[tuple[Point, dict]]:
        """(point, row) of each of ``points``, in order."""
        for p in points:
            yield p, execute_point(run, p, self.threads)


_WORKER_DIED = ("a worker process died while this point ran (killed, out of memory or a "
                "crash); a rerun retries it")


class PoolExecutor:
    """A local ``concurrent.futures.ProcessPoolExecutor`` of ``jobs`` spawned workers, each
    limited to ``threads`` threads. At most ``jobs`` points are in flight, so a worker that dies
    (killed, out of memory) costs an error row for the points it was running, and a fresh pool
    goes on with the rest."""

    def __init__(self, jobs: int, threads: int | None = 1):
        self.jobs, self.threads = int(jobs), threads
        self._pool = None
        self._depth = 0  # nested ``with``: the outermost one opens and closes the pool

    def describe(self) -> dict:
        """What sweep.json records of this executor."""
        return {"executor": "local process pool", "jobs": self.jobs,
                "threads_per_job": self.threads}

    def _new_pool(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        return ProcessPoolExecutor(self.jobs, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_init_pool_worker,
                                   initargs=(self.threads, os.getpid()))

    def __enter__(self):
        if self._pool is None:
            self._pool = self._new_pool()
        self._depth += 1
        return self

    def __exit__(self, exc_type, exc, tb):
        self._depth -= 1
        if self._depth == 0 or exc_type is not None:
            self.close(kill=exc_type is not None)
        return False

    def submit(self, fn, *args):
        """A future of ``fn(*args)`` in one of the workers (inside ``with``)."""
        return self._pool.submit(fn, *args)

    def close(self, *, kill: bool = False) -> None:
        """Shut the pool down; ``kill``: terminate the workers first (after Ctrl-C)."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        if kill:
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                with contextlib.suppress(Exception):
                    proc.terminate()
        pool.shutdown(wait=True, cancel_futures=True)

    def map_unordered(self, run, points: Sequence[Point]) -> Iterator[tuple[Point, dict]]:
        """(point, row) of each of ``points`` as they finish (inside ``with``)."""
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        todo = list(reversed(points))
        running = {}
        while todo or running:
            broken = False
            while todo and len(running) < self.jobs:
                p = todo.pop()
                try:
                    running[self._pool.submit(execute_point, run, p, self.threads)] = p
                except BrokenProcessPool:  # a worker died since the last wait: not p's fault
                    todo.append(p)
                    broken = True
                    break
            finished = []
            if broken:  # collect what finished before the pool broke; the rest died with it
                done = {fut for fut in running if fut.done()}
            else:
                done, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in done:
                p = running.pop(fut)
                try:
                    finished.append((p, fut.result()))
                except BrokenProcessPool:
                    broken = True
                    finished.append((p, error_row(p, _WORKER_DIED)))
                except Exception as exc:  # a row that could not be sent back (pickling)
                    finished.append((p, error_row(p, _one_line(exc))))
            if broken:  # every point in flight ran in the broken pool
                finished += [(p, error_row(p, _WORKER_DIED)) for p in running.values()]
                running.clear()
                self.close(kill=True)
                self._pool = self._new_pool()
            yield from finished


class DaskExecutor:
    """A ``dask.distributed`` cluster at ``address`` (``tcp://host:port``, or a Client): every
    point is submitted as a future and its row collected with ``as_completed``. The workers
    need this package installed; each point's process is limited to ``threads`` threads."""

    def __init__(self, address, threads: int | None = 1, timeout_s: float | None = None):
        self.address, self.threads = address, threads
        self.timeout_s = CONNECT_TIMEOUT_S if timeout_s is None else timeout_s
        self.client = None
        self._own_client = False

    def __enter__(self):
        from distributed import Client

        if self.client is not None:
            return self
        if isinstance(self.address, Client):
            self.client = self.address
            return self
        import re

        if not (isinstance(self.address, str)
                and re.fullmatch(r"[a-z]+://\S+|[^\s/:]+:\d+", self.address.strip())):
            raise ValueError(  # before a Client, whose half-built object complains on exit
                f"--scheduler {self.address}: not a scheduler address; pass tcp://HOST:PORT "
                "(the address dask scheduler prints, e.g. tcp://10.0.0.5:8786)")
        try:
            self.client = Client(self.address, timeout=self.timeout_s, set_as_default=False)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise SchedulerError(
                f"--scheduler {self.address}: cannot connect to a Dask scheduler there "
                f"({_one_line(exc)}); start one (dask scheduler, then dask worker ADDRESS) or "
                "pass its address as tcp://HOST:PORT") from None
        self._own_client = True
        try:
            self.check_workers()
        except BaseException:
            self.close()
            raise
        return self

    def check_workers(self) -> None:
        """SchedulerError (one line naming both) when a worker of the cluster runs another
        version of this package than this process, or cannot import it at all; a worker
        that joins later is checked by every point it runs (an error row)."""
        mine = package_fingerprint()
        try:
            theirs = self.client.run(package_fingerprint)
        except Exception as exc:  # the package is not importable there
            raise SchedulerError(
                f"--scheduler {self.address}: a worker cannot run this package "
                f"({_one_line(exc)}); install {mine} on every worker") from None
        for worker, fingerprint in sorted(theirs.items()):
            if fingerprint != mine:
                raise SchedulerError(
                    f"--scheduler {self.address}: worker {worker} runs {fingerprint}, this "
                    f"client {mine}; install the same version on every worker and restart "
                    "them")

    def __exit__(self, exc_type, exc, tb):
        self.close()
        return False

    def close(self, *, kill: bool = False) -> None:
        """Close the client if this executor opened it (its pending futures are dropped)."""
        if self.client is not None and self._own_client:
            with contextlib.suppress(Exception):
                self.client.close()
        self.client = None

    def describe(self) -> dict:
        """What sweep.json records: the scheduler, its workers and their threads."""
        info = {"executor": "dask.distributed", "threads_per_job": self.threads,
                "scheduler": str(self.client.scheduler.address if self.client else
                                 self.address)}
        with contextlib.suppress(Exception):
            workers = self.client.scheduler_info(n_workers=-1)["workers"]
            info["workers"] = len(workers)
            info["jobs"] = sum(int(w.get("nthreads", 1)) for w in workers.values())
        return info

    def map_unordered(self, run, points: Sequence[Point]) -> Iterator[tuple[Point, dict]]:
        """(point, row) of each of ``points`` as the cluster finishes them (inside ``with``)."""
        from distributed import as_completed

        futures = {}
        for p in points:
            fut = self.client.submit(execute_point, run, p, self.threads,
                                     package_fingerprint(), pure=False,
                                     key=f"activestereo-point-{p.index}-{p.key}-"
                                         f"{os.urandom(4).hex()}")
            futures[fut] = p
        try:
            for fut in as_completed(futures, loop=self.client.loop):
                p = futures[fut]
                try:
                    row = fut.result()
                except Exception as exc:  # KilledWorker, a lost connection, ...
                    row = error_row(p, _one_line(exc))
                yield p, row
                fut.release()
        finally:
            for fut in futures:
                with contextlib.suppress(Exception):
                    fut.cancel()
