"""The labs' one-source teacher / student versions (experiments.labs.source), the lab helpers
(experiments.labs.common) and `activestereo lab list | export`."""

from __future__ import annotations

import json
import sys

import nbformat
import numpy as np
import pytest

from experiments.cli import main
from experiments.labs import LABS, LabInfo, get_lab
from experiments.labs.common import ENV_OUT, ENV_SIZE, ExerciseNotAnswered, Lab, LabCheckFailed
from experiments.labs.source import (
    BEGIN,
    END,
    YOUR_ANSWER,
    YOUR_CODE,
    notebook_json,
    solution_blocks,
    student_text,
    teacher_text,
    to_notebook,
)

AVAILABLE = [lab for lab in LABS if lab.available]

TOY = """\
# %% [markdown]
# Question: why?
#
# BEGIN SOLUTION
# Because the window holds two surfaces.
# END SOLUTION

# %%
def f(x):
    y = x + 1
    # BEGIN SOLUTION
    z = y * 42
    return z
    # END SOLUTION


def g(x):
    # BEGIN SOLUTION
    with open(x) as fh:
        return fh.read()
    # END SOLUTION


# %%
# BEGIN SOLUTION
answer, other = 7, 8
best: int = 3
# END SOLUTION
lab.check("answer", answer == 7)
"""


def test_toy_source_student_and_teacher_versions():
    blocks = solution_blocks(TOY)
    assert [b.markdown for b in blocks] == [True, False, False, False]
    assert blocks[1].placeholder == ("return lab.unanswered('f')",)
    assert blocks[2].placeholder == ("return lab.unanswered('g')",)  # a return inside a with
    assert blocks[3].placeholder == ("answer = lab.unanswered('answer')",
                                     "other = lab.unanswered('other')",
                                     "best = lab.unanswered('best')")
    student = student_text(TOY)
    assert "42" not in student and "two surfaces" not in student and "= 7, 8" not in student
    assert f"    {YOUR_CODE}\n    return lab.unanswered('f')\n" in student
    assert YOUR_ANSWER in student
    teacher = teacher_text(TOY)
    assert BEGIN not in teacher and END not in teacher
    assert "z = y * 42" in teacher and "two surfaces" in teacher
    compile(student, "student", "exec")
    compile(teacher, "teacher", "exec")


