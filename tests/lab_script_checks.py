"""The checks every lab's test runs (tests/test_lab_scripts*.py split the labs between the
suite's two pytest-xdist workers): the teacher's version runs headless at the test size and
at the class size, passes every check and writes its figures; the student's version stops at
one of its exercises with the message that names it."""

from __future__ import annotations

import json
import re
import subprocess

from experiments.cli import main
from experiments.labs import get_lab
from experiments.labs.common import RECORD
from experiments.labs.runner import lab_environment, lab_process_args
from experiments.labs.source import solution_blocks
from sim.io import read_png


def check_lab_runs_headless(number, tmp_path, capsys, size="test"):
    """``size``: "test" (small images), or "class" (640 x 480, the default of ``lab run`` and
    of exported notebooks: what students run)."""
    info = get_lab(number)
    out = tmp_path / "out"
    status = main(["lab", "run", str(number), "--size", size, "--out", str(out)])
    printed = capsys.readouterr()
    assert status == 0, printed.err
    record = json.loads((out / RECORD).read_text(encoding="utf-8"))
    assert record["status"] == "passed" and record["size"] == size
    assert sorted(record["figures"]) == sorted(info.figures)
    for name in info.figures:
        image = read_png(out / name)
        assert image.ndim == 3 and min(image.shape[:2]) >= 100, name
    # every check of the source ran (some run once per item of a loop)
    sites = info.path.read_text(encoding="utf-8").count("lab.check(")
    passed = record["checks_passed"]
    assert sites >= 3 and len(passed) >= sites
    assert f"lab {number} passed: all {len(passed)} checks" in printed.out
    assert (out / "run.log").read_text(encoding="utf-8").count("check passed:") == len(passed)


def check_student_version_stops(number, tmp_path):
    info = get_lab(number)
    text = info.path.read_text(encoding="utf-8")
    exercises = {re.search(r"unanswered\('(\w+)'\)", p).group(1)
                 for b in solution_blocks(text) for p in b.placeholder}
    script = tmp_path / f"{info.slug}_student.py"
    assert main(["lab", "export", str(number), "--student", "--out", str(script)]) == 0
    out = tmp_path / "out"
    proc = subprocess.run(lab_process_args(script), env=lab_environment("test", out),
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 1, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    m = re.match(r"experiments\.labs\.common\.ExerciseNotAnswered: exercise '(\w+)' is not "
                 r"answered yet: write your code where the lab says '# YOUR CODE HERE'", last)
    assert m and m.group(1) in exercises, last
    record = json.loads((out / RECORD).read_text(encoding="utf-8"))
    assert record["status"] == "failed" and "not answered yet" in record["error"]
