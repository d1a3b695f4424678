"""Running a lab headless: its teacher script in a separate Python (matplotlib's Agg backend, the
size and output folder in the environment), what it printed, and the record of the checks it
passed (lab.json)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["LabRun", "lab_environment", "lab_process_args", "mark_interrupted", "run_lab"]

#: how a lab script is started: as __main__ through runpy, so that neither the script's own
#: folder (its sibling modules would shadow top-level names) nor the current one is on
#: sys.path
_RUNNER = ("import runpy, sys; sys.path = [p for p in sys.path if p]; sys.argv = sys.argv[1:]; "
           "runpy.run_path(sys.argv[0], run_name='__main__')")


def lab_process_args(script: str | os.PathLike) -> list[str]:
    """The argv that runs a lab script headless with this Python."""
    return [sys.executable, "-u", "-c", _RUNNER, str(script)]


def lab_environment(size: str, out: str | os.PathLike) -> dict:
    """os.environ for a headless lab run: its size and output folder, matplotlib's Agg
    backend, and this checkout first on PYTHONPATH."""
    from experiments.labs.common import ENV_OUT, ENV_SIZE

    root = Path(__file__).resolve().parents[2]  # the folder that holds experiments/
    env = dict(os.environ, MPLBACKEND="Agg")
    env[ENV_SIZE] = size
    env[ENV_OUT] = str(out)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), env.get("PYTHONPATH")) if p)
    return env


#: how long an interrupted lab may take to stop (finish the file it writes, record that it
#: stopped) before it is killed (s); measured 0.05-1.1 s
INTERRUPT_GRACE_S = 3.0


def mark_interrupted(record_path: Path) -> None:
    """Rewrite a lab record that still says "running" (its process was interrupted or killed
    before it could say so) as "interrupted", atomically; nothing when there is none."""
    from sim.io import write_json

    try:
        record = json.loads(record_path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return
    if record.get("status") == "running":
        record.update(status="interrupted", error="interrupted (Ctrl-C)")
        write_json(record_path, record)


def last_error_line(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return lines[-1] if lines else "it printed nothing on stderr"


@dataclass(frozen=True)
class LabRun:
    """One headless run of a lab: the process's exit ``status``, the ``record`` it wrote
    (lab.json: ``status``, ``checks_passed``, ``figures``, ``error``; {} if none), what it
    printed (``stdout``, ``stderr``) and its wall time in ``seconds``."""

    status: int
    record: dict
    stdout: str
    stderr: str
    seconds: float

    @property
    def passed(self) -> bool:
        """Whether the lab exited 0 and recorded every check as passed."""
        return self.status == 0 and self.record.get("status") == "passed"

    @property
    def error(self) -> str:
        """Why it failed: the record's error, else the last line it wrote on stderr."""
        return self.record.get("error") or last_error_line(self.stderr)


def run_lab(script: str | os.PathLike, size: str, out: str | os.PathLike,
            echo=None) -> LabRun:
    """Run the lab script ``script`` headless at ``size`` ("test" or "class") with its
    figures and record in the existing folder ``out``; ``echo(line)`` sees each line it
    prints as it prints it. A record left by an earlier run is removed first."""
    from experiments.labs.common import RECORD

    record_path = Path(out) / RECORD
    record_path.unlink(missing_ok=True)  # a previous run's record must not pass for this one
    t0 = time.perf_counter()
    printed: list[str] = []
    with tempfile.TemporaryFile("w+", encoding="utf-8") as err:
        # its own session: a terminal's Ctrl-C reaches the runner alone, which passes it on
        # once (a second one could land in the lab's own handler as it writes its record)
        with subprocess.Popen(lab_process_args(script), stdout=subprocess.PIPE, stderr=err,
                              text=True, env=lab_environment(size, out),
                              start_new_session=True) as proc:
            try:
                for line in proc.stdout:
                    printed.append(line)
                    if echo is not None:
                        echo(line)
                status = proc.wait()
            except KeyboardInterrupt:  # Ctrl-C: the lab's own record says where it stopped
                if proc.poll() is None:
                    proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=INTERRUPT_GRACE_S)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
                mark_interrupted(record_path)
                raise
            except BaseException:  # a closed stdout
                proc.kill()
                raise
        err.seek(0)
        stderr = err.read()
    try:
        record = json.loads(record_path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        record = {}
    return LabRun(status, record, "".join(printed), stderr, time.perf_counter() - t0)
