"""The kinds of benchmark suite that ``activestereo bench`` runs, one module each:

- :mod:`.engines`: cases x engines rendered, matched, scored and timed against OpenCV;
- :mod:`.stereo`: the engines against OpenCV on a synthetic textured pair, peak memory;
- :mod:`.render`: our lookup renderer against Mitsuba (reload per pattern, parameter update);
- :mod:`.path`: the path-traced term against Mitsuba's ``path`` integrator, noise in DN;
- :mod:`.sweep`: points per minute of a sweep on 1 and 2 workers;
- :mod:`.decode`: the structured-light decoder against OpenCV contrib's GrayCodePattern.

Each module has ``DEFAULT_REPEATS``, ``SETTINGS`` (name -> :class:`Setting`),
``TIMING_DEFINITION``, ``prepare(config, suite) -> dict`` (the checked points, before any
work), ``references(suite) -> [names]``, ``describe(suite) -> str`` (for ``--list``),
``run(suite, *, cache, progress, log) -> Results`` and ``summary(record) -> [Markdown
lines]``. :mod:`experiments.harness.bench` loads suites, dispatches on their kind and builds
the one result record.
"""

from __future__ import annotations

import importlib
import math
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

__all__ = ["KINDS", "kind_module", "refuse_points", "Results", "Setting", "check_settings",
           "timing", "log_ratio_spread", "case_name", "checked_cases", "fmt", "integer",
           "number", "boolean", "names", "integers", "numbers_by_name", "beside_busy_processes"]

KINDS = ("engines", "stereo", "render", "path", "sweep", "decode")


def kind_module(kind: str):
    """The module of the suite kind ``kind``; ValueError naming the kinds for another."""
    if kind not in KINDS:
        raise ValueError(f"unknown kind {kind!r}; a suite's kind is one of {', '.join(KINDS)}")
    return importlib.import_module(f"{__name__}.{kind}")


def refuse_points(config, kind: str, why: str, instead: str) -> None:
    """SweepConfigError naming the first of fixed, grid or points that a suite of ``kind``
    sets, a kind that names no points (``why``); ``instead``: what to write."""
    from experiments.harness.pointfile import SweepConfigError

    named = [k for k, v in (("fixed", config.fixed), ("grid", any(config.grids)),
                            ("points", config.points)) if v]
    if named:
        raise SweepConfigError(f"{config.source}: {named[0]}: a suite of kind {kind} names no "
                               f"points ({why}); {instead}")


class Results(list):
    """A kind's result entries (a list), with ``extras``: the kind's own top-level fields of
    the record (peak memory, the spp search, ...)."""

    def __init__(self, entries: Sequence[dict] = (), extras: Mapping | None = None):
        super().__init__(entries)
        self.extras = dict(extras or {})


# --------------------------------------------------------------------------------------------
# settings
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Setting:
    """One setting of a kind: its default, ``check(value) -> value`` (ValueError with what
    it expects) and a line of help."""

    default: object
    check: Callable[[object], object]
    help: str


def integer(minimum: int = 1, optional: bool = False):
    def check(v):
        if v is None and optional:
            return None
        if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
            raise ValueError(f"expected an integer >= {minimum}" + (" or null" if optional
                                                                    else ""))
        return v
    return check


def number(minimum: float = 0.0, optional: bool = False, strict: bool = True):
    def check(v):
        if v is None and optional:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or (v <= minimum if strict else v < minimum):
            raise ValueError(f"expected a number {'>' if strict else '>='} {minimum:g}"
                             + (" or null" if optional else ""))
        return float(v)
    return check


def boolean(v):
    if not isinstance(v, bool):
        raise ValueError("expected true or false")
    return v


def names(choices: Sequence[str] | None = None, optional: bool = True):
    def check(v):
        if v is None and optional:
            return None
        if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
            raise ValueError("expected a list of names" + (" or null" if optional else ""))
        if len(set(v)) != len(v):
            raise ValueError("a name is listed twice")
        if choices is not None:
            for x in v:
                if x not in choices:
                    raise ValueError(f"unknown name {x!r}; known: {', '.join(choices)}")
        return list(v)
    return check


def integers(minimum: int = 1):
    def check(v):
        if not isinstance(v, list) or not v or not all(
                isinstance(x, int) and not isinstance(x, bool) and x >= minimum for x in v):
            raise ValueError(f"expected a list of integers >= {minimum}")
        if len(set(v)) != len(v):
            raise ValueError("a value is listed twice")
        return list(v)
    return check


def numbers_by_name(v):
    if not isinstance(v, Mapping) or not all(
            isinstance(k, str) and isinstance(x, (int, float)) and not isinstance(x, bool)
            for k, x in v.items()):
        raise ValueError("expected a mapping of name: number")
    return {k: float(x) for k, x in v.items()}


def check_settings(source: str, kind: str, given: Mapping, spec: Mapping[str, Setting]
                   ) -> dict:
    """``given`` checked against the kind's settings ``spec``, every default filled in;
    ValueError with one line naming the file and the setting."""
    unknown = [k for k in given if k not in spec]
    if unknown:
        known = ", ".join(spec) if spec else "none"
        raise ValueError(f"{source}: settings: unknown setting {unknown[0]!r} of kind {kind}; "
                         f"it has {known}")
    out = {}
    for name, s in spec.items():
        value = given.get(name, s.default)
        try:
            out[name] = s.check(value)
        except ValueError as exc:
            raise ValueError(f"{source}: settings: {name}: {exc}, got {value!r} ({s.help})"
                             ) from None
    return out


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------

