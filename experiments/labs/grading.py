"""Grading a student's lab notebook: its code cells run in order in one separate Python (the
lab's size and output folder in the environment, matplotlib's Agg backend), each cell's
failure caught so the later exercises still run, and every cell counted to the exercise whose
"## Exercise N" heading it follows. An exercise passes when its cells raised nothing and its
checks (``lab.check``) passed; it is "not answered" when a placeholder of the student version
was used. Written answers (the questions' markdown cells) are counted, not graded.

The report is plain data (:func:`grade_notebook`), written as JSON by ``activestereo lab
check --json``: one entry per exercise with its score (1 or 0) and the checks, the shape an
autograder (nbgrader, Otter-Grader, a CI job) reads; the exit status is 0 only when every
exercise passed.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["NotebookError", "notebook_cells", "grade_notebook", "EXERCISE_HEADING"]

#: the heading that opens an exercise in a lab: "## Exercise 2: read the curves"
EXERCISE_HEADING = re.compile(r"^#{1,6}\s*Exercise\s+(\d+)\s*:?\s*(.*)$", re.MULTILINE)

#: what the grader process runs: every code cell in one namespace, one JSON line per cell
_GRADER = r'''
import contextlib, io, json, sys, traceback
sys.path = [p for p in sys.path if p]
cells = json.load(open(sys.argv[1], encoding="utf-8"))
out = open(sys.argv[2], "w", encoding="utf-8")
namespace = {"__name__": "__main__"}
for index, source in cells:
    printed = io.StringIO()
    error = None
    try:
        code = compile(source, f"<cell {index}>", "exec")
        with contextlib.redirect_stdout(printed):
            exec(code, namespace)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:
        error = {"type": type(exc).__name__, "message": " ".join(str(exc).split())[:600],
                 "not_answered": type(exc).__name__ == "ExerciseNotAnswered"
                 or "Unanswered" in str(exc)}
    out.write(json.dumps({"cell": index, "printed": printed.getvalue(), "error": error}) + "\n")
    out.flush()
'''


class NotebookError(ValueError):
    """A file that is not a lab notebook: one line saying what it is and what to pass."""


def notebook_cells(path: str | os.PathLike) -> list[dict]:
    """[{"index", "type" ("code" or "markdown"), "source"}] of the Jupyter notebook (nbformat 4
    JSON) at ``path``; NotebookError for anything else."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise NotebookError(f"{path}: not a Jupyter notebook (not UTF-8 text); pass the .ipynb "
                            "of activestereo lab export") from None
    except ValueError as exc:
        raise NotebookError(f"{path}: not a Jupyter notebook (not JSON: {exc}); pass the "
                            ".ipynb of activestereo lab export") from None
    except RecursionError:
        raise NotebookError(f"{path}: not a Jupyter notebook (JSON nested too deeply)") from None
    cells = data.get("cells") if isinstance(data, dict) else None
    if not isinstance(cells, list) or not all(isinstance(c, dict) for c in cells):
        raise NotebookError(f"{path}: not a Jupyter notebook (no list of cells); pass the "
                            ".ipynb of activestereo lab export")
    out = []
    for i, cell in enumerate(cells):
        source = cell.get("source", "")
        source = "".join(source) if isinstance(source, list) else source
        if not isinstance(source, str):
            raise NotebookError(f"{path}: cell {i} has a source that is no text")
        out.append({"index": i, "type": cell.get("cell_type", "code"), "source": source})
    return out


def _runnable(source: str) -> str:
    """A code cell without IPython's magics and shell lines (``%matplotlib``, ``!pip``)."""
    if source.lstrip().startswith("%%"):
        return ""
    return "\n".join("pass  # " + line if line.lstrip().startswith(("%", "!")) else line
                     for line in source.splitlines())


