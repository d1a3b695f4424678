"""experiments.harness.sweep, experiments.paper.analyses and the ``sweep`` / ``plot`` commands.

Most tests use a cheap, pure point function (``fake_*`` below, importable by spawned pool and
Dask workers from this module) whose rows are computed again in the test as the reference;
the last tests run the real :func:`experiments.harness.point.run_point` on tiny points.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from experiments.cli import main
from experiments.harness import (
    executors,
    lineplot,
    parameters,
    plan,
    pointfile,
    sweep,
    sweep_rows,
)
from experiments.paper.analyses import claims as claims_analysis
from experiments.paper.analyses import offbaseline as offbaseline_analysis
from sim.io import json_text

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

# ---------------------------------------------------------------------------------------------
# a fake point function: parameters a (int >= 0), b (str), c (3 numbers), fail, sleep
# ---------------------------------------------------------------------------------------------

FAKE_DEFAULTS = {"a": 0, "b": "x", "c": [0.0, 0.0, 0.0], "fail": False, "sleep": 0.0,
                 "die": False}
INTERRUPT_ENV = "TEST_SWEEP_INTERRUPT_AT"  # a = this value raises KeyboardInterrupt


def fake_check(params):
    unknown = [k for k in params if k not in FAKE_DEFAULTS]
    if unknown:
        raise ValueError(f"unknown parameter '{unknown[0]}'; known: {', '.join(FAKE_DEFAULTS)}")
    p = {**FAKE_DEFAULTS, **params}
    if isinstance(p["a"], bool) or not isinstance(p["a"], int) or p["a"] < 0:
        raise ValueError(f"a: expected an integer >= 0, got {p['a']!r}")
    if not isinstance(p["b"], str):
        raise ValueError(f"b: expected a string, got {p['b']!r}")
    return p


def fake_key(params):
    import hashlib

    return hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:16]


def fake_run(params):
    """A row whose numbers follow from the parameters alone."""
    if params["sleep"]:
        time.sleep(params["sleep"])
    if str(params["a"]) == os.environ.get(INTERRUPT_ENV):
        raise KeyboardInterrupt
    if params["die"]:
        os.kill(os.getpid(), signal.SIGKILL)
    if params["fail"]:
        raise ValueError(f"boom at a={params['a']}\nsecond line")
    a, b = params["a"], params["b"]
    return {"key": fake_key(params), "params": params, "status": "ok",
            "metrics": {"nonocc": {"correct": 1.0 / (1 + a), "rms": 0.5 * a + len(b),
                                   "coverage": (a % 3) / 3.0, "nan": math.nan}},
            "timing": {"render_s": 0.0, "match_s": 0.0, "pid": os.getpid()}}


FAKE = plan.PointAPI(fake_check, fake_key, fake_run, tuple(FAKE_DEFAULTS))


def fake_threads(params):
    """A row with the thread counts this worker's libraries use."""
    import cv2
    import drjit
    import numba

    return {"status": "ok", "metrics": {"threads": {
        "numba": numba.get_num_threads(), "cv2": cv2.getNumThreads(),
        "drjit": drjit.thread_count(), "omp_env": os.environ.get("OMP_NUM_THREADS")}}}


def make_config(text: str, tmp_path: Path, name: str = "s.yaml") -> pointfile.SweepConfig:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return pointfile.load_sweep(path)


def reference_rows(config, api=FAKE):
    """What the rows must be: the point function called here on every planned point."""
    out = []
    for p in plan.plan_points(config, api):
        row = dict(api.run(dict(p.params)))
        row["key"] = p.key
        out.append(json.loads(json_text(row, indent=None)))  # NaN -> null, as stored
    return sweep_rows.without_timing(out)


def keys_in_file(out: Path) -> list[str]:
    return [json.loads(line)["key"] for line in (out / sweep_rows.ROWS_FILE).read_text().splitlines()]


GRID = """
    name: fake
    fixed: {b: yy}
    grid:
      a: [0, 1, 2, 3]
      c: [[0, 0, 0], [0, -0.08, 0]]
"""