def timing(seconds: Sequence[float], references: Mapping[str, Sequence[float]], *,
           hypotheses: float | None = None, free_cores: int | None = None) -> dict:
    """The ``timing`` of a result: ``ms_median``, ``ms_min``, ``ms_mad`` (median absolute
    deviation), ``ms_all`` (the runs ``seconds``, in ms), ``rounds``, ``hypotheses_per_s``
    (``hypotheses`` / median, when given), ``ratio_to`` / ``ratio_min_to`` (this median /
    minimum over each reference's: the ``references`` map a reference name to its runs in
    seconds) and ``ratio_noise_to``: the spread of the ratio over rounds timed together (1.4826
    x the MAD of ln(run / the reference's run of the same round), a robust sigma; only for a
    reference timed in as many rounds). ``free_cores``: the fewest cores free for the engines
    while they ran (:func:`stereo.numba_policy.free_cores`), when measured."""
    med, low = statistics.median(seconds), min(seconds)
    out = {"ms_median": 1e3 * med, "ms_min": 1e3 * low,
           "ms_mad": 1e3 * statistics.median(abs(t - med) for t in seconds),
           "ms_all": [1e3 * t for t in seconds], "rounds": len(seconds)}
    if hypotheses is not None:
        out["hypotheses_per_s"] = hypotheses / med
    out["ratio_to"] = {r: med / statistics.median(v) for r, v in references.items()}
    out["ratio_min_to"] = {r: low / min(v) for r, v in references.items()}
    out["ratio_noise_to"] = {r: log_ratio_spread(seconds, v) for r, v in references.items()
                             if len(v) == len(seconds)}
    if free_cores is not None:
        out["free_cores"] = int(free_cores)
    return out


def log_ratio_spread(seconds: Sequence[float], reference: Sequence[float]) -> float:
    """1.4826 x the median absolute deviation of ln(seconds[i] / reference[i]) over the
    rounds i: the robust sigma of one round's log time ratio (0 for one round)."""
    logs = [math.log(t / r) for t, r in zip(seconds, reference, strict=True) if t > 0 and r > 0]
    if len(logs) < 2:
        return 0.0
    mid = statistics.median(logs)
    return 1.4826 * statistics.median(abs(v - mid) for v in logs)


#: a busy loop that ends when its parent does (a benchmark killed with SIGKILL leaves none)
_SPIN = ("import os\nparent = os.getppid()\ni = 0\nwhile True:\n    i += 1\n"
         "    if i % 4000000 == 0 and os.getppid() != parent:\n        break\n")


class Spinners:
    """The processes that spin beside a block (:func:`beside_busy_processes`); ``pause()``
    stops them (SIGSTOP: the machine is quiet again) and ``resume()`` restarts them."""

    def __init__(self, processes):
        self.processes = processes

    def _signal(self, sig) -> None:
        for p in self.processes:
            p.send_signal(sig)
        if self.processes:
            time.sleep(0.05)  # stopped, or running and scheduled

    def pause(self) -> None:
        self._signal(signal.SIGSTOP)

    def resume(self) -> None:
        self._signal(signal.SIGCONT)


@contextmanager
def beside_busy_processes(n: int):
    """Run the block beside ``n`` processes that spin (a busy machine); yields their
    :class:`Spinners`. They are killed when the block ends, however it ends."""
    spinners = [subprocess.Popen([sys.executable, "-c", _SPIN], stdin=subprocess.DEVNULL)
                for _ in range(n)]
    try:
        if spinners:
            time.sleep(0.3)  # started and scheduled
        yield Spinners(spinners)
    finally:
        for p in spinners:
            p.kill()
        for p in spinners:
            p.wait()


def case_name(labels: Mapping, raw: Mapping, varying: Sequence[str], default: str) -> str:
    """A point's case: its ``case`` label, else its labels and the values of the
    ``varying`` parameters joined by "-" ("table-snb"), else ``default``."""
    if "case" in labels:
        return labels["case"]
    parts = [str(v) for v in labels.values()]
    parts += [str(raw[k]) if not isinstance(raw[k], list) else "x".join(map(str, raw[k]))
              for k in varying if k in raw]
    return "-".join(parts) or default


def checked_cases(config, suite: dict, names: Sequence[str], hint: str,
                  defaults: Mapping | None = None) -> Iterator[tuple[str, dict]]:
    """(case, {name: value}) of every point of a render or path suite, in the expansion
    order, each checked by the point runner's ``check_point`` (``defaults`` under the point's
    own values) and cut to ``names``; SweepConfigError for a parameter outside ``names``
    (``hint`` says which the kind takes) or a point the runner refuses, naming its case."""
    from experiments.harness.parameters import check_point
    from experiments.harness.plan import check_names, expand_labelled, varying_keys
    from experiments.harness.pointfile import SweepConfigError

    check_names(config, names, hint)
    varying = varying_keys(config)
    for raw, labels in expand_labelled(config):
        case = case_name(labels, raw, varying, suite["name"])
        try:
            p = check_point({**(defaults or {}), **raw})
        except ValueError as exc:
            raise SweepConfigError(f"{config.source}: case {case!r}: {exc}") from None
        yield case, {k: p[k] for k in names}


def fmt(value, spec: str = ".2f", missing: str = "-") -> str:
    """``value`` formatted, or ``missing`` for None / NaN."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return missing
    return format(value, spec)
