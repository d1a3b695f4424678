"""``activestereo sweep``: a grid or list of points, each rendered, matched and scored, on a
local process pool or a Dask cluster; rows appended to DIR/rows.jsonl as they finish."""

from __future__ import annotations

from experiments.cli.argument_types import positive_int
from experiments.harness import executors, plan, pointfile, sweep_rows
from experiments.harness.threads import available_cores

HELP = ("run a sweep file (a grid or list of points: render, match, score each) on a local "
        "process pool or a Dask cluster; resumes where it stopped")


def add_arguments(parser):
    from experiments import SWEEPS

    shipped = ", ".join(sorted(p.stem for p in SWEEPS.glob("*.yaml")))
    parser.add_argument("config", metavar="CONFIG",
                        help=f"a sweep file (YAML: name, description, fixed, grid and/or "
                             f"points; docs/sweeps.md) or a shipped sweep: {shipped}")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="output folder: rows.jsonl (one row per point) and sweep.json; "
                             "a rerun into the same folder skips the finished points")
    parser.add_argument("--jobs", type=positive_int, default=None, metavar="N",
                        help="worker processes of the local pool (default: all cores; 1 runs "
                             "the points in this process)")
    parser.add_argument("--threads-per-job", type=positive_int, default=None, metavar="T",
                        help="threads of each point's kernels (numba, OpenCV, drjit; default: "
                             "1 with several jobs or a --scheduler, where each of a worker's "
                             "nthreads runs one point; else all cores)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="run on the dask.distributed cluster whose scheduler is at "
                             "ADDRESS (tcp://host:8786) instead of the local pool; its workers "
                             "need the same version of this package (checked; docs/sweeps.md)")
    parser.add_argument("--skip-failed", action="store_true",
                        help="keep the error rows of points that failed in an earlier run "
                             "(default: a rerun runs them again and replaces their rows)")
    parser.add_argument("--no-cache", action="store_true",
                        help="render every point, without reading or writing the render cache")
    parser.add_argument("--dry-run", action="store_true",
                        help="check the file and list the points (and how many are done), "
                             "without running any")
    parser.add_argument("--quiet", action="store_true", help="no progress bar on stderr")


def shipped_sweep(name: str):
    """The path of the shipped sweep ``name`` (experiments/sweeps/NAME.yaml, installed with
    the package), else ``name`` itself: a sweep file."""
    from experiments import SWEEPS

    if "/" not in name and not name.endswith((".yaml", ".yml")) and \
            (SWEEPS / f"{name}.yaml").is_file():
        return SWEEPS / f"{name}.yaml"
    return name


def _executor(args):

    if args.scheduler is not None:
        return executors.DaskExecutor(args.scheduler, threads=args.threads_per_job or 1)
    jobs = args.jobs or available_cores()
    if jobs == 1:
        return executors.SerialExecutor(threads=args.threads_per_job)
    return executors.PoolExecutor(jobs, threads=args.threads_per_job or 1)


def _points(n: int) -> str:
    return f"{n} point" + ("" if n == 1 else "s")


def _duration(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    return f"{m} min {s:02d} s" if m else f"{seconds:.1f} s"


def _report(summary: dict, out) -> None:
    c = summary["counts"]
    rate = summary.get("points_per_minute")
    failed = f", {c['error']} failed" if c["error"] else ""
    print(f"sweep {summary['name']}: {_points(c['points'])}, {c['done_before']} done before, "
          f"{c['run']} run now ({c['ok']} ok{failed}) in {_duration(summary['elapsed_s'])}"
          + (f", {rate:.1f} points/min" if rate else "")
          + f"; rows: {out}/rows.jsonl")
    for e in summary.get("errors", [])[:5]:
        print(f"  point {e['index'] + 1} ({e['key']}) failed: {e['error']}")
    if c["error"] > 5:
        print(f"  ... {c['error'] - 5} more failures: see {out}/sweep.json and rows.jsonl")


def run(args) -> int:
    from experiments.cli.common import (
        ENVIRONMENT,
        INTERRUPTED,
        PARTLY_FAILED,
        CommandError,
        input_file,
        output_folder,
        reading,
        writing,
    )
    from experiments.harness import sweep

    if args.scheduler is not None and args.jobs is not None:
        raise CommandError("--jobs is for the local pool; pass --jobs or --scheduler, not both")
    path = input_file(shipped_sweep(args.config), "sweep YAML")
    with reading(path):
        config = pointfile.load_sweep(path)
    out = output_folder("--out", args.out)
    api = plan.runner_api(cache=not args.no_cache)
    points = plan.plan_points(config, api)
    with reading(out / sweep_rows.ROWS_FILE, option="--out"):
        done = {r["key"] for r in sweep_rows.RowLog(out).load() if r["status"] == "ok"}
    if args.dry_run:
        for p in points:
            mark = "done" if p.key in done else "todo"
            shown = plan.describe_point(config, p)
            print(f"{p.index + 1:5d} {p.key} {mark}  {shown}")
        n_done = sum(p.key in done for p in points)
        print(f"sweep {config.name}: {_points(len(points))}, {n_done} done, "
              f"{len(points) - n_done} to run")
        return 0
    executor = _executor(args)
    try:
        with writing("--out", out, whole=False):
            summary = sweep.run_sweep(config, out, api=api, executor=executor,
                                      retry_failed=not args.skip_failed,
                                      progress=not args.quiet, points=points)
    except sweep.SweepInterrupted as exc:
        c = exc.summary["counts"]
        raise CommandError(f"interrupted after {c['run']} of {c['points'] - c['done_before']} "
                           f"points; their rows are in {out}/rows.jsonl; run the same command "
                           "again to resume", INTERRUPTED) from None
    except sweep.SweepBusy as exc:
        raise CommandError(str(exc), ENVIRONMENT) from None
    except executors.SchedulerError as exc:
        raise CommandError(str(exc), ENVIRONMENT) from None
    _report(summary, out)
    failed = summary["counts"]["error"]
    if failed:
        raise CommandError(f"{failed} of {summary['counts']['run']} points failed (their error "
                           f"rows are in {out}/rows.jsonl); fix what they say and run the same "
                           "command again: it runs only them", PARTLY_FAILED)
    return 0
