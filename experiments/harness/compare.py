"""Compare two benchmark results (``activestereo bench`` JSON, of any kind): every change,
and whether any is a regression beyond its tolerance.

Accuracy metrics are compared per (case, engine, region) against absolute tolerances (a rate
as a fraction, an error in px), where both records have them (by default every region of the
baseline's entry); speed as the ratio of an entry's minimum time to a reference's in the same
run (``timing.ratio_min_to``; ``statistic: median`` for ``ratio_to``; the references: the
tolerances' ``speed.references``, by default the baseline record's own ``references``),
against a looser relative tolerance and beyond the measured noise: a speed change is called
only where ln(new / baseline ratio) exceeds both ln(1 + tolerance) and :data:`NOISE_SIGMAS`
times the standard error of the two ratios (each from its record's ``ratio_noise_to``, the
spread of the ratio over the rounds timed together), once the case's shared shift is taken
out: OpenCV's own time varies by up to 1.7x from one process to the next on a quiet machine,
which moves every engine's ratio in that case alike, so each new ratio is divided by the
median change of its case (:func:`common_shifts`, shown as the case's "(all engines)" row and
judged against the looser ``common_ratio``). The references' speed against each other is
OpenCV's and is not compared. Speed is compared only when both runs
come from machines with the same number of cores and had the same cores free while they ran
(``timing.free_cores``: a run beside a busy process is another machine); otherwise it is
shown as not compared, never a failure. A (case, engine) of the
baseline missing from the new run is a regression. Records of format 1 (the engines kind
before the other kinds) are read as engines records.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from experiments.evaluation.registry import METRICS, default_tolerances
from experiments.evaluation.registry import metric as metric_info

__all__ = ["DEFAULT_TOLERANCES", "NOISE_SIGMAS", "NOT_REPEATED", "Change", "speed_verdict",
           "load_results", "load_tolerances", "compare", "called_cases", "confirm",
           "changes_markdown", "changes_text"]

DEFAULT_TOLERANCES = {
    # absolute, in each metric's unit (experiments.evaluation.registry): fractions (0.005 =
    # half a percentage point), px, metres
    "accuracy": default_tolerances(),
    # None: every region of the baseline's entry
    "regions": None,
    # relative: the new ratio to the reference may be up to this fraction larger
    # the ratio of the minimum times: a busy machine slows single runs, rarely all of them;
    # references None: the baseline record's own (its "references")
    # common_ratio: the tolerance of the shift that every engine's ratio shares (see
    # common_shifts): a reference that ran slower in one process, or all engines slower
    "speed": {"ratio": 0.5, "references": None, "statistic": "min", "common_ratio": 1.5},
}
#: the case and engine of the speed rows that say how every engine's ratio moved together
ALL_ENGINES = "(all engines)"
#: the fewest comparable entries from which a shared shift is taken out
MIN_SHIFT_ENTRIES = 4


#: the verdict of a speed change that a re-timing of its case did not repeat (:func:`confirm`)
NOT_REPEATED = "not repeated"
#: a speed change must exceed this many standard errors of the measured ratios
NOISE_SIGMAS = 3.0
# the standard error of a median is about sqrt(pi / 2) that of a mean
_MEDIAN_SE = math.sqrt(math.pi / 2)


@dataclass(frozen=True)
class Change:
    """One compared number: ``kind`` "accuracy" or "speed"; ``verdict`` "regression",
    "improvement", "within tolerance", "unchanged", "missing", "new", "not compared" or
    :data:`NOT_REPEATED` (a speed change a re-timing did not repeat: not a regression). A
    speed number's ``new`` is the new run's ratio after its case's shared shift (the case's
    "(all engines)" row), the number the verdict judged."""

    case: str
    engine: str
    region: str
    metric: str
    base: float | None
    new: float | None
    tolerance: float | None
    kind: str
    verdict: str

    @property
    def regression(self) -> bool:
        return self.verdict in ("regression", "missing")


def load_results(path: str | Path) -> dict:
    """A bench results JSON of any kind and format, checked to have ``results`` with case /
    engine entries (``metrics``, where present, {region: {metric: value}}); a record without
    ``kind`` (format 1) is an engines record."""
    import json

    path = Path(path)
    try:
        record = json.loads(path.read_text())
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise ValueError(f"{path}: not JSON ({exc}); pass a file written by activestereo "
                         "bench") from None
    except RecursionError:
        raise ValueError(f"{path}: JSON nested too deeply to be a bench result; pass a file "
                         "written by activestereo bench") from None
    from experiments.harness.bench import FORMAT

    version = record.get("format", 1) if isinstance(record, dict) else None
    if isinstance(record, dict) and not (isinstance(version, int) and 1 <= version <= FORMAT):
        raise ValueError(f"{path}: results format {version!r}; this version reads formats 1 "
                         f"to {FORMAT}: compare with the activestereo that wrote it, or rerun "
                         "activestereo bench")
    results = record.get("results") if isinstance(record, dict) else None
    if not isinstance(results, list) or not all(
            isinstance(r, dict) and {"case", "engine"} <= set(r)
            and isinstance(r.get("metrics", {}), dict)
            and all(isinstance(m, dict) for m in r.get("metrics", {}).values())
            and isinstance(r.get("timing", {}), dict) for r in results) \
            or not isinstance(record.get("machine", {}), dict):
        raise ValueError(f"{path}: not a bench result (no 'results' list of case / engine "
                         "entries); pass a file written by activestereo bench")
    record.setdefault("kind", "engines")
    return record


def load_tolerances(path: str | Path | None) -> dict:
    """:data:`DEFAULT_TOLERANCES` updated by the YAML or JSON file ``path`` (its
    ``accuracy`` / ``speed`` mappings merge into the defaults; ``regions`` replaces them)."""
    tol = {"accuracy": dict(DEFAULT_TOLERANCES["accuracy"]),
           "regions": DEFAULT_TOLERANCES["regions"],
           "speed": dict(DEFAULT_TOLERANCES["speed"])}
    if path is None:
        return tol
    from scenes.yaml_loader import parse_yaml

    path = Path(path)
    try:
        data = parse_yaml(path.read_text(), str(path))
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if not isinstance(data, Mapping) or set(data) - {"accuracy", "speed", "regions"}:
        raise ValueError(f"{path}: tolerances are a mapping with accuracy, speed and regions")
    for key, kind in (("accuracy", Mapping), ("speed", Mapping), ("regions", list)):
        if data.get(key) is not None and not isinstance(data[key], kind):
            what = "a mapping" if kind is Mapping else "a list of region names"
            raise ValueError(f"{path}: {key}: expected {what}, got {data[key]!r}")
    speed = data.get("speed") or {}
    unknown = set(speed) - {"ratio", "references", "statistic", "common_ratio"}
    if unknown:
        raise ValueError(f"{path}: speed: unknown key {sorted(unknown)[0]!r}; a speed tolerance "
                         "has ratio, common_ratio, references and statistic")
    refs = speed.get("references")
    if refs is not None and (not isinstance(refs, list) or not refs
                             or not all(isinstance(r, str) for r in refs)):
        raise ValueError(f"{path}: speed.references: expected a list of engine names such as "
                         f"[opencv-sgbm], got {refs!r}")
    for metric, value in (data.get("accuracy") or {}).items():
        try:
            if metric_info(metric).better == 0:
                raise KeyError(metric)
        except KeyError:
            known = [k for k, m in METRICS.items() if m.better]
            raise ValueError(f"{path}: accuracy: unknown metric {metric!r}; known: "
                             f"{', '.join(known)}") from None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                math.isfinite(value) and value >= 0):
            raise ValueError(f"{path}: accuracy.{metric}: expected a finite number >= 0, got "
                             f"{value!r}")
        tol["accuracy"][metric] = float(value)
    for name in ("ratio", "common_ratio"):
        if name in speed:
            v = speed[name]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    math.isfinite(v) and v >= 0):
                raise ValueError(f"{path}: speed.{name}: expected a finite number >= 0, got "
                                 f"{v!r}")
            tol["speed"][name] = float(v)
    if "statistic" in speed:
        if speed["statistic"] not in ("min", "median"):
            raise ValueError(f"{path}: speed.statistic: expected min or median, got "
                             f"{speed['statistic']!r}")
        tol["speed"]["statistic"] = speed["statistic"]
    if "references" in speed:
        tol["speed"]["references"] = [str(r) for r in speed["references"]]
    if "regions" in data:
        tol["regions"] = [str(r) for r in data["regions"]]
    return tol


def _number(v) -> float | None:
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)


def _accuracy(case, engine, region, metric, base, new, tol) -> Change:
    b, n = _number(base), _number(new)
    if b is None and n is None:
        verdict = "unchanged"
    elif b is None or n is None:
        verdict = "regression" if n is None else "improvement"
    else:
        worse = (b - n) * metric_info(metric).better  # > 0: the new run is worse
        if worse == 0:
            verdict = "unchanged"
        elif worse > tol + 1e-12:
            verdict = "regression"
        elif -worse > tol + 1e-12:
            verdict = "improvement"
        else:
            verdict = "within tolerance"
    return Change(case, engine, region, metric, b, n, tol, "accuracy", verdict)


def references_of(base: Mapping, tolerances: Mapping) -> list[str]:
    """The references speed is compared to: the tolerances' ``speed.references``, else the
    baseline record's ``references`` (format 1 records name both OpenCV engines)."""
    named = tolerances["speed"].get("references")
    return list(named) if named else list(base.get("references") or ["opencv-sgbm"])


