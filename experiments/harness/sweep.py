"""Parameter sweeps: a YAML grid or list of points, each rendered, matched and scored by
:func:`experiments.harness.point.run_point`, on a local process pool or a Dask cluster.

A sweep file::

    name: claims                    # optional, default: the file's stem
    description: ...                # optional
    fixed: {scale: 0.5, seed: 0}    # optional: the same in every point
    grid: {wt: [3, 6], pattern: [snb, gray]}   # cartesian product, last key fastest
    points: [{scene: table}, {scene: table-moving, frames: 13}]  # explicit points

``grid`` may also be a list of such mappings: their products one after another (a union of
grids, e.g. a large grid of one engine and a small one of another). With both ``grid`` and
``points``, every listed point is crossed with the whole grid (points outer, grid inner); a
parameter may be set in ``fixed`` and overridden by a point, but not set in both a grid and
``fixed`` or a point. Every point is checked (:func:`experiments.harness.point.check_point`) before
any work.

The rows go to ``DIR/rows.jsonl``, one strict-JSON object per line, appended, flushed and
fsynced as each point finishes (in completion order); :func:`read_rows` returns them in the
expansion order. A rerun skips the points whose key (:func:`experiments.harness.point.point_key`) has
an ``ok`` row, drops a truncated last line left by a crash (that point runs again) and, unless
``retry_failed=False``, runs the failed points again (their ``error`` rows are replaced). A row's
content does not depend on the executor or the order of completion, except under ``timing``.
``DIR/sweep.json`` records the config, the point keys in order, the counts, the elapsed time,
the points per minute and the machine.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import itertools
import json
import math
import os
import platform
import socket
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path

from sim.io import atomic_write_bytes, json_text, write_json

__all__ = ["ROWS_FILE", "SUMMARY_FILE", "SweepConfigError", "SweepBusy", "SchedulerError",
           "SweepInterrupted", "SweepConfig", "Point", "PointAPI", "runner_api", "parse_sweep",
           "load_sweep", "expand", "plan_points", "describe_point", "RowLog", "read_rows",
           "read_summary", "without_timing", "error_row", "execute_point", "SerialExecutor",
           "PoolExecutor", "DaskExecutor", "limit_threads", "run_sweep", "available_cores"]

ROWS_FILE = "rows.jsonl"
SUMMARY_FILE = "sweep.json"
LOCK_FILE = ".sweep.lock"
TOP_KEYS = ("name", "description", "fixed", "grid", "points")
#: a larger sweep is refused before its points are built (split it into several files)
MAX_POINTS = 100_000
CONNECT_TIMEOUT_S = 10.0  # how long to try reaching a Dask scheduler
ERROR_CHARS = 400  # an error row keeps this much of the exception's message


class SweepConfigError(ValueError):
    """A sweep file that cannot run: one line naming the file, the place and what to write."""


class SweepBusy(RuntimeError):
    """Another sweep holds the output folder's lock."""


class SchedulerError(RuntimeError):
    """The Dask scheduler cannot be reached: one line naming the address."""


class SweepInterrupted(Exception):
    """Ctrl-C during a sweep; ``summary`` is what sweep.json recorded (the finished rows are
    kept)."""

    def __init__(self, summary: dict):
        super().__init__("interrupted")
        self.summary = summary


# ---------------------------------------------------------------------------------------------
# the point function
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class PointAPI:
    """What a sweep calls: ``check(params) -> filled-in params`` (ValueError, one line),
    ``key(filled) -> str``, ``run(filled) -> row`` (picklable: it runs in workers) and,
    optionally, the known ``parameters`` (names)."""

    check: Callable[[dict], dict]
    key: Callable[[dict], str]
    run: Callable[[dict], dict]
    parameters: Sequence[str] | None = None  # the known parameter names, if the API has them


def runner_api(*, cache: bool = True) -> PointAPI:
    """The project's point runner (:mod:`experiments.harness.point`); ``cache``: use the render
    cache."""
    import functools

    from experiments.harness.point import PARAMETERS, check_point, point_key, run_point

    run = run_point if cache else functools.partial(run_point, cache=False)
    return PointAPI(check_point, point_key, run, tuple(PARAMETERS))