# ---------------------------------------------------------------------------------------------
# the sweep file
# ---------------------------------------------------------------------------------------------


def test_expansion_order_is_points_outer_grid_last_key_fastest(tmp_path):
    config = make_config("""
        fixed: {b: f, die: false}
        grid: [{a: [1, 2], c: [[1, 1, 1], [2, 2, 2]]}, {a: [5]}]
        points: [{b: p}, {b: q, sleep: 0.0}]
    """, tmp_path)
    expected = []
    for point in ({"b": "p"}, {"b": "q", "sleep": 0.0}):
        for a in (1, 2):
            for c in ([1, 1, 1], [2, 2, 2]):
                expected.append({"b": point["b"], "die": False, "a": a, "c": c,
                                 **({"sleep": 0.0} if "sleep" in point else {})})
        expected.append({"b": point["b"], "die": False, "a": 5,
                         **({"sleep": 0.0} if "sleep" in point else {})})
    assert plan.expand(config) == expected
    assert config.name == "s"  # the file's stem
    points = plan.plan_points(config, FAKE)
    assert [p.index for p in points] == list(range(len(expected)))
    assert [p.params for p in points] == [fake_check(e) for e in expected]


@pytest.mark.parametrize("text, message", [
    ("grid: {}\n", "empty grid: nothing to run"),
    ("name: x\n", "empty grid: nothing to run"),
    ("grid: {a: []}\n", "grid: a: empty list"),
    ("grid: {a: 3}\n", "grid: a: expected a list of values, got 3; write a: [3]"),
    ("grid: [a, 1]\n", "grid[0]: expected a mapping"),
    ("grids: {a: [1]}\n", "unknown key 'grids'"),
    ("fixed: {a: 1}\ngrid: {a: [1, 2]}\n", "a is set in both fixed and grid"),
    ("grid: {a: [1]}\npoints: [{a: 2}]\n", "a is set in both points[0] and grid"),
    ("points: []\n", "points: empty list"),
    ("grid: {a: [1, {x: 1}]}\n", "grid: a[1]: expected a number"),
    ("grid: {a: [1, 2\n", "invalid YAML"),
    ("grid: {a: [1], a: [2]}\n", "invalid YAML"),
    ("[1, 2]\n", "expected a mapping with keys name"),
    ("", "empty file"),
    ("a: &a0 [1,1,1,1,1,1,1,1,1,1]\n" + "".join(
        f"a{i}: &a{i} [{','.join([f'*a{i - 1}'] * 10)}]\n" for i in range(1, 7)), "alias"),
])
def test_malformed_sweep_files_are_refused_in_one_line(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(pointfile.SweepConfigError) as info:
        pointfile.load_sweep(path)
    text = str(info.value)
    assert message in text and "\n" not in text and str(path) in text


@pytest.mark.parametrize("text, message", [
    ("grid: {q: [1]}\n", "grid: unknown parameter 'q'; known: a, b"),
    ("fixed: {q: 1}\ngrid: {a: [1]}\n", "fixed: unknown parameter 'q'"),
    ("points: [{a: 1}, {zz: 1}]\n", "points[1]: unknown parameter 'zz'"),
    ("grid: {a: [1, x]}\n", "point 2 of 2 (a=x): a: expected an integer >= 0, got 'x'"),
    ("grid: {a: [1, 1]}\n", "point 2 of 2 (a=1) has the same parameters as point 1"),
])
def test_points_are_checked_before_any_work(tmp_path, text, message):
    config = make_config(text, tmp_path)
    with pytest.raises(pointfile.SweepConfigError) as info:
        plan.plan_points(config, FAKE)
    assert message in str(info.value) and "\n" not in str(info.value)


# ---------------------------------------------------------------------------------------------
# running, failures, resuming
# ---------------------------------------------------------------------------------------------


def test_serial_rows_are_the_point_function_rows_in_expansion_order(tmp_path):
    config = make_config(GRID, tmp_path)
    summary = sweep.run_sweep(config, tmp_path / "out", api=FAKE)
    rows = sweep_rows.read_rows(tmp_path / "out")
    assert sweep_rows.without_timing(rows) == reference_rows(config)
    assert summary["counts"] == {"points": 8, "done_before": 0, "retried": 0, "run": 8,
                                 "ok": 8, "error": 0, "pending": 0}
    assert summary["points_per_minute"] > 0
    on_disk = json.loads((tmp_path / "out" / sweep_rows.SUMMARY_FILE).read_text())
    assert on_disk["keys"] == [r["key"] for r in rows] and on_disk["status"] == "finished"
    for line in (tmp_path / "out" / sweep_rows.ROWS_FILE).read_text().splitlines():
        json.loads(line, parse_constant=lambda c: pytest.fail(f"not strict JSON: {c}"))
    # a rerun runs nothing
    again = sweep.run_sweep(config, tmp_path / "out", api=FAKE)
    assert again["counts"]["run"] == 0 and again["counts"]["done_before"] == 8


def test_a_failing_point_is_recorded_and_the_sweep_goes_on(tmp_path):
    config = make_config("""
        grid: {a: [0, 1, 2, 3]}
        points: [{fail: false}, {fail: true, b: zz}, {b: w}]
    """, tmp_path)
    out = tmp_path / "out"
    summary = sweep.run_sweep(config, out, api=FAKE)
    assert summary["counts"]["ok"] == 8 and summary["counts"]["error"] == 4
    rows = sweep_rows.read_rows(out)
    ref = reference_rows(pointfile.SweepConfig("r", "", {}, ({"a": (0, 1, 2, 3)},),
                                           ({"fail": False}, {"b": "w"})), FAKE)
    assert sweep_rows.without_timing([r for r in rows if r["status"] == "ok"]) == ref
    errors = [r for r in rows if r["status"] == "error"]
    assert [r["error"] for r in errors] == [f"ValueError: boom at a={a} second line"
                                            for a in range(4)]
    assert all(r["params"]["fail"] for r in errors)
    # --skip-failed keeps them; the default retries them (and replaces their rows)
    kept = sweep.run_sweep(config, out, api=FAKE, retry_failed=False)
    assert kept["counts"]["run"] == 0
    retried = sweep.run_sweep(config, out, api=FAKE)
    assert retried["counts"]["retried"] == 4 and retried["counts"]["run"] == 4
    keys = keys_in_file(out)
    assert sorted(keys) == sorted(set(keys)) and len(keys) == 12


def test_a_worker_that_dies_costs_only_the_points_in_flight(tmp_path):
    config = make_config("""
        points: [{a: 0}, {a: 1, die: true}, {a: 2}, {a: 3}, {a: 4}, {a: 5}]
    """, tmp_path)
    out = tmp_path / "out"
    sweep.run_sweep(config, out, api=FAKE, executor=executors.PoolExecutor(2, threads=None))
    rows = sweep_rows.read_rows(out)
    died = [r for r in rows if r["status"] == "error"]
    assert len(rows) == 6 and 1 <= len(died) <= 2  # the killed point and the one beside it
    assert all("worker process died" in r["error"] for r in died)
    assert any(r["params"]["die"] for r in died)
    # a rerun retries both; one job at a time, only the killed point fails again
    summary = sweep.run_sweep(config, out, api=FAKE, executor=executors.PoolExecutor(1, None))
    assert summary["counts"]["retried"] == len(died)
    rows = sweep_rows.read_rows(out)
    assert [r["status"] for r in rows] == ["ok", "error", "ok", "ok", "ok", "ok"]
    assert sorted(keys_in_file(out)) == sorted(set(keys_in_file(out)))


def test_truncated_last_line_is_dropped_and_its_point_rerun(tmp_path):
    config = make_config(GRID, tmp_path)
    out = tmp_path / "out"
    sweep.run_sweep(config, out, api=FAKE)
    lines = (out / sweep_rows.ROWS_FILE).read_bytes().splitlines(keepends=True)
    (out / sweep_rows.ROWS_FILE).write_bytes(b"".join(lines[:5]) + lines[5][:17])  # a crash
    assert len(sweep_rows.RowLog(out).load()) == 5
    summary = sweep.run_sweep(config, out, api=FAKE)
    assert summary["counts"]["done_before"] == 5 and summary["counts"]["run"] == 3
    assert sorted(keys_in_file(out)) == sorted(p.key for p in plan.plan_points(config, FAKE))
    assert sweep_rows.without_timing(sweep_rows.read_rows(out)) == reference_rows(config)
    # a damaged line before the last is not guessed at
    text = (out / sweep_rows.ROWS_FILE).read_text().splitlines()
    (out / sweep_rows.ROWS_FILE).write_text("\n".join([text[0], "{oops", *text[1:]]) + "\n")
    with pytest.raises(ValueError, match=r"line 2 is not a row of a sweep"):
        sweep_rows.RowLog(out).load()


def _child_script(out: Path, config: Path, jobs: int) -> str:
    return textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(HERE)!r})
        import test_sweep
        from experiments.harness import executors, pointfile, sweep
        config = pointfile.load_sweep({str(config)!r})
        executor = executors.PoolExecutor({jobs}, None) if {jobs} > 1 else None
        sweep.run_sweep(config, {str(out)!r}, api=test_sweep.FAKE, executor=executor)
    """)


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return not stat.exists() or stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_sweep_killed_halfway_resumes_with_every_point_exactly_once(tmp_path, jobs):
    config_path = tmp_path / "s.yaml"
    config_path.write_text("grid: {a: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]}\nfixed: {sleep: 0.15}\n")
    out = tmp_path / "out"
    child = subprocess.Popen([sys.executable, "-c", _child_script(out, config_path, jobs)],
                             cwd=ROOT, stderr=subprocess.DEVNULL)
    rows_file = out / sweep_rows.ROWS_FILE
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and child.poll() is None:
        if rows_file.exists() and len(rows_file.read_bytes().splitlines()) >= 4:
            break
        time.sleep(0.02)
    child.send_signal(signal.SIGKILL)
    child.wait()
    before = {json.loads(line)["key"]: json.loads(line) for line in
              rows_file.read_text().splitlines()}
    assert 4 <= len(before) < 10
    # the pool's workers die with the sweep
    workers = {row["timing"]["pid"] for row in before.values()} - {child.pid}
    assert (1 <= len(workers) <= jobs) if jobs > 1 else not workers
    deadline = time.monotonic() + 10
    while any(map(_running, workers)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(map(_running, workers))
    config = pointfile.load_sweep(config_path)
    summary = sweep.run_sweep(config, out, api=FAKE)
    assert summary["counts"]["done_before"] == len(before)
    keys = keys_in_file(out)
    assert sorted(keys) == sorted(p.key for p in plan.plan_points(config, FAKE))
    after = {r["key"]: r for r in sweep_rows.read_rows(out)}
    assert all(after[k] == row for k, row in before.items())  # not run again: same timing
    assert sweep_rows.without_timing(sweep_rows.read_rows(out)) == reference_rows(config)


@pytest.mark.parametrize("pool", [False, True])
def test_ctrl_c_keeps_the_finished_rows_and_a_rerun_finishes(tmp_path, monkeypatch, pool):
    config = make_config("grid: {a: [0, 1, 2, 3, 4, 5]}\n", tmp_path)
    out = tmp_path / "out"
    monkeypatch.setenv(INTERRUPT_ENV, "3")
    executor = executors.PoolExecutor(2, threads=None) if pool else None
    with pytest.raises(sweep.SweepInterrupted) as info:
        sweep.run_sweep(config, out, api=FAKE, executor=executor)
    assert info.value.summary["status"] == "interrupted"
    done = keys_in_file(out)
    assert len(done) == info.value.summary["counts"]["run"] and len(done) <= 5
    monkeypatch.delenv(INTERRUPT_ENV)
    summary = sweep.run_sweep(config, out, api=FAKE, executor=executor and
                              executors.PoolExecutor(2, threads=None))
    assert summary["counts"]["done_before"] == len(done)
    assert sorted(keys_in_file(out)) == sorted(set(keys_in_file(out)))
    assert sweep_rows.without_timing(sweep_rows.read_rows(out)) == reference_rows(config)


def test_a_second_sweep_into_the_same_folder_is_refused(tmp_path):
    config = make_config(GRID, tmp_path)
    with sweep._lock(tmp_path / "out"), pytest.raises(sweep.SweepBusy, match="another sweep"):
        sweep.run_sweep(config, tmp_path / "out", api=FAKE)


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as c:
        yield c


def test_dask_rows_equal_the_local_pool_rows(tmp_path, cluster):
    config = make_config(GRID, tmp_path)
    sweep.run_sweep(config, tmp_path / "pool", api=FAKE, executor=executors.PoolExecutor(2))
    summary = sweep.run_sweep(config, tmp_path / "dask", api=FAKE,
                              executor=executors.DaskExecutor(cluster.scheduler_address))
    assert summary["executor"]["workers"] == 2
    pool_rows = sweep_rows.without_timing(sweep_rows.read_rows(tmp_path / "pool"))
    assert sweep_rows.without_timing(sweep_rows.read_rows(tmp_path / "dask")) == pool_rows
    assert pool_rows == reference_rows(config)


def test_each_job_is_limited_to_its_threads(tmp_path, cluster):
    config = make_config("grid: {a: [0, 1, 2, 3]}\n", tmp_path)
    api = plan.PointAPI(fake_check, fake_key, fake_threads)
    sweep.run_sweep(config, tmp_path / "pool", api=api, executor=executors.PoolExecutor(2, 1))
    sweep.run_sweep(config, tmp_path / "dask", api=api,
                    executor=executors.DaskExecutor(cluster.scheduler_address, threads=1))
    for out in ("pool", "dask"):
        for row in sweep_rows.read_rows(tmp_path / out):
            assert row["metrics"]["threads"] == {"numba": 1, "cv2": 1, "drjit": 1,
                                                 "omp_env": "1"}, out


def test_an_unreachable_scheduler_is_one_line_before_any_work(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT_S", 1.0)
    (tmp_path / "s.yaml").write_text("fixed: {scale: 0.1}\ngrid: {wt: [1]}\n")
    code = main(["sweep", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "out"),
                 "--scheduler", "tcp://127.0.0.1:9", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 1 and "\n" not in err, err
    assert err.startswith("activestereo sweep: error: --scheduler tcp://127.0.0.1:9: cannot "
                          "connect to a Dask scheduler")
    assert not (tmp_path / "out" / sweep_rows.ROWS_FILE).exists()


# ---------------------------------------------------------------------------------------------
# the command line: config errors, plot
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("text, needle", [
    ("grid: {stripe: [1, 2]}\n", "grid: unknown parameter 'stripe'; known: scene"),
    ("grid: {}\n", "empty grid: nothing to run"),
    ("grid: {wt: [1, x]}\n",
     "point 2 of 2 (wt=x): wt: expected an integer >= 1 and <= 1000, got 'x'"),
    ("fixed: {scale: fast}\ngrid: {wt: [1]}\n", "scale: expected a number"),
    ("grid: {wt: [1\n", "invalid YAML"),
])
def test_cli_refuses_bad_configs_in_one_line_before_any_work(tmp_path, capsys, monkeypatch,
                                                             text, needle):
    real = plan.runner_api()
    calls = []
    monkeypatch.setattr(plan, "runner_api", lambda cache=True: plan.PointAPI(
        real.check, real.key, calls.append, real.parameters))
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    code = main(["sweep", str(path), "--out", str(tmp_path / "out"), "--jobs", "1"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith(f"activestereo sweep: error: sweep file '{path}'") and needle in err
    assert calls == [] and not (tmp_path / "out").exists()


def test_cli_sweep_and_plot(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(plan, "runner_api", lambda cache=True: FAKE)
    (tmp_path / "s.yaml").write_text(GRID)
    out = tmp_path / "out"
    assert main(["sweep", str(tmp_path / "s.yaml"), "--out", str(out), "--jobs", "2",
                 "--quiet"]) == 0
    line = capsys.readouterr().out
    assert line.startswith("sweep fake: 8 points, 0 done before, 8 run now (8 ok) in ")
    assert "points/min" in line
    # c varies and is not on an axis: refused, naming it
    assert main(["plot", str(out), "--x", "a", "--y", "correct"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == ("activestereo plot: error: parameter c varies and is not on an "
                           "axis; put them on --hue or --facet, or pass --average to average "
                           "over them")
    png = tmp_path / "p.png"
    assert main(["plot", str(out), "--x", "a", "--y", "correct", "--hue", "c[1]",
                 "--out", str(png)]) == 0
    from sim.io import read_png

    image = read_png(png)
    assert image.shape[0] > 100 and image.shape[1] > 100
    assert main(["plot", str(out), "--x", "a", "--y", "nope"]) == 2
    assert "--y nope: no such metric" in capsys.readouterr().err


def test_cli_ctrl_c_and_dry_run(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(plan, "runner_api", lambda cache=True: FAKE)
    (tmp_path / "s.yaml").write_text("grid: {a: [0, 1, 2, 3, 4, 5]}\n")
    out = tmp_path / "out"
    monkeypatch.setenv(INTERRUPT_ENV, "3")
    assert main(["sweep", str(tmp_path / "s.yaml"), "--out", str(out), "--jobs", "1",
                 "--quiet"]) == 130
    err = capsys.readouterr().err
    assert err == (f"activestereo sweep: error: interrupted after 3 of 6 points; their rows "
                   f"are in {out}/rows.jsonl; run the same command again to resume\n")
    assert main(["sweep", str(tmp_path / "s.yaml"), "--out", str(out), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[2] for line in lines[:-1]] == ["done"] * 3 + ["todo"] * 3
    assert lines[-1] == "sweep s: 6 points, 3 done, 3 to run"
    assert main(["sweep", str(tmp_path / "s.yaml"), "--out", str(out), "--jobs", "2",
                 "--scheduler", "tcp://127.0.0.1:9"]) == 2
    assert "pass --jobs or --scheduler, not both" in capsys.readouterr().err


def test_line_series_means_match_a_brute_force_average(tmp_path):
    config = make_config(GRID, tmp_path)
    sweep.run_sweep(config, tmp_path / "out", api=FAKE)
    rows = sweep_rows.read_rows(tmp_path / "out")
    data = lineplot.line_series(rows, "a", "rms", average=True)
    assert data["averaged"] == ["c"]
    for a, mean, n in data["series"][(None, None)]:
        values = [0.5 * a + len("yy")] * 2
        assert n == 2 and mean == pytest.approx(sum(values) / 2)
    by_c = lineplot.line_series(rows, "a", "correct", hue="c[1]")
    assert by_c["hues"] == [-0.08, 0.0]
    assert [m for _, m, _ in by_c["series"][(None, 0.0)]] == [1 / (1 + a) for a in range(4)]
    with pytest.raises(ValueError, match="no such parameter"):
        lineplot.line_series(rows, "q", "rms")
    with pytest.raises(ValueError, match="not a list with a component 5"):
        lineplot.line_series(rows, "a", "rms", hue="c[5]")


# ---------------------------------------------------------------------------------------------
# the analyses
# ---------------------------------------------------------------------------------------------


def _cell(correct, rms=1.0):
    return {"totbad_1_0": 1.0 - correct, "correct": correct, "rms": rms, "coverage": 1.0}


def _claims_rows(group, static, moving):
    """Rows of one claims group: static {(pattern, wt): correct}, moving {(pattern, wt):
    correct}; RMS = 10 x the wrong share."""
    rows = []
    for (pattern, wt), c in static.items():
        rows.append({"status": "ok", "params": {**group, "pattern": pattern, "wt": wt,
                                                "scene": "table"},
                     "metrics": {"nonocc": _cell(c, 10 * (1 - c))}})
    for (pattern, wt), c in moving.items():
        rows.append({"status": "ok", "params": {**group, "pattern": pattern, "wt": wt,
                                                "scene": "table-moving"},
                     "metrics": {"nonocc": _cell(0.9), "moving": _cell(c)}})
    return rows


def test_claims_are_decided_per_group_with_the_reports_thresholds():
    wts = (3, 5, 6, 7)
    paper = {("snb", w): 0.98 for w in wts} | {("random", w): 0.9 for w in wts} | {
        ("gray", 3): 0.3, ("gray", 5): 0.9, ("gray", 6): 0.97, ("gray", 7): 0.97}
    moving = {("snb", 3): 0.9, ("snb", 5): 0.88, ("snb", 6): 0.87, ("snb", 7): 0.85} | {
        (p, w): 0.8 for p in ("random", "gray") for w in wts}
    flipped = dict(paper) | {("gray", 3): 0.6, ("random", 3): 0.99}
    moving2 = dict(moving) | {("random", 5): 0.95}
    rows = (_claims_rows({"stripe_px": 4, "scale": 1.0}, paper, moving)
            + _claims_rows({"stripe_px": 2, "scale": 0.5}, flipped, moving2)
            + [{"status": "error", "params": {}, "error": "x"}])
    analysis = claims_analysis.claims_by_group(rows)
    assert analysis["parameters"] == ["stripe_px", "scale"] and analysis["failed"] == 1
    held = {tuple(g["group"].values()): {c: v["held"] for c, v in g["claims"].items()}
            for g in analysis["groups"]}
    assert held[(4, 1.0)] == dict.fromkeys(claims_analysis.CLAIM_NAMES, True)
    assert held[(2, 0.5)] == {"snb_beats_rand_wt3": False, "gray_fails_wt3": False,
                              "gray_clean_wt6": True, "dynamic_error_grows_with_wt": True,
                              "snb_wins_dynamic": False}
    md = claims_analysis.claims_markdown(analysis)
    assert "| 2 | 0.5 | **no**: SNB 98.0 vs RAND 99.0 %" in md
    # a group without GRAY's static rows leaves the static claims undecided
    partial = claims_analysis.claims_by_group(_claims_rows(
        {"stripe_px": 3, "scale": 1.0}, {k: v for k, v in paper.items() if k[0] != "gray"},
        moving))
    claims = partial["groups"][0]["claims"]
    assert "undecided" in claims["gray_fails_wt3"] and claims["snb_wins_dynamic"]["held"]


def _off_row(dy, roll, band, correct, scene="slanted", pattern="single-shot"):
    single = pattern == "single-shot"
    return {"status": "ok", "params": {"scene": scene, "wall_slant_deg": None,
                                       "pattern": pattern, "engine": "bm" if single else
                                       "spacetime", "wt": 1 if single else 3,
                                       "window": [5, 5] if single else [5, 3],
                                       "band_px": band, "projector_offset": [0.0, dy, 0.0],
                                       "projector_roll_deg": roll},
            "metrics": {"nonocc": _cell(0.5), "sideways": _cell(correct)}}


def test_offbaseline_analysis_finds_the_breaking_conditions(tmp_path):
    rows = [_off_row(0.0, 0.0, 2, 0.98), _off_row(-0.08, 0.0, 2, 0.97),
            _off_row(-0.32, 0.0, 2, 0.89), _off_row(-0.32, 10.0, 2, 0.5),
            _off_row(0.0, 0.0, 4, 0.85), _off_row(-0.16, 0.0, 4, 0.80),
            _off_row(0.0, 0.0, None, 0.99, pattern="snb"),
            _off_row(-0.32, 10.0, None, 0.97, pattern="snb")]
    table = offbaseline_analysis.offbaseline_table(rows)
    by = {(e["params"]["projector_offset"][1], e["params"]["projector_roll_deg"],
           e["params"]["band_px"]): e for e in table["entries"]}
    assert by[(-0.32, 10.0, 2)]["drop"] == pytest.approx(0.48)
    assert by[(-0.16, 0.0, 4)]["reference"] == pytest.approx(0.85)
    assert by[(-0.32, 10.0, None)]["drop"] == pytest.approx(0.02)
    assert all(e["region"] == "sideways" for e in table["entries"])
    # 89 % from 98 % breaks (below 90 %); 80 % from 85 % does not (it failed on the baseline)
    assert [offbaseline_analysis.breaks(e) for e in table["entries"]] == [
        False, False, True, True, False, False, False, False]
    md = offbaseline_analysis.offbaseline_markdown(table)
    assert "## Points that break off the baseline (2)" in md
    assert "| slanted | single-shot (bm 5x5) | 6 | 85.0..98.0 | 50.0 |" in md
    assert ("| slanted | single-shot (bm 5x5) | offset (+0, -32, +0) cm, roll 10 deg, "
            "band_px=2 | 50.0 | 98.0 | 48.0 | 97.0 (snb spacetime w_t=3) |") in md
    fig = offbaseline_analysis.draw_offbaseline(table, tmp_path / "o.png")
    assert fig.stat().st_size > 1000


# ---------------------------------------------------------------------------------------------
# the real point runner, on tiny points
# ---------------------------------------------------------------------------------------------

TINY = """
    name: tiny
    fixed: {scale: 0.1, scene: table}
    grid:
      pattern: [snb, gray]
      wt: [1, 3]
