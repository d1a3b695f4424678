"""Suite kind ``sweep``: the speed of ``activestereo sweep`` on local pools of 1 and 2 workers
(``settings.workers``), one thread each.

The suite's points are the sweep (shipped: 16 points of equal cost, one per noise seed, the
13 stop-motion frames of ``table-moving`` with SNB, space-time matched at w_t = 3, scale 0.5),
every point rendered afresh (no render cache unless ``settings.render_cache``). Each pool is
started and warmed (a point of another seed run in every worker) before the clock starts;
each round (``repeats``) runs the sweep once on every pool size, rounds alternating the order.
Reported per pool size: the wall times (ms), points per minute of the median, the time
including the pool's start; their ratio to the first pool size (the reference; the target:
2 workers at least 1.6x faster than 1 on a 2-core machine), whether every run gave the same
rows (timings aside), and the load average before each run (the machine may be shared: a
busy one shows there).
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time

from experiments.harness.benchmarks import (
    Results,
    Setting,
    boolean,
    fmt,
    integer,
    integers,
    number,
    timing,
)
from experiments.harness.pointfile import SweepConfig, SweepConfigError

DEFAULT_REPEATS = 1
SETTINGS = {
    "workers": Setting([1, 2], integers(1), "pool sizes, the first the reference"),
    "threads_per_worker": Setting(1, integer(1), "threads of each worker's kernels"),
    "target_ratio": Setting(1.6, number(0.0), "the least speed-up of 2 workers over 1"),
    "render_cache": Setting(False, boolean, "read and write the render cache (default: "
                            "every point rendered afresh)"),
}
WARM_SEED = 1_000_000  # the warm-up point's seed: none of the timed points has it
TIMING_DEFINITION = ("ms per sweep of every point on a warm pool (started, a point run in "
                     "each worker before the clock starts): median / min over the rounds, "
                     "which alternate the order of the pool sizes")


def _name(workers: int) -> str:
    return f"{workers} worker" + ("" if workers == 1 else "s")


def prepare(config, suite: dict) -> dict:
    """``sweep`` (the point file as a sweep) and ``points`` (its checked plan)."""
    from experiments.harness import plan

    sweep_config = SweepConfig(config.name, config.description, config.fixed, config.grids,
                               config.points, config.source, config.sha256)
    if not any(config.grids) and not config.points:
        raise SweepConfigError(f"{config.source}: a suite of kind sweep needs points: a grid "
                               "(param: [values]) or a list of points, as a sweep file")
    api = plan.runner_api(cache=suite["settings"]["render_cache"])
    return {"sweep": sweep_config, "points": plan.plan_points(sweep_config, api)}


def references(suite) -> list[str]:
    return [_name(suite["settings"]["workers"][0])]


def describe(suite) -> str:
    w = ", ".join(map(str, suite["settings"]["workers"]))
    return f"{len(suite['points'])} points on pools of {w} workers, {suite['repeats']} round(s)"


def _warm(params):
    """Run ``params`` (another seed of a timed point) in a worker, so that its imports, numba
    kernels and Mitsuba's set-up are done, and hold it a moment, so that each worker of a
    fresh pool takes one of these; returns its pid."""
    from experiments.harness.point import run_point

    run_point({**params, "seed": WARM_SEED}, cache=False)
    time.sleep(0.5)
    return os.getpid()


def timed_run(config, points, workers: int, threads: int, api) -> dict:
    """One sweep on a fresh pool of ``workers``: {"seconds" (warm pool), "with_start_s",
    "points_per_minute", "rows"}."""
    from experiments.harness import executors, sweep, sweep_rows

    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        t0 = time.perf_counter()
        executor = executors.PoolExecutor(workers, threads=threads)
        with executor:
            warm = [executor.submit(_warm, points[0].params) for _ in range(workers)]
            pids = {f.result() for f in warm}
            if len(pids) != workers:
                raise RuntimeError(f"the warm-up ran in {len(pids)} of {workers} workers")
            t1 = time.perf_counter()
            summary = sweep.run_sweep(config, tmp, api=api, executor=executor, points=points)
            t2 = time.perf_counter()
        rows = sweep_rows.without_timing(sweep_rows.read_rows(tmp))
    if summary["counts"]["ok"] != len(points):
        raise RuntimeError(f"{summary['counts']['error']} points failed: "
                           f"{summary['errors'][:1]}")
    return {"seconds": t2 - t1, "with_start_s": t2 - t0,
            "points_per_minute": 60.0 * len(points) / (t2 - t1), "rows": rows}


def run(suite, *, cache=True, progress: bool = True, log=print) -> Results:
    """Every pool size's entry; the speed-up of 2 workers over 1 and its target as extras."""
    from experiments.harness import plan

    s = suite["settings"]
    api = plan.runner_api(cache=s["render_cache"] and cache)
    points, config, workers = suite["points"], suite["sweep"], s["workers"]
    runs: dict[int, list[dict]] = {w: [] for w in workers}
    loads = []
    for r in range(suite["repeats"]):
        for w in (workers if r % 2 == 0 else workers[::-1]):
            loads.append(os.getloadavg()[0])
            runs[w].append(timed_run(config, points, w, s["threads_per_worker"], api))
            if progress:
                log(f"[bench] round {r + 1}, {_name(w)}: {runs[w][-1]['seconds']:.1f} s")
    same_rows = all(x["rows"] == runs[workers[0]][0]["rows"] for w in workers for x in runs[w])
    ref = _name(workers[0])
    seconds = {w: [x["seconds"] for x in runs[w]] for w in workers}
    results = []
    for w in workers:
        median = statistics.median(seconds[w])
        entry = {"case": f"{len(points)} points", "engine": _name(w),
                 "params": {"workers": w, "threads_per_worker": s["threads_per_worker"],
                            "points": len(points), "render_cache": s["render_cache"] and cache},
                 "timing": timing(seconds[w], {ref: seconds[workers[0]]}),
                 "points_per_minute": 60.0 * len(points) / median,
                 "with_start_s": [x["with_start_s"] for x in runs[w]],
                 "speedup": statistics.median(seconds[workers[0]]) / median}
        results.append(entry)
    extras = {"points": len(points), "same_rows": same_rows,
              "load_average_before": loads, "target": s["target_ratio"]}
    if 1 in workers and 2 in workers:
        ratio = statistics.median(seconds[1]) / statistics.median(seconds[2])
        extras.update(speedup_2_over_1=ratio, meets_target=ratio >= s["target_ratio"])
        if progress:
            log(f"[bench] 1 worker {60 * len(points) / statistics.median(seconds[1]):.1f} "
                f"points/min, 2 workers {60 * len(points) / statistics.median(seconds[2]):.1f} "
                f"points/min: {ratio:.2f}x (target {s['target_ratio']}x); same rows: "
                f"{same_rows}")
    return Results(results, extras)


def summary(record) -> list[str]:
    """One row per pool size, then the speed-up and whether the rows agree."""
    lines = ["| points | workers | median s | min s | points/min | speed-up |",
             "|---|---:|---:|---:|---:|---:|"]
    for r in record["results"]:
        t = r["timing"]
        lines.append(f"| {r['case']} | {r['params'].get('workers', r['engine'])} | "
                     f"{fmt(t['ms_median'] / 1e3)} | {fmt(t['ms_min'] / 1e3)} | "
                     f"{fmt(r.get('points_per_minute'), '.1f')} | "
                     f"{fmt(r.get('speedup'))} |")
    if record.get("speedup_2_over_1") is not None:
        lines += ["", f"2 workers over 1: {record['speedup_2_over_1']:.2f}x (target "
                      f"{record.get('target')}x: "
                      f"{'met' if record.get('meets_target') else 'NOT met'}); same rows: "
                      f"{record.get('same_rows')}"]
    return lines