def compare(new: Mapping, base: Mapping, tolerances: Mapping | None = None) -> list[Change]:
    """Every compared number of ``new`` against ``base`` (records of :func:`load_results`,
    of one kind), in the baseline's order, then what only the new run has; ValueError for
    records of two kinds."""
    tol = tolerances or load_tolerances(None)
    kinds = (new.get("kind", "engines"), base.get("kind", "engines"))
    if kinds[0] != kinds[1]:
        raise ValueError(f"the new record is of kind {kinds[0]}, the baseline of kind "
                         f"{kinds[1]}; compare two records of one kind")
    references = references_of(base, tol)
    new_by = {(r["case"], r["engine"]): r for r in new["results"]}
    base_keys = {(r["case"], r["engine"]) for r in base["results"]}
    same_machine = (new.get("machine", {}).get("cores") == base.get("machine", {}).get("cores"))
    field = "ratio_min_to" if tol["speed"].get("statistic", "min") == "min" else "ratio_to"
    changes: list = []
    speed = []  # the speed numbers, judged once the shift of each reference is known
    timed_references = set(references) | set(base.get("references") or ())

    def engine_of(entry):
        return entry.get("params", {}).get("engine", entry["engine"])

    for b in base["results"]:
        key = (b["case"], b["engine"])
        n = new_by.get(key)
        if n is None:
            changes.append(Change(*key, "-", "-", None, None, None, "accuracy", "missing"))
            continue
        b_metrics, n_metrics = b.get("metrics") or {}, n.get("metrics") or {}
        regions = list(b_metrics) if tol["regions"] is None else tol["regions"]
        for region in regions:
            if region not in b_metrics:
                continue
            if region not in n_metrics:
                changes.append(Change(*key, region, "-", None, None, None, "accuracy",
                                      "missing"))
                continue
            for metric, t in tol["accuracy"].items():
                if metric in b_metrics[region]:
                    changes.append(_accuracy(*key, region, metric, b_metrics[region][metric],
                                             n_metrics[region].get(metric), t))
        for ref in references:
            br = b.get("timing", {}).get(field, {}).get(ref)
            nr = n.get("timing", {}).get(field, {}).get(ref)
            if br is None or nr is None or engine_of(b) in timed_references:
                continue  # a reference's speed against another is OpenCV's, not ours
            comparable = same_machine and _same_free_cores(b, n) and br > 0 and nr > 0
            speed.append((len(changes), key, ref, br, nr, comparable,
                          math.hypot(_ratio_error(b, ref), _ratio_error(n, ref))))
            changes.append(None)  # filled in below, once every shift is known
    limit = tol["speed"]["ratio"]
    stat = "min time" if field == "ratio_min_to" else "time"
    shifts = common_shifts(speed)
    for i, key, ref, br, nr, comparable, error in speed:
        shift = shifts.get((key[0], ref), 1.0) if comparable else 1.0
        verdict = speed_verdict(br, nr * shift, limit, error) if comparable else "not compared"
        changes[i] = Change(*key, "-", f"{stat} / {ref}", br, nr * shift, limit, "speed",
                            verdict)
    common = tol["speed"]["common_ratio"]
    for (case, ref), shift in shifts.items():
        changes.append(Change(case, ALL_ENGINES, "-", f"{stat} / {ref}", 1.0, 1.0 / shift,
                              common, "speed", speed_verdict(1.0, 1.0 / shift, common)))
    for key in new_by:
        if key not in base_keys:
            changes.append(Change(*key, "-", "-", None, None, None, "accuracy", "new"))
    return changes


