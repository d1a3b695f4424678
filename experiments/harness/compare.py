"""Compare two benchmark results (``activestereo bench`` JSON, of any kind): every change,
and whether any is a regression beyond its tolerance.

Accuracy metrics are compared per (case, engine, region) against absolute tolerances (a rate
as a fraction, an error in px), where both records have them (by default every region of the
baseline's entry); speed as the ratio of an entry's minimum time to a reference's in the same
run (``timing.ratio_min_to``; ``statistic: median`` for ``ratio_to``; the references: the
tolerances' ``speed.references``, by default the baseline record's own ``references``),
against a looser relative tolerance, and only when both runs come from machines with the
same number of cores (other machines: shown, never a failure). A (case, engine) of the
baseline missing from the new run is a regression. Records of format 1 (the engines kind
before the other kinds) are read as engines records.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from experiments.evaluation.registry import METRICS, default_tolerances
from experiments.evaluation.registry import metric as metric_info

__all__ = ["DEFAULT_TOLERANCES", "Change", "load_results", "load_tolerances", "compare",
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
    "speed": {"ratio": 0.5, "references": None, "statistic": "min"},
}


@dataclass(frozen=True)
class Change:
    """One compared number: ``kind`` "accuracy" or "speed"; ``verdict`` "regression",
    "improvement", "within tolerance", "unchanged", "missing", "new" or "not compared"."""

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
    unknown = set(speed) - {"ratio", "references", "statistic"}
    if unknown:
        raise ValueError(f"{path}: speed: unknown key {sorted(unknown)[0]!r}; a speed tolerance "
                         "has ratio, references and statistic")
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
    if "ratio" in speed:
        v = speed["ratio"]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                math.isfinite(v) and v >= 0):
            raise ValueError(f"{path}: speed.ratio: expected a finite number >= 0, got {v!r}")
        tol["speed"]["ratio"] = float(v)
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
    changes = []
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
        field = "ratio_min_to" if tol["speed"].get("statistic", "min") == "min" else "ratio_to"
        for ref in references:
            br = b.get("timing", {}).get(field, {}).get(ref)
            nr = n.get("timing", {}).get(field, {}).get(ref)
            if br is None or nr is None or b.get("params", {}).get("engine", b["engine"]) == ref:
                continue
            limit = tol["speed"]["ratio"]
            if not same_machine:
                verdict = "not compared"
            elif nr > br * (1 + limit):
                verdict = "regression"
            elif nr < br / (1 + limit):
                verdict = "improvement"
            else:
                verdict = "within tolerance" if nr != br else "unchanged"
            stat = "min time" if field == "ratio_min_to" else "time"
            changes.append(Change(*key, "-", f"{stat} / {ref}", br, nr, limit, "speed",
                                  verdict))
    for key in new_by:
        if key not in base_keys:
            changes.append(Change(*key, "-", "-", None, None, None, "accuracy", "new"))
    return changes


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
    lines.append(f"{bad} regression(s), {sum(c.verdict == 'improvement' for c in changes)} "
                 f"improvement(s), {len(changes)} numbers compared"
                 + ("" if everything else f", {len(shown)} shown (accuracy that changed, "
                                          "speed beyond its tolerance)"))
    return "\n".join(lines) + "\n"