# ---------------------------------------------------------------------------------------------
# the sweep file
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A parsed sweep file: ``grids`` are the grids (each maps a parameter to its values, in
    order; their products are taken one after another), ``points`` the explicit points (each a
    mapping), ``source`` names the file in messages."""

    name: str
    description: str
    fixed: dict
    grids: tuple
    points: tuple
    source: str = "sweep"
    sha256: str = ""

    def to_dict(self) -> dict:
        """Plain, JSON-able form (what sweep.json records)."""
        grids = [{k: list(v) for k, v in g.items()} for g in self.grids]
        return {"name": self.name, "description": self.description, "fixed": self.fixed,
                "grid": grids[0] if len(grids) == 1 else grids,
                "points": [dict(p) for p in self.points], "source": self.source,
                "sha256": self.sha256}


def _short(value, limit: int = 60) -> str:
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _plain(value, where: str, source: str):
    """``value`` with tuples as lists; SweepConfigError for what a parameter cannot be (a
    mapping, a date, None inside a list)."""
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{where}[{i}]", source) for i, v in enumerate(value)]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise SweepConfigError(f"{source}: {where}: expected a number, a string, true/false or a "
                           f"list of numbers, got {_short(value)}")


def _param_mapping(value, where: str, source: str) -> dict:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise SweepConfigError(f"{source}: {where}: expected a mapping of parameter: value, "
                               f"got {_short(value)}")
    out = {}
    for k, v in value.items():
        if not isinstance(k, str):
            raise SweepConfigError(f"{source}: {where}: parameter names are strings, got "
                                   f"{_short(k)}")
        out[k] = _plain(v, f"{where}: {k}", source)
    return out


def parse_sweep(data, source: str = "sweep", sha256: str = "",
                default_name: str = "sweep") -> SweepConfig:
    """The sweep described by the mapping ``data`` (a parsed YAML document); SweepConfigError
    (one line naming ``source``) for a malformed one: unknown top-level keys, a grid value that
    is not a non-empty list, a parameter set twice, nothing to run. Parameter names and values
    are checked by :func:`plan_points`."""
    if not isinstance(data, Mapping):
        raise SweepConfigError(f"{source}: expected a mapping with keys {', '.join(TOP_KEYS)}, "
                               f"got {_short(data)}")
    unknown = [k for k in data if k not in TOP_KEYS]
    if unknown:
        raise SweepConfigError(f"{source}: unknown key {_short(unknown[0])}; a sweep file has "
                               f"{', '.join(TOP_KEYS)}")
    name = data.get("name", default_name)
    description = data.get("description", "")
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str):
            raise SweepConfigError(f"{source}: {key}: expected a string, got {_short(value)}")
    fixed = _param_mapping(data.get("fixed"), "fixed", source)
    grid_raw = data.get("grid")
    if isinstance(grid_raw, list):
        if not grid_raw:
            raise SweepConfigError(f"{source}: empty grid: an empty list of grids; give at "
                                   "least one grid (param: [values])")
        grids = [_grid(g, f"grid[{i}]", fixed, source) for i, g in enumerate(grid_raw)]
    elif grid_raw is None:
        grids = []
    else:
        grids = [_grid(grid_raw, "grid", fixed, source)]
    grids = [g for g in grids if g] or ([{}] if grids else [])
    grid_keys = {k for g in grids for k in g}
    points_raw = data.get("points")
    if points_raw is not None and not isinstance(points_raw, list):
        raise SweepConfigError(f"{source}: points: expected a list of mappings, got "
                               f"{_short(points_raw)}")
    points = []
    for i, p in enumerate(points_raw or ()):
        point = _param_mapping(p, f"points[{i}]", source)
        both = [k for k in point if k in grid_keys]
        if both:
            raise SweepConfigError(f"{source}: {both[0]} is set in both points[{i}] and grid; "
                                   "set it in one")
        points.append(point)
    if points_raw is not None and not points:
        raise SweepConfigError(f"{source}: points: empty list; give at least one point or "
                               "leave points out")
    if not grid_keys and not points:
        raise SweepConfigError(f"{source}: empty grid: nothing to run; give a grid "
                               "(param: [values]) or a list of points")
    n = (sum(math.prod(len(v) for v in g.values()) for g in grids) or 1) * max(1, len(points))
    if n > MAX_POINTS:
        raise SweepConfigError(f"{source}: {n} points, more than {MAX_POINTS}; split the grid "
                               "into several sweeps")
    return SweepConfig(name, description, fixed, tuple(grids), tuple(points), source, sha256)


def _grid(value, where: str, fixed: Mapping, source: str) -> dict:
    """One grid {param: (values...)}; SweepConfigError for what is not a mapping of non-empty
    lists, or a parameter also in ``fixed``."""
    if not isinstance(value, Mapping):
        raise SweepConfigError(f"{source}: {where}: expected a mapping of parameter: [values], "
                               f"got {_short(value)}")
    grid = {}
    for k, values in value.items():
        if not isinstance(k, str):
            raise SweepConfigError(f"{source}: {where}: parameter names are strings, got "
                                   f"{_short(k)}")
        if not isinstance(values, list):
            raise SweepConfigError(f"{source}: {where}: {k}: expected a list of values, got "
                                   f"{_short(values)}; write {k}: [{_short(values, 20)}] or "
                                   "move it to fixed")
        if not values:
            raise SweepConfigError(f"{source}: {where}: {k}: empty list; give at least one "
                                   "value")
        if k in fixed:
            raise SweepConfigError(f"{source}: {k} is set in both fixed and {where}; set it in "
                                   "one")
        grid[k] = tuple(_plain(v, f"{where}: {k}[{i}]", source) for i, v in enumerate(values))
    return grid


def load_sweep(path: str | os.PathLike) -> SweepConfig:
    """Read and parse a sweep YAML file (:func:`scenes.spec.parse_yaml`: no alias bombs or
    duplicate keys); SweepConfigError (one line) if it is malformed."""
    from scenes.spec import parse_yaml

    p = Path(path)
    source = f"sweep file {str(p)!r}"
    raw = p.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise SweepConfigError(f"{source}: not UTF-8 text; pass a YAML sweep file") from None
    try:
        data = parse_yaml(text, source)
    except ValueError as exc:
        raise SweepConfigError(str(exc)) from None
    if data is None:
        raise SweepConfigError(f"{source}: empty file; write a grid (param: [values]) or a "
                               "list of points")
    return parse_sweep(data, source, hashlib.sha256(raw).hexdigest(), default_name=p.stem)


def expand(config: SweepConfig) -> list[dict]:
    """The points of ``config`` as raw parameter mappings (``fixed``, then a listed point, then
    one grid combination), in the expansion order: listed points outer, then the grids one
    after another, each with its last key fastest."""
    combos = []
    for grid in config.grids or ({},):
        names = list(grid)
        combos += [dict(zip(names, values, strict=True))
                   for values in itertools.product(*grid.values())]
    out = []
    for point in config.points or ({},):
        for combo in combos:
            out.append({**config.fixed, **point, **combo})
    return out


def _varying(config: SweepConfig, raw: Mapping) -> str:
    """"pattern=gray, wt=3": the values of ``raw`` that its grids and listed points set."""
    keys = list(dict.fromkeys([*(k for p in config.points for k in p),
                               *(k for g in config.grids for k in g)]))
    shown = [f"{k}={raw[k] if isinstance(raw[k], str) else json_text(raw[k], indent=None)}"
             for k in keys if k in raw]
    return ", ".join(shown)


def describe_point(config: SweepConfig, point: Point) -> str:
    """"pattern=gray, wt=3": the filled-in values of the parameters that ``config``'s grid and
    listed points set."""
    return _varying(config, point.params)


@dataclasses.dataclass(frozen=True)
class Point:
    """One point of a sweep: its place in the expansion order, its key and its filled-in
    parameters (every default present)."""

    index: int
    key: str
    params: dict


def plan_points(config: SweepConfig, api: PointAPI) -> list[Point]:
    """Every point of ``config`` checked and filled in, in the expansion order, before any
    work. SweepConfigError (one line naming the file, the place and the runner's message) for
    an unknown parameter (naming fixed, the grid or the listed point), a point the runner
    refuses (naming its number and grid values) and two points with the same parameters."""
    src = config.source

    def check(params: dict, where: str) -> dict:
        try:
            return api.check(dict(params))
        except (ValueError, TypeError) as exc:
            raise SweepConfigError(f"{src}: {where}: {' '.join(str(exc).split())}") from None

    if api.parameters is not None:  # unknown names first: the message names the section
        known = list(api.parameters)
        sections = [("fixed", config.fixed)]
        sections += [("grid" if len(config.grids) == 1 else f"grid[{n}]", g)
                     for n, g in enumerate(config.grids)]
        sections += [(f"points[{i}]", p) for i, p in enumerate(config.points)]
        for where, mapping in sections:
            for k in mapping:
                if k not in api.parameters:
                    raise SweepConfigError(f"{src}: {where}: unknown parameter {k!r}; known: "
                                           f"{', '.join(known)}")
    raws = expand(config)
    points, seen = [], {}
    for i, raw in enumerate(raws):
        where = f"point {i + 1} of {len(raws)}" + (f" ({_varying(config, raw)})"
                                                    if _varying(config, raw) else "")
        filled = check(raw, where)
        key = api.key(filled)
        if key in seen:
            raise SweepConfigError(f"{src}: {where} has the same parameters as point "
                                   f"{seen[key] + 1}; remove the repeated value")
        seen[key] = i
        points.append(Point(i, key, filled))
    return points


# ---------------------------------------------------------------------------------------------
# the rows file
# ---------------------------------------------------------------------------------------------

def _row_line(row: Mapping) -> bytes:
    return (json_text(row, indent=None) + "\n").encode("utf-8")


class RowLog:
    """``DIR/rows.jsonl``: rows appended one line each, flushed and fsynced."""

    def __init__(self, folder: str | os.PathLike):
        self.path = Path(folder) / ROWS_FILE

    def load(self, *, repair: bool = False) -> list[dict]:
        """The rows in file order. A last line without its newline or not valid JSON (a crash
        while writing it) is left out, and with ``repair`` cut from the file; ValueError (one
        line) for a bad line before the last."""
        try:
            data = self.path.read_bytes()
        except FileNotFoundError:
            return []
        lines = data.split(b"\n")
        tail = lines.pop()  # b"" when the file ends with a newline
        rows, good_bytes = [], 0
        for n, line in enumerate(lines, start=1):
            row = _parse_row(line)
            if row is None:
                if n == len(lines) and not tail:  # a damaged last line
                    break
                raise ValueError(f"{self.path} line {n} is not a row of a sweep (a JSON "
                                 "object with key and status); remove that line or pass "
                                 "another folder")
            rows.append(row)
            good_bytes += len(line) + 1
        if repair and good_bytes < len(data):
            with open(self.path, "r+b") as fh:
                fh.truncate(good_bytes)
                fh.flush()
                os.fsync(fh.fileno())
        return rows

    def append(self, row: Mapping) -> None:
        """Append ``row`` as one line, then flush and fsync."""
        line = _row_line(row)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        try:
            view = memoryview(line)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)

    def rewrite(self, rows: Sequence[Mapping]) -> None:
        """Replace the file by ``rows`` atomically."""
        atomic_write_bytes(self.path, b"".join(_row_line(r) for r in rows))


def _parse_row(line: bytes) -> dict | None:
    try:
        row = json.loads(line)
    except ValueError:
        return None
    if not isinstance(row, dict) or not isinstance(row.get("key"), str) or "status" not in row:
        return None
    params = row.get("params")
    if isinstance(params, dict) and "scene" in params and "engine" in params:
        from experiments.harness.point import LATER_PARAMETERS  # a point of before some of them

        for name, before in LATER_PARAMETERS.items():
            params.setdefault(name, before)
    return row


def read_summary(folder: str | os.PathLike) -> dict:
    """``DIR/sweep.json`` as a dict; FileNotFoundError if the folder holds no sweep,
    ValueError (one line) if the file is damaged."""
    path = Path(folder) / SUMMARY_FILE
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"{folder}: no {SUMMARY_FILE}, so not a sweep folder; pass the "
                                "--out folder of activestereo sweep") from None
    except (ValueError, UnicodeDecodeError):
        raise ValueError(f"{path} is not valid JSON; run the sweep again to rewrite it") from None
    if not isinstance(summary, dict) or not isinstance(summary.get("keys"), list):
        raise ValueError(f"{path} has no list of point keys; run the sweep again to rewrite it")
    return summary


def read_rows(folder: str | os.PathLike, *, keys: Sequence[str] | None = None,
              include_others: bool = False) -> list[dict]:
    """The rows of a sweep folder, one per point (the last row of a key wins), sorted by the
    expansion order (``keys``, default: sweep.json's); rows of keys not in that order (an
    earlier config's) are left out, or with ``include_others`` appended in file order."""
    if keys is None:
        keys = read_summary(folder)["keys"]
    by_key = {}
    for row in RowLog(folder).load():
        by_key[row["key"]] = row
    rank = {k: i for i, k in enumerate(keys)}
    rows = sorted((r for k, r in by_key.items() if k in rank), key=lambda r: rank[r["key"]])
    if include_others:
        rows += [r for k, r in by_key.items() if k not in rank]
    return rows


def without_timing(rows: Sequence[Mapping]) -> list[dict]:
    """``rows`` without their ``timing`` (what may differ between two runs of a sweep)."""
    return [{k: v for k, v in r.items() if k != "timing"} for r in rows]


# ---------------------------------------------------------------------------------------------
# workers
# ---------------------------------------------------------------------------------------------

_threads_applied: int | None = None
THREAD_ENV = ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "OPENCV_FOR_THREADS_NUM")


def available_cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def limit_threads(n: int) -> None:
    """Run this process's numba kernels, OpenCV, drjit (Mitsuba's LLVM backend) and BLAS on
    ``n`` threads: environment variables for the libraries not yet loaded, their calls for
    the others (numba's count is per calling thread, so it is set on every call)."""
    global _threads_applied
    import numba

    if _threads_applied != n:
        for var in THREAD_ENV:
            os.environ[var] = str(n)
        import cv2
        import drjit

        cv2.setNumThreads(n)
        drjit.set_thread_count(n)
        _threads_applied = n
    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))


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
        for var in THREAD_ENV:  # before numba is imported: it then starts only these threads
            os.environ[var] = str(threads)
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
    return {"key": point.key, "params": point.params, "status": "error", "error": message,
            "timing": timing}


