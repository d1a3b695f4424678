"""`activestereo lab check NOTEBOOK`: a student's notebook graded by the lab's own checks, one
line per exercise and an exit status an autograder can use."""

from __future__ import annotations

import json

import pytest

from experiments.cli import main
from experiments.labs.grading import notebook_cells


@pytest.fixture(scope="module")
def notebooks(tmp_path_factory):
    root = tmp_path_factory.mktemp("grading")
    student, teacher = root / "student.ipynb", root / "teacher.ipynb"
    assert main(["lab", "export", "1", "--student", "--ipynb", str(student)]) == 0
    assert main(["lab", "export", "1", "--ipynb", str(teacher)]) == 0
    return root, student, teacher


def _half_done(root, student, teacher):
    """The student notebook with exercise 1 answered (the teacher's cells up to exercise 2)
    and exercise 2 not."""
    s, t = json.loads(student.read_text()), json.loads(teacher.read_text())
    assert len(s["cells"]) == len(t["cells"])
    second = next(i for i, c in enumerate(s["cells"])
                  if c["cell_type"] == "markdown" and "Exercise 2" in "".join(c["source"]))
    s["cells"][:second] = t["cells"][:second]
    path = root / "half.ipynb"
    path.write_text(json.dumps(s))
    return path


def test_one_exercise_answered_one_not(notebooks, tmp_path, capsys):
    root, student, teacher = notebooks
    half = _half_done(root, student, teacher)
    grade = tmp_path / "grade.json"
    assert main(["lab", "check", str(half), "--size", "test", "--out", str(tmp_path / "o"),
                 "--json", str(grade)]) == 1
    out = capsys.readouterr().out
    assert "exercise 1 (match pixels, then windows): passed" in out
    assert "exercise 2 (read the curves): not answered" in out
    assert "1 of 2 exercises passed" in out
    record = json.loads(grade.read_text())
    assert [e["score"] for e in record["exercises"]] == [1, 0] and not record["passed"]
    assert record["exercises"][0]["checks"]  # the lab's own checks ran


def test_the_teachers_notebook_passes_and_the_blank_one_does_not(notebooks, tmp_path, capsys):
    _, student, teacher = notebooks
    assert main(["lab", "check", str(teacher), "--size", "test", "--out",
                 str(tmp_path / "t")]) == 0
    assert "2 of 2 exercises passed" in capsys.readouterr().out
    assert main(["lab", "check", str(student), "--size", "test", "--out",
                 str(tmp_path / "s")]) == 1
    out = capsys.readouterr().out
    assert out.count("): not answered: ") == 2 and "0 of 2 exercises passed" in out
    assert "TypeError" not in out  # a placeholder used as a key says "not answered" too


def test_a_wrong_answer_fails_with_its_check(notebooks, tmp_path, capsys):
    """An answer that runs but is wrong: the exercise fails naming the check, and the
    exercises after it still run."""
    root, _, teacher = notebooks
    t = json.loads(teacher.read_text())
    for cell in t["cells"]:
        text = "".join(cell["source"])
        if cell["cell_type"] == "code" and "def match_sad" in text:
            cell["source"] = text.replace("def match_sad(", "def _right_sad(") + (
                "\n\ndef match_sad(left, right, max_disp, window):\n"
                "    return 0.0 * _right_sad(left, right, max_disp, window)\n")
    wrong = root / "wrong.ipynb"
    wrong.write_text(json.dumps(t))
    assert main(["lab", "check", str(wrong), "--size", "test", "--out", str(tmp_path / "w")]) == 1
    out = capsys.readouterr().out
    assert "exercise 1 (match pixels, then windows): FAILED: cell" in out
    assert "exercise 2 (read the curves):" in out


def test_what_is_no_lab_notebook_is_one_line(tmp_path, capsys):
    text = tmp_path / "notes.ipynb"
    text.write_text("just text")
    empty = tmp_path / "empty.ipynb"
    empty.write_text(json.dumps({"cells": [{"cell_type": "code", "source": "x = 1"}]}))
    for path, says in ((text, "not a Jupyter notebook"), (empty, "no '## Exercise N' heading"),
                       (tmp_path / "missing.ipynb", "no such")):
        assert main(["lab", "check", str(path), "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], err
        assert not (tmp_path / "o").exists()  # no folder for what is no lab notebook
    assert notebook_cells(empty)[0]["source"] == "x = 1"


def test_a_name_an_earlier_failed_exercise_sets_points_back_at_it(tmp_path):
    """Exercise 2 uses a name exercise 1 sets after its failing check: its NameError says
    which exercise to fix first."""
    from experiments.labs.grading import grade_notebook

    def cell(kind, text):
        return {"cell_type": kind, "source": text, "metadata": {}, **(
            {"outputs": [], "execution_count": None} if kind == "code" else {})}

    nb = {"nbformat": 4, "nbformat_minor": 5, "metadata": {}, "cells": [
        cell("markdown", "## Exercise 1: set p"), cell("code", "assert 1 == 2, 'wrong'\np = 3"),
        cell("markdown", "## Exercise 2: use p"), cell("code", "q = p + 1")]}
    path = tmp_path / "student.ipynb"
    path.write_text(json.dumps(nb))
    grade = grade_notebook(path, size="test", out=tmp_path / "o", timeout_s=60)
    first, second = grade["exercises"]
    assert first["status"] == "failed" and "wrong" in first["error"]
    assert second["status"] == "failed" and "NameError" in second["error"]
    assert second["error"].endswith("(perhaps because exercise 1 did not pass: a name it sets "
                                    "is missing)")