@pytest.mark.parametrize("text, message", [
    ("# %%\n# BEGIN SOLUTION\nx = 1\n", "line 2: # BEGIN SOLUTION has no # END SOLUTION"),
    ("# %%\nx = 1\n# END SOLUTION\n", "line 3: # END SOLUTION without"),
    ("# %%\n# BEGIN SOLUTION\n# BEGIN SOLUTION\n", "line 3: # BEGIN SOLUTION inside"),
    ("# %%\n# BEGIN SOLUTION\nprint(1)\n# END SOLUTION\n", "assigns no name"),
    ("# %%\n# BEGIN SOLUTION\nx = (\n# END SOLUTION\n", "not valid Python"),
    ("# %%\n# BEGIN SOLUTION\nx = 1\n# %%\n# END SOLUTION\n", "before the next cell"),
])
def test_malformed_markers_name_the_line(text, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        solution_blocks(text, "toy.py")


def _solution_lines(text: str) -> set[str]:
    """Lines found only inside solution blocks (stripped, long enough to mean something)."""
    blocks = solution_blocks(text)
    inside = {i for b in blocks for i in range(b.start + 1, b.end)}
    lines = text.splitlines()
    outside = {ln.strip() for i, ln in enumerate(lines) if i not in inside}
    return {lines[i].strip() for i in inside
            if len(lines[i].strip().lstrip("# ")) > 3 and lines[i].strip() not in outside}


@pytest.mark.parametrize("info", AVAILABLE, ids=lambda i: i.slug)
def test_student_version_has_no_answers(info):
    text = info.path.read_text(encoding="utf-8")
    blocks = solution_blocks(text, info.path.name)
    assert any(not b.markdown for b in blocks) and any(b.markdown for b in blocks)
    student = student_text(text, info.path.name)
    student_lines = {ln.strip() for ln in student.splitlines()}
    leaked = _solution_lines(text) & student_lines
    assert not leaked, leaked
    for b in blocks:  # no block survives whole either
        assert "\n".join(b.body) not in student
    assert student.count(YOUR_CODE) == sum(not b.markdown for b in blocks)
    assert student.count(YOUR_ANSWER) == sum(b.markdown for b in blocks)
    compile(student, info.path.name, "exec")


@pytest.mark.parametrize("info", AVAILABLE, ids=lambda i: i.slug)
def test_notebook_exports_are_valid(info):
    text = info.path.read_text(encoding="utf-8")
    n_code = sum(1 for ln in text.splitlines() if ln.rstrip() == "# %%")
    n_markdown = sum(1 for ln in text.splitlines() if ln.startswith("# %% [markdown]"))
    for version in (teacher_text(text), student_text(text)):
        nb = nbformat.reads(notebook_json(version), as_version=4)
        nbformat.validate(nb)
        kinds = [c.cell_type for c in nb.cells]
        assert kinds.count("code") == n_code and kinds.count("markdown") == n_markdown
        assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code")
        assert nb.metadata["kernelspec"]["language"] == "python"
    # the notebook's code is the script's, cell by cell
    teacher_nb = to_notebook(teacher_text(text))
    code = "\n".join(c.source for c in teacher_nb.cells if c.cell_type == "code")
    assert "lab.done()" in code and BEGIN not in code


def test_every_lab_names_its_lectures_and_figures():
    for info in AVAILABLE:
        text = info.path.read_text(encoding="utf-8")
        assert f'Lab("{info.slug}")' in text
        assert "slide" in text  # tied to the lectures
        for figure in info.figures:
            assert f'"{figure[:-4]}"' in text, (info.slug, figure)
    with pytest.raises(ValueError, match="there is no lab 42; pass one of 1, 2"):
        get_lab(42)


def test_unanswered_fails_every_use_with_the_exercise_name(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "excepthook", sys.excepthook)  # Lab() chains its own
    monkeypatch.setenv(ENV_OUT, str(tmp_path / "out"))
    monkeypatch.setenv(ENV_SIZE, "test")
    lab = Lab("toy")
    todo = lab.unanswered("best_window")
    assert "best_window" in repr(todo) and "not answered" in str(todo)
    uses = [lambda: todo + 1, lambda: 1 - todo, lambda: todo == 3, lambda: todo < 2,
            lambda: np.abs(todo), lambda: np.mean(todo), lambda: np.arange(3) == todo,
            lambda: len(todo), lambda: todo(1), lambda: todo[0], lambda: float(todo),
            lambda: bool(todo), lambda: f"{todo:.2f}", lambda: todo.shape,
            lambda: lab.check("uses it", todo)]
    for use in uses:
        with pytest.raises(ExerciseNotAnswered, match="exercise 'best_window' is not answered"):
            use()


def test_lab_records_checks_and_figures(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = tmp_path / "out"
    monkeypatch.setattr(sys, "excepthook", sys.excepthook)
    monkeypatch.setenv(ENV_OUT, str(out))
    monkeypatch.setenv(ENV_SIZE, "test")
    lab = Lab("toy")
    assert lab.size == "test" and lab.pick(test=1, classroom=2) == 1
    lab.check("two is even", 2 % 2 == 0)
    with pytest.raises(LabCheckFailed, match="check 'three is even' did not pass: 3 % 2 = 1"):
        lab.check("three is even", np.array([3 % 2 == 0, True]), "3 % 2 = 1")
    fig, ax = plt.subplots()
    ax.plot([0, 1])
    lab.save(fig, "toy_figure")
    lab.done()
    record = json.loads((out / "lab.json").read_text())
    assert record["checks_passed"] == ["two is even"] and record["status"] == "passed"
    assert record["figures"] == ["toy_figure.png"] and (out / "toy_figure.png").stat().st_size
    monkeypatch.setenv(ENV_SIZE, "huge")
    with pytest.raises(ValueError, match="ACTIVESTEREO_LAB_SIZE='huge'; pass one of test, class"):
        Lab("toy")


def test_in_a_notebook_figures_stay_open_and_no_hook_is_set(tmp_path, monkeypatch):
    import types

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    monkeypatch.setitem(sys.modules, "ipykernel", types.ModuleType("ipykernel"))
    monkeypatch.delenv(ENV_SIZE, raising=False)
    monkeypatch.setenv(ENV_OUT, str(tmp_path / "out"))
    hook = sys.excepthook
    lab = Lab("toy")
    assert sys.excepthook is hook
    fig, ax = plt.subplots()
    ax.plot([0, 1])
    assert lab.save(fig, "shown") is None  # nothing printed under the figure ("Out: ...")
    path = tmp_path / "out" / "shown.png"
    assert plt.fignum_exists(fig.number) and path.read_bytes()[:4] == b"\x89PNG"
    assert lab.size == "class"  # the default
    plt.close(fig)


@pytest.fixture
def unavailable_lab(monkeypatch):
    """A lab 11 waiting for a command that does not exist, added to LABS for one test."""
    import experiments.labs as labs_package

    future = LabInfo(11, "lab11_future", "The future", "what comes next",
                     needs="`activestereo future`")
    monkeypatch.setattr(labs_package, "LABS", (*LABS, future))
    return future


def test_cli_list_shows_every_lab_and_the_ones_not_yet_available(capsys, unavailable_lab):
    assert get_lab(9).available and get_lab(9).path.is_file()
    assert main(["lab", "list"]) == 0
    out = capsys.readouterr().out
    lines = {int(ln.split()[0]): ln for ln in out.splitlines() if ln[:3].strip().isdigit()}
    assert sorted(lines) == [info.number for info in (*LABS, unavailable_lab)]
    for info in AVAILABLE:
        assert f"{info.number:>3}  {info.title}" in lines[info.number]
        assert "not yet available" not in lines[info.number]
    assert "not yet available (needs `activestereo future`)" in lines[11]


def test_cli_export_notebook_and_script(tmp_path, capsys):
    info = get_lab(4)
    text = info.path.read_text(encoding="utf-8")
    nb_path = tmp_path / "lab4_student.ipynb"
    assert main(["lab", "export", "4", "--student", "--out", str(nb_path)]) == 0
    nb = nbformat.read(nb_path, as_version=4)
    nbformat.validate(nb)
    assert YOUR_CODE in "".join(c.source for c in nb.cells)
    py_path = tmp_path / "lab4.py"
    assert main(["lab", "export", "4", "--out", str(py_path)]) == 0
    assert py_path.read_text(encoding="utf-8") == teacher_text(text)
    assert "wrote" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["lab", "export", "11"], "lab 11 (The future) is not yet available: it needs "
                              "`activestereo future`; run one of 1, 2, 3, 4, 5, 6, 7, 8, 9, 10"),
    (["lab", "run", "11", "--size", "test"], "is not yet available"),
    (["lab", "run", "0"], "--number"),
    (["lab", "export", "12"], "there is no lab 12"),
    (["lab", "export", "1", "--ipynb", "lab.txt"], "pass a file ending in .ipynb"),
    (["lab", "run", "1", "--size", "huge"], "invalid choice: 'huge'"),
])
def test_cli_refusals_are_one_line(argv, message, capsys, tmp_path, monkeypatch,
                                   unavailable_lab):
    monkeypatch.chdir(tmp_path)
    status = main(argv)
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1
    if message != "--number":
        assert message in err
    else:
        assert "must be an integer >= 1" in err
    assert not list(tmp_path.iterdir())