def called_cases(changes: list[Change]) -> list[str]:
    """The cases with a speed regression or improvement, the ones to re-time, in order."""
    return list(dict.fromkeys(c.case for c in changes if c.kind == "speed"
                              and c.verdict in ("regression", "improvement")))


def confirm(changes: list[Change], rechecks: list[list[Change]]) -> list[Change]:
    """``changes`` with each speed regression or improvement kept only where every re-timing
    repeats it: ``rechecks`` are the changes of the same comparison with the new run's cases
    timed again (:func:`compare` of each re-timed record against the same baseline). A
    machine that was busy for a moment slows one run of a case; a real change slows every
    run. A verdict that a re-timing measured otherwise becomes :data:`NOT_REPEATED`; one that
    a re-timing could not judge (the number missing, or not compared) stands. Accuracy
    changes (the same bytes in every run) are kept as they are."""
    def speed_key(c):
        return c.case, c.engine, c.metric

    repeats = [{speed_key(c): c.verdict for c in r if c.kind == "speed"} for r in rechecks]
    # a re-timing that could not judge (no such number, or "not compared": other cores
    # free) neither repeats nor clears a verdict; one that measured it otherwise clears it
    cleared = {"within tolerance", "unchanged", "regression", "improvement"}
    out = []
    for c in changes:
        if c.kind == "speed" and c.verdict in ("regression", "improvement") and any(
                r.get(speed_key(c)) in cleared - {c.verdict} for r in repeats):
            c = Change(c.case, c.engine, c.region, c.metric, c.base, c.new, c.tolerance,
                       c.kind, NOT_REPEATED)
        out.append(c)
    return out


