"""Data flows one way, and so do the imports: every module imports only from its own room or
from rooms below it (docs/architecture.md). Read from the sources with ``ast``, module-level
and function-level imports alike, so an import back up fails here before anyone runs it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: the floors, bottom first: a module may import its own floor's rooms and any floor below
FLOORS = (
    ("scenes",),
    ("stereo",),  # runs on any rectified pair: imports no other package of the project
    ("sim",),
    ("experiments.evaluation",),
    ("experiments.harness",),
    ("experiments.paper", "experiments.calibration", "experiments.labs"),
    ("experiments.cli",),
)


def _room(module: str) -> str | None:
    for floor in FLOORS:
        for room in floor:
            if module == room or module.startswith(room + "."):
                return room
    return "experiments" if module == "experiments" else None


def _floor(room: str) -> int:
    return next(i for i, floor in enumerate(FLOORS) if room in floor)


def _modules():
    for package in ("scenes", "stereo", "sim", "experiments"):
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            yield ".".join(parts[:-1] if parts[-1] == "__init__" else parts), path


def _imports(path: Path) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            out.append((node.lineno, node.module))
            out += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
    return out


def _crossing(here_test, there_test) -> list[str]:
    wrong = []
    for module, path in _modules():
        here = _room(module)
        if here in (None, "experiments") or not here_test(here):
            continue
        for line, name in _imports(path):
            there = _room(name)
            if there not in (None, "experiments", here) and there_test(here, there, name):
                wrong.append(f"{path.relative_to(ROOT)}:{line} ({here}) imports {name}")
    return wrong


def test_no_import_runs_back_up_the_floors():
    wrong = _crossing(lambda here: True,
                      lambda here, there, name: _floor(there) > _floor(here))
    assert not wrong, "\n".join(wrong)


def test_stereo_runs_on_any_pair_and_sim_shares_only_its_numba_policy():
    wrong = _crossing(lambda here: here == "stereo", lambda here, there, name: True)
    wrong += _crossing(lambda here: here == "sim",
                       lambda here, there, name: there == "stereo"
                       and not name.startswith("stereo.numba_policy"))
    assert not wrong, "\n".join(wrong)


def test_rooms_of_one_floor_stay_apart():
    """The paper, calibration and labs share a floor: the labs may use the other two (they
    teach them), the paper and calibration do not use each other or the labs."""
    wrong = []
    for module, path in _modules():
        here = _room(module)
        if here not in ("experiments.paper", "experiments.calibration"):
            continue
        for line, name in _imports(path):
            there = _room(name)
            if there in FLOORS[5] and there != here:
                wrong.append(f"{path.relative_to(ROOT)}:{line} imports {name}")
    assert not wrong, "\n".join(wrong)


@pytest.mark.parametrize("package", ["scenes", "sim", "stereo", "experiments"])
def test_no_module_passes_about_500_lines(package):
    """A room holds one job: a module of more than about 500 lines holds two (the lab
    notebooks, kept as one script each, aside)."""
    long = [f"{p.relative_to(ROOT)}: {n} lines"
            for p in sorted((ROOT / package).rglob("*.py"))
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > 540
            and not p.name.startswith("lab0")]
    assert not long, long