def test_cli_export_into_a_folder_is_refused(tmp_path, capsys):
    assert main(["lab", "export", "1", "--out", str(tmp_path)]) == 2
    assert "is a folder; pass a file path such as" in capsys.readouterr().err


def test_cli_run_reports_a_failing_check_in_one_line(tmp_path, capsys, monkeypatch):
    """A lab whose second check fails: exit 1, one line naming the check and the log."""
    import types

    import experiments.labs as labs_package

    script = tmp_path / "toy_lab.py"
    script.write_text("from experiments.labs.common import Lab\n"
                      "lab = Lab('toy')\n"
                      "lab.check('one is one', 1 == 1)\n"
                      "lab.check('two is three', 2 == 3, 'look at the numbers')\n"
                      "lab.done()\n", encoding="utf-8")
    toy = types.SimpleNamespace(number=1, slug="toy", title="Toy", teaches="", figures=(),
                                needs=None, available=True, path=script)
    monkeypatch.setattr(labs_package, "LABS", (toy,))
    out = tmp_path / "out"
    status = main(["lab", "run", "1", "--size", "test", "--out", str(out)])
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert status == 1 and len(err.splitlines()) == 1
    assert ("lab 1 failed after 1 passed checks (exit status 1): LabCheckFailed: check 'two is "
            "three' did not pass: look at the numbers; the whole output is in") in err
    assert "check passed: one is one" in captured.out
    log = (out / "run.log").read_text(encoding="utf-8")
    assert "Traceback" in log and "two is three" in log
