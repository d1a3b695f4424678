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
#: a signal this close to a normal exit may find the process past its handlers (exit 0)
LATE_SIGNAL_S = 1.5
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
        if status == 0:  # the signal came as the process was ending, its work written (seen
            # once in CI: 3.00 s into a 3 s match); a Ctrl-C lost earlier would leave it
            # running for seconds after the signal
            assert seconds < LATE_SIGNAL_S and "Traceback" not in err, (where, seconds, err)
            continue
        assert status == 130, (where, err[-2000:])
        assert "Traceback" not in err, (where, err[-2000:])
        assert lines and ERROR_LINE.match(lines[-1]), (where, lines[-3:])
        assert seconds < EXIT_WITHIN_S, (where, seconds)
        record = out / "lab.json"
        if record.exists():  # "passed" when the lab had finished as the signal came
            assert json.loads(record.read_text())["status"] in ("interrupted", "passed"), where


def test_a_ctrl_c_inside_a_long_kernel_ends_the_command_at_once(tmp_path):
    """numba cannot stop a kernel and Python runs its handler only when the kernel returns:
    the command line's watcher reads the signal from the wakeup fd and ends the process
    (exit 130, the one line) while an engine kernel runs. The signal is sent 1 s into the
    full-size kernel of an 8-path SGM of 1080 x 1440 (several seconds)."""
    from sim.io import write_calib_txt, write_png

    h, w = 1080, 1440
    ds = tmp_path / "big"
    k = np.array([[1000.0, 0, (w - 1) / 2], [0, 1000.0, (h - 1) / 2], [0, 0, 1]])
    write_calib_txt(ds / "calib.txt", {"cam0": k, "cam1": k, "doffs": 0.0, "baseline": 100.0,
                                       "width": w, "height": h, "ndisp": 128})
    texture = np.random.default_rng(0).integers(0, 256, (h, w + 9), dtype=np.uint8)
    write_png(ds / "im0.png", texture[:, 9:])
    write_png(ds / "im1.png", texture[:, :w])
    script = (
        "import os, signal, sys, threading, time\n"
        "from stereo import numba_policy\n"
        "def poke():\n"
        "    since = None\n"
        "    while True:\n"
        "        time.sleep(0.01)\n"
        "        if not numba_policy.in_kernel():\n"
        "            since = None\n"
        "            continue\n"
        "        since = since or time.time()\n"
        "        if time.time() - since > 1.0:\n"
        "            print(f'SENT {time.time()!r}', file=sys.stderr, flush=True)\n"
        "            os.kill(os.getpid(), signal.SIGINT)\n"
        "            return\n"
        "threading.Thread(target=poke, daemon=True).start()\n"
        "from experiments.cli.main import main\n"
        f"sys.argv = ['activestereo', 'match', {str(ds)!r}, '--engine', 'sgm', '--opt',\n"
        f"            'paths=8', '--pfm', {str(tmp_path / 'd.pfm')!r}]\n"
        "sys.exit(main())\n")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)
    ended = time.time()
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    sent = [float(ln.split()[1]) for ln in lines if ln.startswith("SENT ")]
    assert proc.returncode == 130 and sent, proc.stderr[-2000:]
    assert ended - sent[0] < 1.0, ended - sent[0]  # not the kernel's remaining seconds
    assert ERROR_LINE.match(lines[-1]) and "Traceback" not in proc.stderr, lines[-3:]
    assert not (tmp_path / "d.pfm").exists() and not list(tmp_path.glob("*.tmp"))
