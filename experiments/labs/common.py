"""What every lab script shares: the size knob, the output folder, figures, checks, exercise
placeholders and a few rendering helpers.

A lab script starts with ``lab = Lab("lab01_windows")``. ``lab.size`` is "test" (the small
images the test suite runs) or "class" (the classroom size), from ``ACTIVESTEREO_LAB_SIZE``
(default "class"); figures go to ``ACTIVESTEREO_LAB_OUT`` (default ``lab-output/<lab>`` in
the current folder). ``lab.check(label, condition, hint)`` is the assert of an exercise or of
a claim of the lecture; every passed check and every figure is recorded in ``lab.json`` in the
output folder, which ``activestereo lab run`` reads back. In the student version of a lab,
an exercise's answer is replaced by ``lab.unanswered(name)``: any use of that value raises
:class:`ExerciseNotAnswered`, an AssertionError that says which exercise to write.
"""

from __future__ import annotations

import io
import os
import sys
import time
from pathlib import Path

import numpy as np

from experiments.harness.point import to_float  # noqa: F401 - the labs take it from here
from sim.io import atomic_write_bytes, write_json

ENV_SIZE = "ACTIVESTEREO_LAB_SIZE"
ENV_OUT = "ACTIVESTEREO_LAB_OUT"
SIZES = ("test", "class")
DEFAULT_SIZE = "class"
RECORD = "lab.json"  # the record of a run, in the output folder
CHECK_PREFIX = "check passed:"

__all__ = ["ENV_SIZE", "ENV_OUT", "SIZES", "RECORD", "CHECK_PREFIX", "Lab", "LabCheckFailed",
           "ExerciseNotAnswered", "Unanswered", "lab_size", "to_float", "textured_scene",
           "projector_patterns", "score"]


class LabCheckFailed(AssertionError):
    """A check of a lab did not pass: the message names the check and what to look at."""


class ExerciseNotAnswered(LabCheckFailed):
    """An exercise's placeholder was used before the exercise was written."""

    def __init__(self, name: str):
        super().__init__(
            f"exercise {name!r} is not answered yet: write your code where the lab says "
            f"'# YOUR CODE HERE' (the line with lab.unanswered({name!r}) is a placeholder to "
            "replace), then run the cells again")
        self.name = name


class Unanswered:
    """The placeholder of an exercise's answer: printing it is fine, using it in any way
    (arithmetic, comparisons, numpy, calling it, taking its length) raises
    :class:`ExerciseNotAnswered` naming the exercise."""

    __slots__ = ("_name",)

    def __init__(self, name: str):
        object.__setattr__(self, "_name", name)

    def __repr__(self) -> str:
        return f"<exercise {self._name!r}: not answered yet>"

    __str__ = __repr__

    def __getattr__(self, attr):
        if attr.startswith("_"):  # introspection (IPython's display, pickle, numpy probes)
            raise AttributeError(attr)
        raise ExerciseNotAnswered(self._name)

    def __setattr__(self, attr, value):
        raise ExerciseNotAnswered(self._name)

    def _refuse(self, *args, **kwargs):
        raise ExerciseNotAnswered(object.__getattribute__(self, "_name"))


_REFUSED = ("__bool__ __float__ __int__ __index__ __complex__ __len__ __iter__ __contains__ "
            "__getitem__ __setitem__ __call__ __array__ __array_ufunc__ __array_function__ "
            "__eq__ __ne__ __lt__ __le__ __gt__ __ge__ __neg__ __pos__ __abs__ __invert__ "
            "__round__ __format__ __hash__").split()  # a dict key or set member too
for _op in ("add", "sub", "mul", "matmul", "truediv", "floordiv", "mod", "pow", "and", "or",
            "xor", "lshift", "rshift"):
    _REFUSED += [f"__{_op}__", f"__r{_op}__"]
for _dunder in _REFUSED:
    setattr(Unanswered, _dunder, Unanswered._refuse)


def lab_size() -> str:
    """"test" or "class" from ``ACTIVESTEREO_LAB_SIZE`` (default "class"); ValueError for
    anything else."""
    value = os.environ.get(ENV_SIZE, "").strip().lower() or DEFAULT_SIZE
    if value not in SIZES:
        raise ValueError(f"{ENV_SIZE}={value!r}; pass one of {', '.join(SIZES)}")
    return value


def _in_notebook() -> bool:
    return "ipykernel" in sys.modules