def common_shifts(speed) -> dict[tuple[str, str], float]:
    """Per (case, reference), the factor that takes the median of the comparable entries'
    ratio changes back to 1 (new ratio x factor ~ base ratio), where at least
    :data:`MIN_SHIFT_ENTRIES` entries are comparable: a reference that ran slower or faster
    in this run of a case moves every ratio of the case alike, one engine that changed moves
    only its own. ``speed``: (index, key, ref, base ratio, new ratio, comparable, error)."""
    logs: dict[tuple[str, str], list[float]] = {}
    for _, key, ref, br, nr, comparable, _ in speed:
        if comparable:
            logs.setdefault((key[0], ref), []).append(math.log(nr / br))
    return {k: math.exp(-statistics.median(v)) for k, v in logs.items()
            if len(v) >= MIN_SHIFT_ENTRIES}


def speed_verdict(base: float, new: float, tolerance: float, error: float = 0.0) -> str:
    """"regression", "improvement", "within tolerance" or "unchanged" for a time ratio that
    went from ``base`` to ``new``: called only where |ln(new / base)| exceeds ln(1 +
    ``tolerance``) and :data:`NOISE_SIGMAS` times ``error``, the standard error of that
    log change."""
    if new == base:
        return "unchanged"
    change = math.log(new / base)
    noise = NOISE_SIGMAS * error
    bar = max(math.log1p(tolerance), noise)
    if change > bar:
        return "regression"
    if change < -bar:
        return "improvement"
    return "within tolerance"


