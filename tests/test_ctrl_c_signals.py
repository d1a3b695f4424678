"""A real Ctrl-C (SIGINT to the command's process) at seeded random moments of the commands a
user runs longest: exit status 130 within seconds, one error line that says it was
interrupted and no traceback, and nothing half-written in the output (no temporary file, no
lab record that still says it is running). The in-process tests (tests/test_cli_errors.py)
raise KeyboardInterrupt where the code expects it; these send the signal wherever it lands,
imports included (trimesh's optional imports once swallowed a Ctrl-C there). A signal that
lands after the work, while Python shuts down, ends the process by SIGINT itself (Python has
put the default handler back): the shell's 130 too, with the outputs already whole."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
#: seconds from the signal to the exit: measured 0.05-0.6 s on the 2-core machine; the bound
#: leaves room for a loaded CI runner
EXIT_WITHIN_S = 6.0
MOMENTS = 2  # random moments per command

COMMANDS = {
    "render": ["render", "table", "--pattern", "gray", "--out", "{out}"],
    "match": ["match", "{ds}", "--engine", "sgm", "--pfm", "{out}/d.pfm"],
    "decode": ["decode", "{ds}", "--out", "{out}"],
    "bench": ["bench", "small", "--json", "{out}/b.json"],
    "lab": ["lab", "run", "6", "--size", "test", "--out", "{out}"],
    "reproduce": ["reproduce", "--scale", "0.25", "--out", "{out}"],
}
ERROR_LINE = re.compile(r"^activestereo( [a-z]+)?: error: .*interrupted")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """A decodable 320 x 240 dataset (the Gray code with inverses) to match and decode."""
    ds = tmp_path_factory.mktemp("ctrl-c") / "ds"
    subprocess.run([sys.executable, "-m", "experiments.cli", "render", "table", "--pattern",
                    "gray-complementary", "--scale", "0.5", "--out", str(ds), "--quiet"],
                   cwd=ROOT, check=True, capture_output=True)
    return ds


def _interrupt(argv, delay: float, cwd: Path) -> tuple[int | None, float, str]:
    """(exit status, seconds from SIGINT to exit, stderr) of the command ``argv`` sent SIGINT
    ``delay`` s after it started; (status, -1, stderr) if it ended before."""
    proc = subprocess.Popen([sys.executable, "-m", "experiments.cli", *argv], cwd=cwd,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(delay)
        if proc.poll() is not None:
            return proc.returncode, -1.0, proc.stderr.read()
        t0 = time.perf_counter()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        return proc.returncode, time.perf_counter() - t0, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_real_ctrl_c_at_random_moments(command, dataset, tmp_path):
    rng = np.random.default_rng(zlib.crc32(command.encode()))
    for i, delay in enumerate(rng.uniform(0.1, 3.0, MOMENTS)):
        out = tmp_path / f"out{i}"
        argv = [a.format(out=out, ds=dataset) for a in COMMANDS[command]]
        if "{out}/" in " ".join(COMMANDS[command]):
            out.mkdir()
        status, seconds, err = _interrupt(argv, float(delay), tmp_path)
        if seconds < 0:  # it finished first: a normal run
            assert status == 0, err
            continue
        lines = [ln for ln in err.splitlines() if ln.strip()]
        where = f"{command} interrupted {delay:.2f} s in"
        left = list(out.rglob("*")) if out.exists() else []
        assert not [p for p in left if ".tmp" in p.name], (where, left)
        if status == -signal.SIGINT:  # after its work, while Python shut down (its default
            assert "Traceback" not in err, (where, err[-2000:])  # handler is back): 130 too
            continue
        assert status == 130, (where, err[-2000:])
        assert "Traceback" not in err, (where, err[-2000:])
        assert lines and ERROR_LINE.match(lines[-1]), (where, lines[-3:])
        assert seconds < EXIT_WITHIN_S, (where, seconds)
        record = out / "lab.json"
        if record.exists():  # "passed" when the lab had finished as the signal came
            assert json.loads(record.read_text())["status"] in ("interrupted", "passed"), where
