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
expansion order. A rerun skips the points whose key
(:func:`experiments.harness.parameters.point_key`) has an ``ok`` row, drops a truncated last
line left by a crash (that point runs again) and, unless ``retry_failed=False``, runs the
failed points again (their ``error`` rows are replaced). A row's content does not depend on
the executor or the order of completion, except under ``timing``.
``DIR/sweep.json`` records the config, the point keys in order, the counts, the elapsed time,
the points per minute and the machine.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import platform
import socket
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

from experiments.harness.executors import SerialExecutor
from experiments.harness.plan import Point, PointAPI, plan_points, runner_api
from experiments.harness.pointfile import SweepConfig
from experiments.harness.provenance import package_version
from experiments.harness.sweep_rows import ROWS_FILE, SUMMARY_FILE, RowLog
from experiments.harness.threads import available_cores
from sim.io import write_json

__all__ = ["SweepBusy", "SweepInterrupted", "run_sweep"]

LOCK_FILE = ".sweep.lock"


class SweepBusy(RuntimeError):
    """Another sweep holds the output folder's lock."""


class SweepInterrupted(Exception):
    """Ctrl-C during a sweep; ``summary`` is what sweep.json recorded (the finished rows are
    kept)."""

    def __init__(self, summary: dict):
        super().__init__("interrupted")
        self.summary = summary


# ---------------------------------------------------------------------------------------------
# the point function
# ---------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------
# the sweep file
# ---------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------
# the rows file
# ---------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------
# workers
# ---------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------
# executors: each yields (point, row) as points finish
# ---------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------
# the sweep
# ---------------------------------------------------------------------------------------------

def _machine() -> dict:
    return {"host": socket.gethostname(), "cores": available_cores(),
            "platform": platform.platform(), "python": platform.python_version(),
            "activestereo": package_version(missing=None)}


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
