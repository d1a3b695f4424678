"""Sweeps on a real Dask cluster: `dask scheduler` and `dask worker` started as subprocesses on
loopback with a user's default settings (nanny on), two worker processes, their own numba cache
(cold, as on a fresh machine: every kernel is compiled in the workers) and render cache."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from experiments.cli import main
from experiments.harness import executors, sweep_rows

ROOT = Path(__file__).resolve().parents[1]
DASK = Path(sys.executable).with_name("dask")
GRID = """name: dask-grid
fixed: {scene: table, frames: 7, scale: 0.25}
grid:
  pattern: [snb, gray]
  wt: [1, 3]
"""


def _start_cluster(folder: Path, workers: int, env: dict, cwd=None) -> tuple[str, list]:
    """(scheduler address, [processes]) of a scheduler and ``workers`` nanny-managed worker
    processes of one thread each, all on loopback."""
    folder.mkdir(parents=True, exist_ok=True)
    sched_file = folder / "scheduler.json"
    procs = [subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--scheduler-file", str(sched_file), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=open(folder / "sched.log", "w"),
                              env=env, cwd=cwd)]
    deadline = time.monotonic() + 60
    while not sched_file.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    address = json.loads(sched_file.read_text())["address"]
    procs.append(subprocess.Popen([str(DASK), "worker", address, "--nworkers", str(workers),
                                   "--nthreads", "1", "--no-dashboard"],
                                  stdout=subprocess.DEVNULL,
                                  stderr=open(folder / "workers.log", "w"), env=env, cwd=cwd))
    from distributed import Client

    with Client(address, timeout=30) as client:
        client.wait_for_workers(workers, timeout=120)
    return address, procs


def _stop(procs) -> None:
    for p in reversed(procs):
        p.send_signal(signal.SIGINT)
    for p in reversed(procs):
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    folder = tmp_path_factory.mktemp("dask")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}  # this process's
    env.update(XDG_CACHE_HOME=str(folder / "xdg"), ACTIVESTEREO_CACHE=str(folder / "render"))
    address, procs = _start_cluster(folder, 2, env)
    try:
        yield address
    finally:
        _stop(procs)


def _rows(folder) -> list[dict]:
    return sweep_rows.without_timing(sweep_rows.read_rows(folder))


def test_rows_on_the_cluster_equal_the_local_pool(cluster, tmp_path, capsys):
    config = tmp_path / "grid.yaml"
    config.write_text(GRID)
    assert main(["sweep", str(config), "--out", str(tmp_path / "dask"), "--scheduler", cluster,
                 "--quiet"]) == 0
    assert main(["sweep", str(config), "--out", str(tmp_path / "pool"), "--jobs", "2",
                 "--quiet"]) == 0
    on_cluster = _rows(tmp_path / "dask")
    assert len(on_cluster) == 4 and all(r["status"] == "ok" for r in on_cluster)
    assert on_cluster == _rows(tmp_path / "pool")
    summary = sweep_rows.read_summary(tmp_path / "dask")
    assert summary["executor"]["executor"] == "dask.distributed"
    assert summary["executor"]["workers"] == 2


def test_a_worker_killed_mid_sweep_costs_only_its_points(cluster, tmp_path):
    config = tmp_path / "long.yaml"
    config.write_text(GRID.replace("wt: [1, 3]", "wt: [1, 2, 3, 4]").replace(
        "scale: 0.25", "scale: 0.3"))
    out = tmp_path / "out"
    sweep = subprocess.Popen([sys.executable, "-m", "experiments.cli", "sweep", str(config),
                              "--out", str(out), "--scheduler", cluster, "--quiet"],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    from distributed import Client

    with Client(cluster, timeout=30) as client:
        pids = client.run(os.getpid)
        rows = out / sweep_rows.ROWS_FILE
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and sweep.poll() is None:
            if rows.exists() and rows.read_text().count("\n") >= 2:
                break
            time.sleep(0.1)
        os.kill(next(iter(pids.values())), signal.SIGKILL)  # one worker process, by its PID
        _, err = sweep.communicate(timeout=300)
        client.wait_for_workers(2, timeout=120)  # the nanny restarts it
    assert sweep.returncode in (0, 3), err
    # the rerun completes whatever the killed worker cost: every point exactly once, all ok
    assert main(["sweep", str(config), "--out", str(out), "--scheduler", cluster,
                 "--quiet"]) == 0
    final = sweep_rows.read_rows(out)
    assert len(final) == 8 and all(r["status"] == "ok" for r in final)
    assert len({r["key"] for r in final}) == 8


def test_failed_points_give_their_exit_status_and_count(cluster, tmp_path, capsys):
    config = tmp_path / "fails.yaml"
    config.write_text("fixed: {scene: wall, scale: 0.25, engine: bm, cost: census}\n"
                      "grid: {window: [[5, 5], [9, 9]]}\n")  # 81 bits fit no census code
    status = main(["sweep", str(config), "--out", str(tmp_path / "out"), "--scheduler", cluster,
                   "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 3
    assert err[-1].startswith("activestereo sweep: error: 1 of 2 points failed"), err
    rows = sweep_rows.read_rows(tmp_path / "out")
    assert [r["status"] for r in rows] == ["ok", "error"] and "census" in rows[1]["error"]


def test_an_unreachable_scheduler_is_one_line(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT_S", 1.0)
    config = tmp_path / "grid.yaml"
    config.write_text(GRID)
    status = main(["sweep", str(config), "--out", str(tmp_path / "out"), "--scheduler",
                   "tcp://127.0.0.1:9", "--quiet"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert status == 1 and len(lines) == 1, lines
    assert "cannot connect to a Dask scheduler" in lines[0] and "tcp://127.0.0.1:9" in lines[0]


def test_a_worker_with_other_sources_is_refused(tmp_path, capsys):
    """A worker that imports a copy of the package whose sources differ by one comment."""
    from experiments.harness.provenance import PACKAGES, package_fingerprint

    copy = tmp_path / "other"
    for name in PACKAGES:
        shutil.copytree(ROOT / name, copy / name, ignore=shutil.ignore_patterns("__pycache__"))
    with open(copy / "stereo" / "local.py", "a") as fh:
        fh.write("\n# another version\n")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(PYTHONPATH=str(copy), XDG_CACHE_HOME=str(tmp_path / "xdg"))
    address, procs = _start_cluster(tmp_path / "cluster", 1, env, cwd=copy)
    try:
        config = tmp_path / "grid.yaml"
        config.write_text(GRID)
        status = main(["sweep", str(config), "--out", str(tmp_path / "out"), "--scheduler",
                       address, "--quiet"])
        lines = capsys.readouterr().err.strip().splitlines()
    finally:
        _stop(procs)
    assert status == 1 and len(lines) == 1, lines
    assert package_fingerprint() in lines[0] and "runs activestereo" in lines[0], lines[0]
    assert not (tmp_path / "out" / sweep_rows.ROWS_FILE).exists()
