"""The wheel carries every file the commands read: built from this checkout, installed into a
fresh virtual environment without the source tree, run from an empty folder. Slow (it installs
the dependencies into the new environment: a few minutes from pip's cache), so not in the
default run; `.ci/run` runs it (`./run.sh test -m slow`)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def _run(argv, **kwargs):
    done = subprocess.run([str(a) for a in argv], capture_output=True, text=True, **kwargs)
    assert done.returncode == 0, (argv, done.stdout[-2000:], done.stderr[-4000:])
    return done


def _source_copy(dest: Path) -> Path:
    """The checkout's files (what git tracks, else the tree without build outputs) copied to
    ``dest``: a wheel built in place would pick up a stale build/ folder."""
    import shutil

    listed = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-co", "--exclude-standard"],
                            capture_output=True, text=True)
    if listed.returncode == 0 and listed.stdout.strip():
        for name in listed.stdout.splitlines():
            src = ROOT / name
            if src.is_file():
                (dest / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, dest / name)
    else:
        shutil.copytree(ROOT, dest, ignore=shutil.ignore_patterns(
            ".venv", "build", "results", "*.egg-info", "__pycache__", ".git"))
    return dest


def test_an_installed_wheel_runs_bench_small_and_reproduce(tmp_path):
    dist = tmp_path / "dist"
    source = _source_copy(tmp_path / "source")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", dist, source],
         timeout=600)
    wheel = next(dist.glob("activestereo-*.whl"))
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", venv], timeout=120)
    _run([venv / "bin" / "python", "-m", "pip", "install", "-q", wheel], timeout=1800)
    work = tmp_path / "empty"  # no source tree here or above: only the installed package
    work.mkdir()
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "NUMBA_CACHE_DIR", "VIRTUAL_ENV")}
    env["ACTIVESTEREO_CACHE"] = str(tmp_path / "render-cache")
    where = _run([venv / "bin" / "python", "-c", "import experiments, sim; "
                  "print(experiments.__file__, sim.__file__)"], cwd=work, env=env, timeout=120)
    assert str(ROOT) not in where.stdout and "site-packages" in where.stdout, where.stdout
    tool = venv / "bin" / "activestereo"
    listed = _run([tool, "bench", "--list"], cwd=work, env=env, timeout=300)
    assert "small" in listed.stdout and "full" in listed.stdout
    _run([tool, "bench", "small", "--json", "small.json", "--quiet"], cwd=work, env=env,
         timeout=1800)
    record = json.loads((work / "small.json").read_text())
    assert len(record["results"]) == 48
    _run([tool, "reproduce", "--scale", "0.25", "--out", "paper"], cwd=work, env=env,
         timeout=1800)
    for name in ("table1.md", "claims.md", "report.html", "sharp/table1.md"):
        assert (work / "paper" / name).is_file(), name