class Lab:
    """One lab run: its size, output folder, checks and figures (see the module docstring)."""

    def __init__(self, name: str):
        self.name = name
        self.size = lab_size()
        self.out = Path(os.environ.get(ENV_OUT) or Path("lab-output") / name)
        self.out.mkdir(parents=True, exist_ok=True)
        self.passed: list[str] = []
        self.figures: list[str] = []
        self._t0 = time.perf_counter()
        self._status = "running"
        self._error: str | None = None
        self._hook = sys.excepthook
        if not _in_notebook():
            sys.excepthook = self._excepthook
        self._write_record()
        print(f"{name}: size {self.size!r}, figures into {self.out}")

    def pick(self, *, test, classroom):
        """``test`` at the test size, ``classroom`` at the class size."""
        return test if self.size == "test" else classroom

    def unanswered(self, name: str) -> Unanswered:
        """The placeholder of exercise ``name`` (student version)."""
        return Unanswered(name)

    def check(self, label: str, condition, hint: str = "") -> None:
        """Record the check ``label`` as passed if ``condition`` is true; otherwise raise
        :class:`LabCheckFailed` with ``hint`` (what the numbers were, what to look at)."""
        if isinstance(condition, Unanswered):
            condition._refuse()
        if not bool(np.all(condition)):
            raise LabCheckFailed(f"check {label!r} did not pass" + (f": {hint}" if hint else ""))
        self.passed.append(label)
        self._write_record()
        print(f"{CHECK_PREFIX} {label}")

    def save(self, fig, name: str) -> Path | None:
        """Write ``fig`` as ``<out>/<name>.png`` and return its path; in a notebook the figure
        stays open so that it shows under the cell, and nothing is returned (a cell that ends
        with the call would print the path under the figure)."""
        from experiments.evaluation.visualize import write_figure

        if name.endswith(".png"):
            name = name[:-4]
        if _in_notebook():  # written atomically, but left open for the notebook to show
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
            path = atomic_write_bytes(self.out / f"{name}.png", buf.getvalue())
        else:
            path = write_figure(fig, self.out / f"{name}.png", dpi=90, tight=True)
        if f"{name}.png" not in self.figures:
            self.figures.append(f"{name}.png")
        self._write_record()
        return None if _in_notebook() else path

    def done(self) -> None:
        """Mark the lab finished and print what passed."""
        self._status = "passed"
        self._write_record()
        print(f"{self.name}: all {len(self.passed)} checks passed, {len(self.figures)} figures "
              f"in {self.out} ({time.perf_counter() - self._t0:.1f} s)")

    def _excepthook(self, kind, exc, tb):
        if issubclass(kind, KeyboardInterrupt):
            self._status, self._error = "interrupted", "interrupted (Ctrl-C)"
        else:
            self._status = "failed"
            self._error = f"{kind.__name__}: {' '.join(str(exc).split())}"
        try:
            self._write_record()
        finally:
            self._hook(kind, exc, tb)

    def _write_record(self) -> None:
        write_json(self.out / RECORD, {
            "lab": self.name, "size": self.size, "status": self._status,
            "checks_passed": self.passed, "figures": self.figures, "error": self._error,
            "seconds": time.perf_counter() - self._t0})


# ---------------------------------------------------------------------------------------------
# helpers the labs share
# ---------------------------------------------------------------------------------------------

def textured_scene(name: str, *, cells: float = 40.0, contrast: float = 0.8, seed: int = 0):
    """The built-in scene ``name`` with a seeded noise albedo texture on every object (for
    passive stereo); ``cells``: the noise's finest cells across each object (more = finer;
    scale it with the rig to keep the texture's look in pixels)."""
    import scenes

    spec = scenes.builtin_spec(name)
    spec["name"] = f"{name}-textured"
    for i, obj in enumerate(spec["objects"]):
        obj["texture"] = {"type": "noise", "scale": cells, "seed": seed + i,
                          "contrast": contrast}
    return scenes.scene_from_spec(spec, source=f"{name} with noise textures")


def projector_patterns(rig, family: str, *, seed: int = 0):
    """The pattern set ``family`` for ``rig``'s projector with 4-px stripes (2.5 camera px at
    every depth) at any scale; "single-shot" is the one-image SNB (paper Fig. 6c) with
    bands of 2 projector px per bit."""
    from experiments.harness.point import patterns_for_rig

    return patterns_for_rig(family, rig, stripe_px=4, band_px=2, seed=seed)


def score(disparity: np.ndarray, gt, rig) -> dict:
    """ETH3D / Middlebury numbers (docs/evaluation.md) of a left disparity map (px) against
    the ground truth ``gt`` (a :class:`sim.capture.ViewGroundTruth`) over its evaluated
    mask; rates are fractions, ``correct`` = share of evaluated pixels within 1 px."""
    from experiments.evaluation.metrics import correct_fraction, evaluate_disparity

    res = evaluate_disparity(disparity, gt.disparity, gt.mask(), calib=rig.calib())["nonocc"]
    return {**res, "correct": correct_fraction(res)}