def execute_point(run: Callable[[dict], dict], point: Point, threads: int | None = None) -> dict:
    """Run one point (in a worker): the row of ``run(point.params)`` with ``key`` and
    ``params`` set and ``timing.wall_s`` added, or an error row if it raised an Exception
    (KeyboardInterrupt and SystemExit propagate)."""
    if threads is not None:
        limit_threads(threads)
    t0 = time.perf_counter()
    try:
        row = dict(run(dict(point.params)))
    except Exception as exc:
        return error_row(point, _one_line(exc), time.perf_counter() - t0)
    row["key"] = point.key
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


# ---------------------------------------------------------------------------------------------
# executors: each yields (point, row) as points finish
# ---------------------------------------------------------------------------------------------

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
        try:
            self.client = Client(self.address, timeout=self.timeout_s, set_as_default=False)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise SchedulerError(
                f"--scheduler {self.address}: cannot connect to a Dask scheduler there "
                f"({_one_line(exc)}); start one (dask scheduler, then dask worker ADDRESS) or "
                "pass its address as tcp://HOST:PORT") from None
        self._own_client = True
        return self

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
            fut = self.client.submit(execute_point, run, p, self.threads, pure=False,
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


# ---------------------------------------------------------------------------------------------
# the sweep
# ---------------------------------------------------------------------------------------------

def _machine() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    try:
        pkg = version("activestereo")
    except PackageNotFoundError:
        pkg = None
    return {"host": socket.gethostname(), "cores": available_cores(),
            "platform": platform.platform(), "python": platform.python_version(),
            "activestereo": pkg}


@contextlib.contextmanager
def _lock(folder: Path) -> Iterator[None]:
    folder.mkdir(parents=True, exist_ok=True)
    fd = os.open(folder / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SweepBusy(f"{folder}: another sweep is writing rows to this folder; wait for "
                            "it to finish or pass another --out") from None
        yield
    finally:
        os.close(fd)


def _progress(total: int, initial: int, enabled: bool, name: str):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, disable=not enabled, file=sys.stderr,
                unit="pt", desc=name, dynamic_ncols=True, mininterval=1.0)


def run_sweep(config: SweepConfig, out: str | os.PathLike, *, api: PointAPI | None = None,
              executor=None, retry_failed: bool = True, progress: bool = False,
              points: Sequence[Point] | None = None) -> dict:
    """Run every point of ``config`` not already in ``out``'s rows and return the summary
    written to ``out/sweep.json`` (counts, elapsed_s, points_per_minute over the points run
    now, machine, executor, the point keys in order). ``points``: the already checked plan
    (default: :func:`plan_points`); ``executor``: default serial in this process. Ctrl-C
    raises SweepInterrupted after the finished rows are safe and sweep.json is written."""
    api = api or runner_api()
    points = list(points) if points is not None else plan_points(config, api)
    out = Path(out)
    executor = executor or SerialExecutor()
    log = RowLog(out)
    with executor, _lock(out):  # a scheduler that cannot be reached stops here
        rows = log.load(repair=True)
        latest = {r["key"]: r for r in rows}
        keys = {p.key for p in points}
        failed_before = {k for k, r in latest.items() if k in keys and r["status"] != "ok"}
        if retry_failed and failed_before:
            log.rewrite([r for r in rows if r["key"] not in failed_before])
        done = {k for k, r in latest.items()
                if k in keys and (r["status"] == "ok" or not retry_failed)}
        todo = [p for p in points if p.key not in done]
        summary = {"name": config.name, "description": config.description,
                   "config": config.to_dict(), "keys": [p.key for p in points],
                   "machine": _machine(), "executor": executor.describe(), "rows": ROWS_FILE,
                   "status": "running", "retry_failed": retry_failed,
                   "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        counts = {"points": len(points), "done_before": len(points) - len(todo),
                  "retried": len(failed_before) if retry_failed else 0,
                  "run": 0, "ok": 0, "error": 0}
        summary["counts"] = counts
        write_json(out / SUMMARY_FILE, summary)
        t0 = time.perf_counter()
        errors = []

        def finish(status: str) -> dict:
            elapsed = time.perf_counter() - t0
            counts["pending"] = counts["points"] - counts["done_before"] - counts["run"]
            summary.update(status=status, elapsed_s=elapsed,
                           points_per_minute=(60.0 * counts["run"] / elapsed
                                              if elapsed > 0 and counts["run"] else None),
                           errors=errors[:20])
            write_json(out / SUMMARY_FILE, summary)
            return summary

        bar = _progress(len(points), len(points) - len(todo), progress, config.name)
        try:
            for point, row in executor.map_unordered(api.run, todo):
                log.append(row)
                counts["run"] += 1
                if row.get("status") == "ok":
                    counts["ok"] += 1
                else:
                    counts["error"] += 1
                    errors.append({"index": point.index, "key": point.key,
                                   "error": row.get("error")})
                    bar.set_postfix(failed=counts["error"])
                bar.update(1)
        except KeyboardInterrupt:
            bar.close()
            executor.close(kill=True)
            raise SweepInterrupted(finish("interrupted")) from None
        bar.close()
        return finish("finished")