def grade_notebook(path: str | os.PathLike, *, size: str, out: str | os.PathLike,
                   timeout_s: float = 900.0) -> dict:
    """Run the notebook at ``path`` as described above (figures and lab.json into ``out``)
    and return {"notebook", "size", "exercises": [{"number", "title", "status" ("passed",
    "failed", "not answered"), "score", "checks", "error"}], "setup_error", "questions":
    {"answered", "open"}, "checks_passed", "seconds", "passed"}. NotebookError for a file that
    is no lab notebook (no "Exercise" heading)."""
    from experiments.labs.runner import lab_environment
    from experiments.labs.source import YOUR_ANSWER

    cells = notebook_cells(path)
    exercises, current, owner = [], None, {}
    for cell in cells:
        if cell["type"] == "markdown":
            for m in EXERCISE_HEADING.finditer(cell["source"]):
                current = {"number": int(m.group(1)), "title": m.group(2).strip(),
                           "status": "passed", "checks": [], "error": None}
                exercises.append(current)
        elif cell["type"] == "code":
            owner[cell["index"]] = current
    if not exercises:
        raise NotebookError(f"{path}: no '## Exercise N' heading: not a lab notebook; pass "
                            "the .ipynb of activestereo lab export N --student")
    answer_text = YOUR_ANSWER.lstrip("# ").strip()
    questions = [c for c in cells if c["type"] == "markdown" and "**Question" in c["source"]]
    still_open = sum(c["type"] == "markdown" and answer_text in c["source"] for c in cells)
    code = [(c["index"], _runnable(c["source"])) for c in cells if c["type"] == "code"]

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)  # for a lab notebook only
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        cells_file, results_file = Path(tmp) / "cells.json", Path(tmp) / "results.jsonl"
        cells_file.write_text(json.dumps(code), encoding="utf-8")
        try:
            proc = subprocess.run([sys.executable, "-u", "-c", _GRADER, str(cells_file),
                                   str(results_file)], env=lab_environment(size, out),
                                  capture_output=True, text=True, timeout=timeout_s)
            stopped = None if proc.returncode == 0 else (
                proc.stderr.strip().splitlines() or [f"exit status {proc.returncode}"])[-1]
        except subprocess.TimeoutExpired:
            stopped = f"the notebook ran for more than {timeout_s:g} s"
        results = [json.loads(line) for line in
                   results_file.read_text(encoding="utf-8").splitlines() if line.strip()] \
            if results_file.exists() else []
    seconds = time.perf_counter() - t0

    from experiments.labs.common import CHECK_PREFIX

    setup_error, passed_checks = None, []
    for r in results:
        exercise = owner.get(r["cell"])
        checks = [line[len(CHECK_PREFIX):].strip() for line in r["printed"].splitlines()
                  if line.startswith(CHECK_PREFIX)]
        passed_checks += checks
        if exercise is None:
            if r["error"] and setup_error is None:
                setup_error = f"cell {r['cell']}: {r['error']['type']}: {r['error']['message']}"
            continue
        exercise["checks"] += checks
        if r["error"] and exercise["error"] is None:
            exercise["error"] = (f"cell {r['cell']}: {r['error']['type']}: "
                                 f"{r['error']['message']}")
            exercise["status"] = "not answered" if r["error"]["not_answered"] else "failed"
    ran = {r["cell"] for r in results}
    for k, exercise in enumerate(exercises):
        mine = [i for i, e in owner.items() if e is exercise]
        if exercise["error"] is None and any(i not in ran for i in mine):
            exercise["status"] = "failed"
            exercise["error"] = stopped or "its cells did not run"
        earlier = [e["number"] for e in exercises[:k] if e["status"] != "passed"]
        if exercise["status"] == "failed" and earlier and "NameError" in exercise["error"]:
            # a name an earlier exercise would have set: the first failure is the one to fix
            exercise["error"] += (f" (perhaps because exercise {earlier[0]} did not pass: a "
                                  "name it sets is missing)")
        exercise["score"] = int(exercise["status"] == "passed")
    return {"notebook": str(path), "size": size, "exercises": exercises,
            "setup_error": setup_error or (stopped if not results else None),
            "questions": {"asked": len(questions), "open": still_open},
            "checks_passed": passed_checks, "seconds": seconds,
            "passed": setup_error is None and all(e["score"] for e in exercises)}