def _ratio_error(entry: Mapping, ref: str) -> float:
    """The standard error of ln(the entry's median time ratio to ``ref``): its per-round
    spread (``timing.ratio_noise_to``) over the square root of its rounds; 0 for a record
    without one."""
    t = entry.get("timing", {})
    sigma = (t.get("ratio_noise_to") or {}).get(ref)
    rounds = t.get("rounds") or len(t.get("ms_all") or ())
    if sigma is None or not rounds:
        return 0.0
    return _MEDIAN_SE * float(sigma) / math.sqrt(rounds)


def _same_free_cores(base: Mapping, new: Mapping) -> bool:
    """Both runs had as many cores free for the engines (or either did not measure it)."""
    b, n = (e.get("timing", {}).get("free_cores") for e in (base, new))
    return b is None or n is None or b == n


def _fmt(change: Change, value: float | None) -> str:
    if value is None:
        return "-"
    if change.kind == "speed":
        return f"{value:.2f}x"
    return metric_info(change.metric).show(value)


def _tol(change: Change) -> str:
    if change.tolerance is None:
        return "-"
    if change.kind == "speed":
        return f"x{1 + change.tolerance:g}"
    return metric_info(change.metric).show_tolerance(change.tolerance)


def _shown(changes, everything: bool) -> list[Change]:
    """The changes worth a line: every accuracy number that moved, and speed beyond its
    tolerance (timings always move a little); all with ``everything``."""
    quiet = ("unchanged",)
    return [c for c in changes if everything or (
        c.verdict not in quiet and not (c.kind == "speed" and c.verdict in (
            "within tolerance", "not compared")))]


def changes_markdown(changes: list[Change], *, new_name: str = "new",
                     base_name: str = "baseline", everything: bool = False) -> str:
    """A Markdown report for a pull request: the verdict, then a table of every changed
    number (every number with ``everything``)."""
    bad = [c for c in changes if c.regression]
    head = (f"**{len(bad)} regression(s)** of {new_name} against {base_name}" if bad
            else f"No regression of {new_name} against {base_name}")
    shown = _shown(changes, everything)
    lines = [head + f" ({len(changes)} numbers compared, {len(shown)} shown: accuracy that "
                    "changed, speed beyond its tolerance).", ""]
    if shown:
        lines += ["| case | engine | region | metric | baseline | new | tolerance | verdict |",
                  "|---|---|---|---|---:|---:|---:|---|"]
        for c in shown:
            verdict = f"**{c.verdict}**" if c.regression else c.verdict
            lines.append(f"| {c.case} | {c.engine} | {c.region} | {c.metric} | "
                         f"{_fmt(c, c.base)} | {_fmt(c, c.new)} | {_tol(c)} | {verdict} |")
    return "\n".join(lines) + "\n"


def changes_text(changes: list[Change], *, everything: bool = False) -> str:
    """A plain-text table of the changed numbers (all with ``everything``) and a verdict."""
    shown = _shown(changes, everything)
    rows = [(c.case, c.engine, c.region, c.metric, _fmt(c, c.base), _fmt(c, c.new), _tol(c),
             c.verdict.upper() if c.regression else c.verdict) for c in shown]
    header = ("case", "engine", "region", "metric", "baseline", "new", "tolerance", "verdict")
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows, strict=True)]
    lines = ["  ".join(str(x).ljust(w) for x, w in zip(row, widths, strict=True)).rstrip()
             for row in (header, *rows)] if rows else []
    bad = sum(c.regression for c in changes)
    unrepeated = sum(c.verdict == NOT_REPEATED for c in changes)
    skipped = sum(c.kind == "speed" and c.verdict == "not compared" for c in changes)
    lines.append(f"{bad} regression(s), {sum(c.verdict == 'improvement' for c in changes)} "
                 f"improvement(s), "
                 + (f"{unrepeated} speed change(s) not repeated when re-timed, "
                    if unrepeated else "")
                 + f"{len(changes)} numbers compared"
                 + (f" ({skipped} speed numbers not: another machine, or other cores free)"
                    if skipped else "")
                 + ("" if everything else f", {len(shown)} shown (accuracy that changed, "
                                          "speed beyond its tolerance)"))
    return "\n".join(lines) + "\n"
