"""Speed of ``activestereo sweep`` with 1 and 2 local workers (one thread each).

Run ``python -m experiments.harness.bench_sweep [--out experiments/benchmarks/sweep.json]``. The same
16-point sweep (``table-moving``, 13 frames, SNB, w_t = 3, scale 0.5, one noise seed per
point, every point rendered afresh: no render cache) runs on a pool of 1 worker, then of 2,
each started and warmed (a point of another seed run in every worker) before the clock
starts; rounds alternate the order. Reported: the median wall time and points per minute of
each, their ratio (the target is at least 1.6 on a 2-core machine), the time including the
pool's start, whether both runs gave the same rows (timings aside), and the load average
before each round (the machine may be shared: a busy one shows there).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

from experiments.harness import executors, pointfile, sweep, sweep_rows
from sim.io import write_json

DEFAULT_OUT = Path("experiments/benchmarks/sweep.json")
TARGET_RATIO = 1.6


def bench_config(points: int, scale: float) -> pointfile.SweepConfig:
    """``points`` points of equal cost, one per noise seed: the 13 stop-motion frames of
    ``table-moving`` with SNB, space-time matched at w_t = 3 (frames 2..12 scored)."""
    return pointfile.parse_sweep({"name": "bench", "fixed": {"scene": "table-moving",
                                                         "pattern": "snb", "wt": 3,
                                                         "frames": 13, "scale": scale},
                              "grid": {"seed": list(range(points))}}, source="bench")


WARM_SEED = 1_000_000  # the warm-up point's seed: none of the timed points has it


def _warm(params):
    """Run ``params`` (another seed of a timed point) in a worker, so that its imports, numba
    kernels and Mitsuba's set-up are done, and hold it a moment, so that each worker of a
    fresh pool takes one of these; returns its pid."""
    from experiments.harness.point import run_point

    run_point({**params, "seed": WARM_SEED}, cache=False)
    time.sleep(0.5)
    return os.getpid()


def timed_run(config, points, workers: int, api) -> dict:
    """One sweep on a fresh pool of ``workers``: {"seconds" (warm pool), "with_start_s",
    "points_per_minute", "rows"}."""
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        t0 = time.perf_counter()
        executor = executors.PoolExecutor(workers, threads=1)
        with executor:
            warm = [executor.submit(_warm, points[0].params) for _ in range(workers)]
            pids = {f.result() for f in warm}
            assert len(pids) == workers, pids
            t1 = time.perf_counter()
            summary = sweep.run_sweep(config, tmp, api=api, executor=executor, points=points)
            t2 = time.perf_counter()
        rows = sweep_rows.without_timing(sweep_rows.read_rows(tmp))
    if summary["counts"]["ok"] != len(points):
        raise RuntimeError(f"{summary['counts']['error']} points failed: "
                           f"{summary['errors'][:1]}")
    return {"seconds": t2 - t1, "with_start_s": t2 - t0,
            "points_per_minute": 60.0 * len(points) / (t2 - t1), "rows": rows}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--points", type=int, default=16)
    parser.add_argument("--scale", type=float, default=0.5)
    parser.add_argument("--rounds", type=int, default=1)
    args = parser.parse_args(argv)
    config = bench_config(args.points, args.scale)
    api = pointfile.runner_api(cache=False)
    points = pointfile.plan_points(config, api)
    runs: dict[int, list[dict]] = {1: [], 2: []}
    loads = []
    for r in range(args.rounds):
        for workers in ((1, 2) if r % 2 == 0 else (2, 1)):
            loads.append(os.getloadavg()[0])
            runs[workers].append(timed_run(config, points, workers, api))
            print(f"round {r + 1}, {workers} worker(s): {runs[workers][-1]['seconds']:.1f} s")
    same_rows = all(run["rows"] == runs[1][0]["rows"] for w in runs for run in runs[w])
    result = {}
    for workers, rs in runs.items():
        seconds = statistics.median(x["seconds"] for x in rs)
        result[f"{workers}_worker"] = {
            "seconds_median": seconds, "seconds": [x["seconds"] for x in rs],
            "with_start_s": [x["with_start_s"] for x in rs],
            "points_per_minute": 60.0 * args.points / seconds}
    ratio = result["1_worker"]["seconds_median"] / result["2_worker"]["seconds_median"]
    report = {
        "sweep": {"points": args.points, "config": config.to_dict(), "render_cache": False,
                  "threads_per_worker": 1},
        "results": result, "speedup_2_over_1": ratio, "target": TARGET_RATIO,
        "meets_target": ratio >= TARGET_RATIO, "same_rows": same_rows,
        "machine": {"cores": executors.available_cores(), "cpu": platform.machine(),
                    "python": platform.python_version(), "load_average_before": loads},
    }
    write_json(args.out, report)
    print(f"1 worker {result['1_worker']['points_per_minute']:.1f} points/min, 2 workers "
          f"{result['2_worker']['points_per_minute']:.1f} points/min: {ratio:.2f}x "
          f"(target {TARGET_RATIO}x); same rows: {same_rows}; {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