"""


def test_real_points_local_pool_and_dask_give_the_runners_rows(tmp_path, cluster, capsys):
    from experiments.harness.point import run_point

    (tmp_path / "tiny.yaml").write_text(textwrap.dedent(TINY))
    assert main(["sweep", str(tmp_path / "tiny.yaml"), "--out", str(tmp_path / "pool"),
                 "--jobs", "2", "--quiet"]) == 0
    assert main(["sweep", str(tmp_path / "tiny.yaml"), "--out", str(tmp_path / "dask"),
                 "--scheduler", cluster.scheduler_address, "--quiet"]) == 0
    capsys.readouterr()
    pool = sweep_rows.without_timing(sweep_rows.read_rows(tmp_path / "pool"))
    assert sweep_rows.without_timing(sweep_rows.read_rows(tmp_path / "dask")) == pool
    config = pointfile.load_sweep(tmp_path / "tiny.yaml")
    assert pool == reference_rows(config, plan.runner_api())
    assert len(pool) == 4 and all(0.2 < r["metrics"]["nonocc"]["correct"] <= 1 for r in pool)
    assert pool[0]["params"] == json.loads(json.dumps(run_point(pool[0]["params"])["params"]))


def test_pool_executor_nested_with_keeps_one_pool():
    """A caller that opens the pool (the sweep benchmark warms its workers) and run_sweep's own
    ``with`` share one pool, which the outermost ``with`` closes."""

    ex = executors.PoolExecutor(1)
    with ex:
        pool = ex._pool
        with ex:
            assert ex._pool is pool
        assert ex._pool is pool
    assert ex._pool is None


def test_shipped_sweeps_expand_into_valid_points_and_state_their_optics():
    """Every sweep in experiments/sweeps/ expands into points the runner accepts; the sweeps
    whose shipped results were computed with sharp optics say so (their keys are the old
    ones), and the optics sweep renders through thin lenses."""
    from pathlib import Path

    from experiments.harness.plan import expand
    from experiments.harness.pointfile import load_sweep

    folder = Path(__file__).resolve().parent.parent / "experiments" / "sweeps"
    optics = {}
    for path in sorted(folder.glob("*.yaml")):
        points = expand(load_sweep(path))
        assert points, path.name
        checked = [parameters.check_point(p) for p in points]
        optics[path.stem] = {p["optics"] for p in checked}
    assert optics["claims"] == optics["offbaseline"] == optics["materials"] == {"sharp"}
    assert optics["optics"] == {"thin-lens"}
