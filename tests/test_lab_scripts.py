"""Labs 1, 3, 4, 7, 10 run headless at the test size and their student versions stop at an
exercise (the checks: tests/lab_script_checks.py). The labs are split over two files so that the
suite's two pytest-xdist workers (--dist loadfile) share them."""

from __future__ import annotations

import pytest
from lab_script_checks import check_lab_runs_headless, check_student_version_stops

NUMBERS = (1, 3, 4, 7, 10)


@pytest.mark.parametrize("number", NUMBERS)
def test_lab_runs_headless_and_writes_its_figures(number, tmp_path, capsys):
    check_lab_runs_headless(number, tmp_path, capsys)


@pytest.mark.parametrize("number", NUMBERS)
def test_lab_passes_at_class_size(number, tmp_path, capsys):
    """What a class runs (640 x 480): every check passes there too."""
    check_lab_runs_headless(number, tmp_path, capsys, size="class")


@pytest.mark.parametrize("number", NUMBERS)
def test_student_version_stops_at_an_exercise(number, tmp_path):
    check_student_version_stops(number, tmp_path)
