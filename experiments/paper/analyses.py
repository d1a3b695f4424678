"""What a sweep's rows say: line plots of a metric against a parameter, and the answers of the
shipped sweeps (``experiments/sweeps/claims.yaml``: where the paper's claims hold;
``offbaseline.yaml``: where the single-shot pattern breaks off the baseline;
``materials.yaml``: which failures come from interreflection, gloss and transmission).

Everything reads the rows of :func:`experiments.harness.sweep.read_rows` (plain dicts): ``params``
(filled in), ``metrics`` ({region: scores}, rates as fractions), ``status``. Failed points are
left out and counted.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

from experiments.evaluation import regions
from experiments.harness import parameters
from experiments.paper import report
from experiments.paper.figures import PATTERN_LABELS
from sim.io import atomic_write_text

__all__ = ["parse_axis", "axis_value", "is_fraction", "line_series", "draw_lines",
           "claims_by_group", "claims_markdown", "draw_claims", "write_claims_analysis",
           "offbaseline_table", "breaks", "offbaseline_markdown", "draw_offbaseline",
           "write_offbaseline_analysis", "materials_table", "materials_verdicts",
           "materials_markdown", "draw_materials", "write_material_error_maps",
           "write_materials_analysis", "ANALYSES", "OFFBASELINE_FAIL", "MATERIALS_DROP"]

_AXIS = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")

#: the single-shot pattern "breaks" below this share of correct pixels (a point of 98 %
#: on the baseline losing more than the report's OFFBASELINE_DROP lands here too)
OFFBASELINE_FAIL = 0.90


def parse_axis(spec: str) -> tuple[str, int | None]:
    """"wt" -> ("wt", None); "projector_offset[1]" -> ("projector_offset", 1); ValueError
    otherwise."""
    m = _AXIS.match(spec.strip())
    if not m:
        raise ValueError(f"{spec!r} is not a parameter name; pass a name such as wt, or "
                         "name[i] for one component of a list (projector_offset[1])")
    return m.group(1), None if m.group(2) is None else int(m.group(2))


def _hashable(value):
    """``value`` as a hashable: lists as tuples, mappings as their sorted JSON text."""
    if isinstance(value, (list, tuple)):
        return tuple(_hashable(v) for v in value)
    if isinstance(value, Mapping):
        return json.dumps(value, sort_keys=True)
    return value


def axis_value(params: Mapping, axis: tuple[str, int | None]):
    """The value of ``axis`` (name, component) in a row's ``params`` (lists as tuples)."""
    name, i = axis
    value = params[name]
    return _hashable(value if i is None else value[i])


def is_fraction(metric: str) -> bool:
    """Whether ``metric`` is a rate in [0, 1] (shown in percent)."""
    return metric in ("coverage", "correct", "invalid", "d1", "d1_total") or metric.startswith(
        ("bad_", "totbad_"))


def _ok_rows(rows: Sequence[Mapping]) -> tuple[list[Mapping], int]:
    ok = [r for r in rows if r.get("status") == "ok"]
    return ok, len(rows) - len(ok)


def _finite(value) -> float | None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _mean(values: Sequence[float | None]) -> tuple[float, int]:
    good = [v for v in values if v is not None]
    return (sum(good) / len(good) if good else math.nan), len(good)


def _check_axis(rows: Sequence[Mapping], option: str, spec: str) -> tuple[str, int | None]:
    axis = parse_axis(spec)
    name, i = axis
    params = rows[0]["params"]
    if name not in params:
        raise ValueError(f"{option} {spec}: no such parameter; the sweep's parameters: "
                         f"{', '.join(params)}")
    if i is not None:
        if not all(isinstance(r["params"][name], list) and i < len(r["params"][name])
                   for r in rows):
            raise ValueError(f"{option} {spec}: {name} is not a list with a component {i}; "
                             f"pass {name} or an index below its length")
    return axis


def _component_free(value, indices: set[int]):
    """``value`` with the list components in ``indices`` blanked (they are on an axis)."""
    if not indices or not isinstance(value, list):
        return _hashable(value)
    return tuple(None if j in indices else _hashable(v) for j, v in enumerate(value))


def off_axis_varying(rows: Sequence[Mapping], axes: Sequence[tuple[str, int | None]]) -> list:
    """The parameters (names) that take several values among ``rows`` with the same axis
    values: what a line plot over ``axes`` would have to average over."""
    on_axis: dict[str, set[int] | None] = {}
    for name, i in axes:
        if i is None:
            on_axis[name] = None
        elif on_axis.get(name, set()) is not None:
            on_axis.setdefault(name, set()).add(i)
    groups: dict[tuple, dict[str, set]] = {}
    for r in rows:
        g = groups.setdefault(tuple(axis_value(r["params"], a) for a in axes), {})
        for name, value in r["params"].items():
            if name in on_axis and on_axis[name] is None:
                continue
            g.setdefault(name, set()).add(_component_free(value, on_axis.get(name) or set()))
    names = rows[0]["params"].keys() if rows else ()
    return [n for n in names if any(len(g.get(n, ())) > 1 for g in groups.values())]


def _ordered(values) -> list:
    """Distinct ``values``: sorted if all numbers, else in order of first appearance."""
    distinct = list(dict.fromkeys(values))
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in distinct):
        return sorted(distinct)
    return distinct


def line_series(rows: Sequence[Mapping], x: str, y: str, *, hue: str | None = None,
                facet: str | None = None, region: str = "nonocc",
                average: bool = False, mention: Sequence[str] = ()) -> dict:
    """The lines of ``y`` (a metric of ``region``) against the parameter ``x``, one per ``hue``
    value, one panel per ``facet`` value. Rows with the same axis values are averaged only
    with ``average``; otherwise ValueError naming the parameters that vary off the axes.
    Returns {"x", "y", "hue", "facet", "region", "facets", "hues", "series": {(facet, hue):
    [(x, mean, n), ...]}, "averaged": [names], "constant": {name: value} of the parameters in
    ``mention`` that have one value in every plotted row, "failed": count, "missing_region":
    count}."""
    ok, failed = _ok_rows(rows)
    if not ok:
        raise ValueError(f"no finished point to plot ({failed} failed); run the sweep first")
    with_region = [r for r in ok if region in (r.get("metrics") or {})]
    if not with_region:
        regions = sorted({k for r in ok for k in (r.get("metrics") or {})})
        raise ValueError(f"--region {region}: no row has it; the rows have "
                         f"{', '.join(regions)}")
    metrics = with_region[0]["metrics"][region]
    if y not in metrics:
        raise ValueError(f"--y {y}: no such metric; the rows have {', '.join(metrics)}")
    axes = [("--x", x), ("--hue", hue), ("--facet", facet)]
    parsed = {opt: _check_axis(with_region, opt, spec) for opt, spec in axes if spec}
    names = [a[0] for a in parsed.values()]
    if len(set(parsed.values())) < len(parsed):
        raise ValueError(f"the same parameter is on two axes ({', '.join(names)}); pass "
                         "different ones")
    varying = off_axis_varying(with_region, list(parsed.values()))
    if varying and not average:
        what = (f"parameter {varying[0]} varies" if len(varying) == 1
                else f"parameters {', '.join(varying)} vary")
        raise ValueError(f"{what} and {'is' if len(varying) == 1 else 'are'} not on an axis; "
                         "put them on --hue or --facet, or pass --average to average over "
                         "them")

    def value(r, opt):
        return axis_value(r["params"], parsed[opt]) if opt in parsed else None

    cells: dict[tuple, list] = {}
    for r in with_region:
        key = (value(r, "--facet"), value(r, "--hue"), value(r, "--x"))
        cells.setdefault(key, []).append(_finite(r["metrics"][region].get(y)))
    facets = _ordered(k[0] for k in cells)
    hues = _ordered(k[1] for k in cells)
    xs = _ordered(k[2] for k in cells)
    series = {}
    for f in facets:
        for h in hues:
            pts = [(xv, *_mean(cells[(f, h, xv)])) for xv in xs if (f, h, xv) in cells]
            if pts:
                series[(f, h)] = pts
    return {"x": x, "y": y, "hue": hue, "facet": facet, "region": region, "facets": facets,
            "hues": hues, "xs": xs, "series": series, "averaged": varying if average else [],
            "constant": {n: with_region[0]["params"][n] for n in mention
                         if n in with_region[0]["params"]
                         and len({_hashable(r["params"][n]) for r in with_region}) == 1},
            "failed": failed, "missing_region": len(ok) - len(with_region)}


def _label(value) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, tuple):
        return "(" + ", ".join(_label(v) for v in value) + ")"
    return str(value)


def _settings_text(fixed: Mapping, width: int = 110) -> str:
    items = [f"{k}={_label(_hashable(v))}" for k, v in fixed.items()]
    lines, line = [], ""
    for item in items:
        if line and len(line) + len(item) + 2 > width:
            lines.append(line)
            line = ""
        line = f"{line}, {item}" if line else item
    return "\n".join(lines + [line]) if line else ""


def draw_lines(data: Mapping, path: str | Path, *, title: str = "",
               fixed: Mapping | None = None) -> Path:
    """Draw :func:`line_series`'s ``data`` (rates in percent) and write the PNG ``path``;
    ``title``: the sweep's name; ``fixed``: the settings shown in the title (default: the
    data's ``constant`` ones)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    from experiments.evaluation.visualize import write_figure

    facets = data["facets"]
    ncols = min(len(facets), 3)
    nrows = math.ceil(len(facets) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.2 * ncols, 3.8 * nrows + 0.8),
                             squeeze=False, sharey=True, constrained_layout=True)
    pct = is_fraction(data["y"])
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in data["xs"])
    where = {v: i for i, v in enumerate(data["xs"])}
    for n, f in enumerate(facets):
        ax = axes[n // ncols][n % ncols]
        for h in data["hues"]:
            pts = data["series"].get((f, h))
            if not pts:
                continue
            xs = [p[0] if numeric else where[p[0]] for p in pts]
            ys = [p[1] * 100 if pct else p[1] for p in pts]
            label = None if data["hue"] is None else f"{data['hue']} = {_label(h)}"
            ax.plot(xs, ys, "o-", label=label)
        if not numeric:
            ax.set_xticks(range(len(data["xs"])), [_label(v) for v in data["xs"]])
        elif all(isinstance(v, int) for v in data["xs"]):
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        if data["facet"] is not None:
            ax.set_title(f"{data['facet']} = {_label(f)}")
        ax.set_xlabel(data["x"])
        ax.grid(alpha=0.3)
        if n % ncols == 0:
            ax.set_ylabel(f"{data['y']} ({data['region']})" + (" (%)" if pct else ""))
        if data["hue"] is not None:
            ax.legend(fontsize=8)
    for n in range(len(facets), nrows * ncols):
        axes[n // ncols][n % ncols].axis("off")
    head = f"{title}: " if title else ""
    notes = [f"{head}{data['y']} ({data['region']}) against {data['x']}"]
    settings = _settings_text(data.get("constant", {}) if fixed is None else fixed)
    if settings:
        notes.append(f"fixed: {settings}")
    if data["averaged"]:
        notes.append(f"mean over {', '.join(data['averaged'])}")
    if data["failed"]:
        notes.append(f"{data['failed']} failed points left out")
    fig.suptitle("\n".join(notes), fontsize=10)
    return write_figure(fig, path, dpi=90)


# ---------------------------------------------------------------------------------------------
# claims.yaml: where do the paper's claims hold?
# ---------------------------------------------------------------------------------------------

#: parameters that make up one Table I inside a group (the rest name the group)
TABLE_PARAMETERS = ("pattern", "wt", "scene", "frames", "score_from")
CLAIM_NAMES = report.STATIC_CLAIMS + report.DYNAMIC_CLAIMS


def _group_parameters(rows: Sequence[Mapping]) -> list[str]:
    names = list(rows[0]["params"]) if rows else []
    return [n for n in names if n not in TABLE_PARAMETERS
            and len({_hashable(r["params"][n]) for r in rows}) > 1]


def claims_by_group(rows: Sequence[Mapping]) -> dict:
    """The paper's claims decided (by :func:`experiments.paper.report.static_claims` and
    ``dynamic_claims``, with their thresholds) for each group of rows that share every
    parameter but those of :data:`TABLE_PARAMETERS`. Static rows are those without a
    ``moving`` region. Returns {"parameters": [group parameter names], "groups": [{"group":
    {name: value}, "claims": {name: claim dict or {"undecided": why}}}], "failed": count}."""
    ok, failed = _ok_rows(rows)
    names = _group_parameters(ok)
    groups: dict[tuple, dict] = {}
    for r in ok:
        g = groups.setdefault(tuple(_hashable(r["params"][n]) for n in names),
                              {"static": {}, "dynamic": {}})
        p, m = r["params"], r["metrics"]
        if "moving" in m:
            g["dynamic"].setdefault(p["pattern"], {})[str(p["wt"])] = {
                **m["nonocc"], "moving_region": m["moving"]}
        else:
            g["static"].setdefault(p["pattern"], {})[str(p["wt"])] = m["nonocc"]
    out = []
    for values, tables in groups.items():
        claims = {}
        for section, decide, claim_names in (
                ("static", report.static_claims, report.STATIC_CLAIMS),
                ("dynamic", report.dynamic_claims, report.DYNAMIC_CLAIMS)):
            try:
                decided = decide(tables[section])
            except (KeyError, ValueError, TypeError) as exc:
                why = (f"needs {section} rows of {exc}" if isinstance(exc, KeyError)
                       else str(exc))
                for c in claim_names:
                    claims[c] = {"undecided": why}
                continue
            claims.update({c["name"]: c for c in decided})
        out.append({"group": dict(zip(names, values, strict=True)), "claims": claims})
    return {"parameters": names, "groups": out, "failed": failed}


def _pct(v) -> str:
    return "-" if v is None else f"{100 * float(v):.1f}"


def claim_summary(name: str, claim: Mapping) -> tuple[str, float | None]:
    """(a short text of the numbers behind ``claim``, the number its figure shows: % points
    or %)."""
    n = claim.get("numbers", {})
    if name == "snb_beats_rand_wt3":
        return (f"SNB {_pct(n['snb_correct'])} vs RAND {_pct(n['rand_correct'])} %, RMS "
                f"{n['snb_rms']:.2f} vs {n['rand_rms']:.2f}",
                100 * (n["snb_correct"] - n["rand_correct"]))
    if name == "gray_fails_wt3":
        return f"GRAY {_pct(n['gray_correct'])} %", 100 * n["gray_correct"]
    if name == "gray_clean_wt6":
        return (f"GRAY {_pct(n['gray_correct_wt6'])} vs SNB(3) {_pct(n['snb_correct_wt3'])} %",
                100 * n["gray_correct_wt6"])
    if name == "dynamic_error_grows_with_wt":
        wrong = sorted((int(k.rsplit("wt", 1)[1]), v) for k, v in n.items())
        text = ("wrong " + " / ".join(f"{_pct(v)}" for _, v in wrong) + " % (w_t "
                + ", ".join(str(w) for w, _ in wrong) + ")")
        return text, 100 * (wrong[-1][1] - n[f"snb_wrong_or_missing_wt{report.SHORT_WT}"])
    if name == "snb_wins_dynamic":
        best = {k.split("_")[0]: v for k, v in n.items()}
        others = max((v for k, v in best.items() if k != "snb"), default=None)
        text = ", ".join(f"{PATTERN_LABELS.get(k, k.upper())} {_pct(v)}"
                         for k, v in best.items())
        return text + " %", (None if others is None else 100 * (best["snb"] - others))
    return ", ".join(f"{k} {v}" for k, v in n.items()), None


def _statement(name: str) -> str:
    return {"snb_beats_rand_wt3": "static, w_t = 3: SNB beats RAND (RMS and correct)",
            "gray_fails_wt3": f"static, w_t = 3: GRAY fails (< {report.FAIL_CORRECT:.0%} "
                              "correct)",
            "gray_clean_wt6": f"static, w_t = 6: GRAY clean (>= {report.CLEAN_RELATIVE:.0%} "
                              "of SNB at w_t = 3)",
            "dynamic_error_grows_with_wt": "moving region: SNB's errors grow with w_t",
            "snb_wins_dynamic": "moving region: SNB's best w_t beats every w_t of RAND and "
                                "GRAY"}.get(name, name)


def claims_markdown(analysis: Mapping, title: str = "claims") -> str:
    """The claims of every group as a Markdown table (one row per group, one column per
    claim: held / no, with the numbers)."""
    names = analysis["parameters"]
    lines = [f"# {title}: where the paper's claims hold", "",
             "Each claim decided by `experiments/paper/report.py` (the thresholds of `reproduce`) "
             "from the rows of one group. Correct = evaluated pixels within 1 px (holes "
             "wrong), %.", ""]
    for c in CLAIM_NAMES:
        lines.append(f"- **{c}**: {_statement(c)}")
    header = [*names, *CLAIM_NAMES]
    lines += ["", "| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for g in analysis["groups"]:
        cells = [_label(_hashable(v)) for v in g["group"].values()]
        for c in CLAIM_NAMES:
            claim = g["claims"].get(c, {"undecided": "no rows"})
            if "undecided" in claim:
                cells.append(f"undecided: {claim['undecided']}")
            else:
                text, _ = claim_summary(c, claim)
                cells.append(("held" if claim["held"] else "**no**") + f": {text}")
        lines.append("| " + " | ".join(cells) + " |")
    held = {c: sum(bool(g["claims"].get(c, {}).get("held")) for g in analysis["groups"])
            for c in CLAIM_NAMES}
    lines += ["", "Held in " + ", ".join(f"{c} {held[c]}/{len(analysis['groups'])}"
                                          for c in CLAIM_NAMES) + " groups."]
    if analysis["failed"]:
        lines.append(f"{analysis['failed']} failed points were left out.")
    return "\n".join(lines) + "\n"


def draw_claims(analysis: Mapping, path: str | Path, title: str = "claims") -> Path:
    """One panel per claim: a map over the group parameters (the first two: x and y), green
    where it holds, red where not, grey undecided, each cell labelled with its number."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    from experiments.evaluation.visualize import write_figure

    names = analysis["parameters"]
    groups = analysis["groups"]
    if len(names) >= 2:
        xname, yname = ("stripe_px", next(n for n in names if n != "stripe_px")) \
            if "stripe_px" in names else (names[0], names[1])
        rest = [n for n in names if n not in (xname, yname)]
    else:
        xname, yname, rest = (names[0] if names else None), None, []

    def xlabel(g):
        v = [_label(_hashable(g["group"][xname]))] if xname else ["all"]
        return ", ".join(v + [f"{n}={_label(_hashable(g['group'][n]))}" for n in rest])

    xs = list(dict.fromkeys(xlabel(g) for g in groups))
    ys = list(dict.fromkeys(_label(_hashable(g["group"][yname])) if yname else ""
                            for g in groups))
    if xname and not rest and all(isinstance(g["group"][xname], (int, float)) for g in groups):
        xs.sort(key=float)
    if yname and all(isinstance(g["group"][yname], (int, float)) for g in groups):
        ys.sort(key=float)
    fig, axes = plt.subplots(1, len(CLAIM_NAMES), squeeze=False, constrained_layout=True,
                             figsize=(max(3.0, 0.55 * len(xs) + 1.2) * len(CLAIM_NAMES),
                                      0.5 * len(ys) + 2.4))
    cmap = ListedColormap(["#d9d9d9", "#e06666", "#93c47d"])
    for ax, c in zip(axes[0], CLAIM_NAMES, strict=True):
        grid = [[0] * len(xs) for _ in ys]
        for g in groups:
            i = ys.index(_label(_hashable(g["group"][yname])) if yname else "")
            j = xs.index(xlabel(g))
            claim = g["claims"].get(c, {"undecided": ""})
            grid[i][j] = 0 if "undecided" in claim else (2 if claim["held"] else 1)
            number = None if "undecided" in claim else claim_summary(c, claim)[1]
            if number is not None:
                ax.text(j, i, f"{number:.1f}", ha="center", va="center", fontsize=7)
        ax.imshow(grid, cmap=cmap, vmin=0, vmax=2, aspect="auto", origin="lower")
        ax.set_xticks(range(len(xs)), xs, rotation=90 if rest else 0, fontsize=8)
        ax.set_yticks(range(len(ys)), ys, fontsize=8)
        ax.set_xlabel(xname or "")
        ax.set_ylabel(yname or "")
        ax.set_title(_statement(c), fontsize=8, wrap=True)
    fig.suptitle(f"{title}: green = the claim holds, red = not, grey = undecided. Numbers: "
                 "SNB - RAND correct (points); GRAY correct (%); SNB's wrong share at the "
                 "largest w_t - at w_t = 3 (points); SNB's best - the others' best (points)",
                 fontsize=9)
    return write_figure(fig, path, dpi=90)


def _analysis_inputs(folder, out, analyse, is_empty, missing: str):
    """(the sweep's name, ``analyse(rows)``, the output folder) of the sweep in ``folder``;
    ``out`` defaults to ``folder/analysis``. ValueError ``folder: missing`` when
    ``is_empty(result)``."""
    from experiments.harness.sweep_rows import read_rows, read_summary

    summary = read_summary(folder)
    result = analyse(read_rows(folder))
    if is_empty(result):
        raise ValueError(f"{folder}: {missing}")
    return summary["name"], result, Path(out) if out is not None else Path(folder) / "analysis"


def write_claims_analysis(folder: str | Path, out: str | Path | None = None) -> dict:
    """Read a claims sweep's rows from ``folder``, write ``<name>.md`` and ``<name>.png`` into
    ``out`` (default ``folder/analysis``; name: the sweep's, so claims.yaml writes claims.md
    and optics.yaml optics.md); returns {"markdown", "figure", "analysis"}."""
    name, analysis, out = _analysis_inputs(
        folder, out, claims_by_group, lambda a: not a["groups"],
        "no finished point to analyse; run the sweep first")
    stem = name if name and name.replace("-", "").replace("_", "").isalnum() else "claims"
    md = atomic_write_text(out / f"{stem}.md", claims_markdown(analysis, name))
    fig = draw_claims(analysis, out / f"{stem}.png", name)
    return {"markdown": md, "figure": fig, "analysis": analysis}


# ---------------------------------------------------------------------------------------------
# offbaseline.yaml: when does the single-shot pattern break?
# ---------------------------------------------------------------------------------------------

_PLACEMENT = ("projector_offset", "projector_roll_deg")


def _score_region(metrics: Mapping) -> str:
    return "sideways" if "sideways" in metrics else "nonocc"


def offbaseline_table(rows: Sequence[Mapping]) -> dict:
    """Every finished point with its correct share on the sideways-facing surfaces (the whole
    evaluated mask where a scene has none) and the same point's share with the projector on
    the baseline (offset 0, roll 0; None if the sweep lacks it). Returns {"entries": [{"params",
    "region", "correct", "reference", "drop"}], "failed": count, "varying": [names]}."""
    ok, failed = _ok_rows(rows)

    def rest(params):
        return tuple((k, _hashable(v)) for k, v in params.items() if k not in _PLACEMENT)

    refs = {}
    for r in ok:
        p = r["params"]
        if not any(p["projector_offset"]) and not p["projector_roll_deg"]:
            refs[rest(p)] = r
    entries = []
    for r in ok:
        region = _score_region(r["metrics"])
        correct = _finite(r["metrics"][region].get("correct"))
        ref = refs.get(rest(r["params"]))
        ref_correct = None if ref is None else _finite(ref["metrics"][region].get("correct"))
        drop = None if correct is None or ref_correct is None else ref_correct - correct
        entries.append({"params": r["params"], "region": region, "correct": correct,
                        "reference": ref_correct, "drop": drop})
    varying = [n for n in (ok[0]["params"] if ok else {})
               if len({_hashable(r["params"][n]) for r in ok}) > 1]
    return {"entries": entries, "failed": failed, "varying": varying}


def _method(params: Mapping) -> str:
    if params["pattern"] == "single-shot":
        return f"single-shot ({params['engine']} {params['window'][0]}x{params['window'][1]})"
    return f"{params['pattern']} {params['engine']} w_t={params['wt']}"


def _scene_label(params: Mapping) -> str:
    if params.get("wall_slant_deg") is not None:
        return f"wall {params['wall_slant_deg']:g} deg"
    return str(params["scene"])


def _where(params: Mapping, varying: Sequence[str]) -> str:
    dx, dy, dz = params["projector_offset"]
    parts = [f"offset ({100 * dx:+.0f}, {100 * dy:+.0f}, {100 * dz:+.0f}) cm",
             f"roll {params['projector_roll_deg']:g} deg"]
    parts += [f"{n}={_label(_hashable(params[n]))}" for n in varying
              if params.get(n) is not None
              and n not in (*_PLACEMENT, "scene", "wall_slant_deg", "pattern", "engine", "wt",
                            "window")]
    return ", ".join(parts)


def breaks(entry: Mapping) -> bool:
    """Whether the point breaks *because* the projector is off the baseline: it loses at
    least ``report.OFFBASELINE_DROP`` against the same point on the baseline, or falls below
    :data:`OFFBASELINE_FAIL` where the baseline point is above it."""
    c, ref, drop = entry["correct"], entry["reference"], entry["drop"]
    if c is None or ref is None:
        return False
    return drop >= report.OFFBASELINE_DROP or (c < OFFBASELINE_FAIL <= ref)


def _placement_key(params: Mapping) -> tuple:
    return (_scene_label(params), _hashable(params["projector_offset"]),
            params["projector_roll_deg"])


def offbaseline_markdown(table: Mapping, title: str = "offbaseline",
                         limit: int = 40) -> str:
    """The answer as Markdown: per scene and method the on-baseline share, the worst share
    and where, how many points fall below :data:`OFFBASELINE_FAIL` and how many
    :func:`breaks`; then the points that break (at most ``limit``, worst first), each beside
    the space-time control at the same placement when the sweep has one."""
    entries = table["entries"]
    varying = table["varying"]
    groups: dict[tuple, list] = {}
    for e in entries:
        groups.setdefault((_scene_label(e["params"]), _method(e["params"])), []).append(e)
    controls = {_placement_key(e["params"]): e for e in entries
                if e["params"]["pattern"] != "single-shot" and e["correct"] is not None}
    lines = [f"# {title}: where the single-shot pattern breaks off the baseline", "",
             "Correct = evaluated pixels within 1 px (holes wrong) on the surfaces facing "
             "sideways (|n_x| > 0.8; the whole evaluated mask where a scene has none). A "
             "point *breaks off the baseline* when it loses at least "
             f"{100 * report.OFFBASELINE_DROP:g} points of correct pixels (the paper's claim, "
             "`experiments/paper/report.py`) against the same point with the projector on the "
             f"baseline (offset 0, roll 0), or falls below {OFFBASELINE_FAIL:.0%} where that "
             f"point is above it. Points below {OFFBASELINE_FAIL:.0%} on the baseline too fail "
             "for another reason (the surface, the bands), not the placement.", "",
             "| scene | method | points | on the baseline | worst | worst at | below "
             f"{OFFBASELINE_FAIL:.0%} | break off the baseline |",
             "|---|---|---:|---:|---:|---|---:|---:|"]
    for (scene, method), es in groups.items():
        scored = [e for e in es if e["correct"] is not None]
        worst = min(scored, key=lambda e: e["correct"], default=None)
        refs = sorted({e["reference"] for e in es if e["reference"] is not None})
        ref = ("-" if not refs else _pct(refs[0]) if len(refs) == 1
               else f"{_pct(refs[0])}..{_pct(refs[-1])}")
        below = sum(e["correct"] < OFFBASELINE_FAIL for e in scored)
        lines.append(f"| {scene} | {method} | {len(es)} | {ref} | "
                     f"{_pct(worst['correct']) if worst else '-'} | "
                     f"{_where(worst['params'], varying) if worst else '-'} | {below} | "
                     f"{sum(breaks(e) for e in es)} |")
    bad = sorted((e for e in entries if breaks(e)), key=lambda e: e["correct"])
    lines += ["", f"## Points that break off the baseline ({len(bad)})", ""]
    if bad:
        lines += ["| scene | method | where | correct | on the baseline | drop | control |",
                  "|---|---|---|---:|---:|---:|---:|"]
        for e in bad[:limit]:
            control = controls.get(_placement_key(e["params"]))
            shown = ("-" if control is None or control is e
                     else f"{_pct(control['correct'])} ({_method(control['params'])})")
            lines.append(f"| {_scene_label(e['params'])} | {_method(e['params'])} | "
                         f"{_where(e['params'], varying)} | {_pct(e['correct'])} | "
                         f"{_pct(e['reference'])} | {100 * e['drop']:.1f} | {shown} |")
        if len(bad) > limit:
            lines.append(f"\n... and {len(bad) - limit} more (rows.jsonl has them all).")
    else:
        lines.append("None: at every placement each point keeps its on-baseline share "
                     f"within {100 * report.OFFBASELINE_DROP:g} points and stays above "
                     f"{OFFBASELINE_FAIL:.0%} where it was.")
    if table["failed"]:
        lines.append(f"\n{table['failed']} failed points were left out.")
    return "\n".join(lines) + "\n"


def draw_offbaseline(table: Mapping, path: str | Path, title: str = "offbaseline") -> Path:
    """Correct share (%) against the projector's height above the baseline (cm), one panel per
    scene and method, one line per roll (worst over the other parameters: dx, band, ...), with
    the :data:`OFFBASELINE_FAIL` line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from experiments.evaluation.visualize import write_figure

    panels: dict[tuple, dict] = {}
    for e in table["entries"]:
        if e["correct"] is None:
            continue
        p = e["params"]
        lines = panels.setdefault((_scene_label(p), _method(p)), {})
        height = round(-100 * p["projector_offset"][1], 3)
        line = lines.setdefault(p["projector_roll_deg"], {})
        line[height] = min(line.get(height, math.inf), e["correct"])
    keys = list(panels)
    ncols = min(len(keys), 4)
    nrows = max(1, math.ceil(len(keys) / ncols))
    fig, axes = plt.subplots(nrows, ncols, squeeze=False, sharey=True, constrained_layout=True,
                             figsize=(4.2 * ncols, 3.4 * nrows + 0.6))
    for n, key in enumerate(keys):
        ax = axes[n // ncols][n % ncols]
        for roll, line in sorted(panels[key].items()):
            hs = sorted(line)
            ax.plot(hs, [100 * line[h] for h in hs], "o-", ms=3, label=f"roll {roll:g} deg")
        ax.axhline(100 * OFFBASELINE_FAIL, color="k", lw=0.8, ls="--")
        ax.set_title(f"{key[0]}: {key[1]}", fontsize=9)
        ax.set_xlabel("projector above the baseline (cm)")
        ax.grid(alpha=0.3)
        if n % ncols == 0:
            ax.set_ylabel("correct (%), worst over the rest")
        ax.legend(fontsize=7)
    for n in range(len(keys), nrows * ncols):
        axes[n // ncols][n % ncols].axis("off")
    fig.suptitle(f"{title}: correct share on the sideways surfaces; dashed: "
                 f"{OFFBASELINE_FAIL:.0%}", fontsize=10)
    return write_figure(fig, path, dpi=90)


def write_offbaseline_analysis(folder: str | Path, out: str | Path | None = None) -> dict:
    """Read an off-baseline sweep's rows from ``folder``, write ``offbaseline.md`` and
    ``offbaseline.png`` into ``out`` (default ``folder/analysis``); returns {"markdown",
    "figure", "table"}."""
    name, table, out = _analysis_inputs(
        folder, out, offbaseline_table, lambda t: not t["entries"],
        "no finished point to analyse; run the sweep first")
    md = atomic_write_text(out / "offbaseline.md", offbaseline_markdown(table, name))
    fig = draw_offbaseline(table, out / "offbaseline.png", name)
    return {"markdown": md, "figure": fig, "table": table}




# ---------------------------------------------------------------------------------------------
# materials.yaml: which failures come from interreflection, gloss and transmission?
# ---------------------------------------------------------------------------------------------

#: a failure kind "costs" a method when it loses at least this share of correct pixels
#: (points / 100) against its reference: the direct-light control (interreflection) or the
#: matte (diffuse) surfaces of the same render (gloss, transmission)
MATERIALS_DROP = 0.05
GLOSSY_CLASSES = ("roughplastic", "roughconductor", "principled")
TRANSMISSIVE_CLASSES = ("dielectric", "thindielectric")
_SCORES = ("correct", "coverage", "bias", "n_evaluated")


def _material_method(params: Mapping) -> str:
    label = PATTERN_LABELS.get(params["pattern"], params["pattern"])
    return f"{label} w_t={params['wt']} {params['engine']}"


def _region_numbers(region: Mapping) -> dict:
    return {k: _finite(region.get(k)) for k in _SCORES}


def _band_edges(name: str) -> tuple[float, float]:
    lo, hi = name[len("depth:"):].split("-")
    return float(lo), float(hi)


def materials_table(rows: Sequence[Mapping]) -> dict:
    """The numbers of a materials sweep: ``classes`` {method: {class: scores}} from the rows
    with ``material:<class>`` regions, ``bands`` {transport: {method: {band: scores}}} from
    the rows with ``depth:<lo>-<hi>`` regions (scores: correct and coverage as fractions, bias
    in px, n_evaluated), ``methods`` (pattern, w_t and engine, in row order), ``params``
    {method: params of its material row}, and ``failed`` (count)."""
    ok, failed = _ok_rows(rows)
    classes: dict[str, dict] = {}
    bands: dict[str, dict] = {}
    params: dict[str, Mapping] = {}
    methods: list[str] = []
    for r in ok:
        m, metrics = _material_method(r["params"]), r.get("metrics") or {}
        if m not in methods:
            methods.append(m)
        mats = {k.split(":", 1)[1]: _region_numbers(v) for k, v in metrics.items()
                if k.startswith("material:")}
        if mats:
            classes[m] = mats
            params[m] = r["params"]
        depth = {k.split(":", 1)[1]: _region_numbers(v) for k, v in metrics.items()
                 if k.startswith("depth:")}
        if depth:
            transport = r["params"].get("transport") or "direct"
            bands.setdefault(transport, {})[m] = dict(
                sorted(depth.items(), key=lambda kv: _band_edges("depth:" + kv[0])))
    return {"methods": methods, "classes": classes, "bands": bands, "params": params,
            "failed": failed}


def _drop(ref: Mapping | None, got: Mapping | None) -> dict | None:
    """{drop, holes, wrong}: the correct share lost from ``ref`` to ``got`` and its two parts
    (more holes: the coverage lost; more wrong estimates), fractions; None without both."""
    if not ref or not got or None in (ref["correct"], got["correct"], ref["coverage"],
                                     got["coverage"]):
        return None
    holes = ref["coverage"] - got["coverage"]
    wrong = (got["coverage"] - got["correct"]) - (ref["coverage"] - ref["correct"])
    return {"drop": ref["correct"] - got["correct"], "holes": holes, "wrong": wrong}


def materials_verdicts(table: Mapping) -> dict:
    """What each failure kind costs each method. Returns {"interreflection": {method: {"worst":
    band, "drop", "holes", "wrong", "bias_path", "bias_direct", "fails"}}, "gloss" and
    "transmission": {method: {class: {"drop", "holes", "wrong", "bias", "correct",
    "fails"}}}}; ``fails``: the drop is at least :data:`MATERIALS_DROP`. Interreflection
    compares each depth band of the path-traced corner with the direct-light control, gloss
    and transmission each class with the diffuse surfaces of the same render."""
    inter = {}
    path, direct = table["bands"].get("path", {}), table["bands"].get("direct", {})
    for m in table["methods"]:
        if m not in path or m not in direct:
            continue
        drops = {b: d for b in path[m] if (d := _drop(direct[m].get(b), path[m][b]))}
        for b, d in drops.items():
            d["bias_change"] = (None if None in (path[m][b]["bias"], direct[m][b]["bias"])
                                else path[m][b]["bias"] - direct[m][b]["bias"])
        if not drops:
            continue
        worst = max(drops, key=lambda b: drops[b]["drop"])
        inter[m] = {"worst": worst, **drops[worst],
                    "bias_path": path[m][worst]["bias"],
                    "bias_direct": direct[m][worst]["bias"],
                    "fails": drops[worst]["drop"] >= MATERIALS_DROP, "bands": drops}
    gloss, trans = {}, {}
    for m, classes in table["classes"].items():
        ref = classes.get("diffuse")
        for kinds, out in ((GLOSSY_CLASSES, gloss), (TRANSMISSIVE_CLASSES, trans)):
            for c in kinds:
                d = _drop(ref, classes.get(c))
                if d is not None:
                    out.setdefault(m, {})[c] = {**d, "bias": classes[c]["bias"],
                                                "correct": classes[c]["correct"],
                                                "fails": d["drop"] >= MATERIALS_DROP}
    return {"interreflection": inter, "gloss": gloss, "transmission": trans}


def _px(v) -> str:
    return "-" if v is None else f"{v:+.2f}"


def _pts(v) -> str:
    return "-" if v is None else f"{100 * v + 0.0:+.1f}"  # + 0.0: no "-0.0"


def _wide(title: str, rows: Mapping[str, Mapping], cols: Sequence[str], key: str,
          fmt) -> list[str]:
    lines = [f"| {title} | " + " | ".join(cols) + " |",
             "|---|" + "---:|" * len(cols)]
    for name, cells in rows.items():
        lines.append(f"| {name} | " + " | ".join(
            fmt(cells[c][key]) if c in cells else "-" for c in cols) + " |")
    return lines


def _who(names: Sequence[str]) -> str:
    return ", ".join(names) if names else "none"


def _inter_paragraph(v: Mapping) -> str:
    if not v:
        return ("Not measured: the sweep has no `corner` rows with both `transport: path` and "
                "the `transport: direct` control over the same depth bands.")
    fails = [m for m, e in v.items() if e["fails"]]
    worst = max(v, key=lambda m: v[m]["drop"])
    e = v[worst]
    parts = [f"The corner with interreflections (path) against the same corner lit directly "
             f"only: the worst change is {_pts(-e['drop'])} points of correct pixels, "
             f"{worst} at {e['worst']} m ({_pts(e['holes'])} points more holes, "
             f"{_pts(e['wrong'])} more wrong estimates; bias {_px(e['bias_direct'])} -> "
             f"{_px(e['bias_path'])} px)."]
    parts.append(f"Methods losing at least {100 * MATERIALS_DROP:g} points in some band: "
                 f"{_who(fails)}.")
    others = [f"{m} {_pts(-x['drop'])} at {x['worst']} m" for m, x in v.items() if m != worst]
    if others:
        parts.append("Worst band of the others: " + "; ".join(others) + ".")
    shifts = [(abs(d["bias_change"]), m, b, d["bias_change"]) for m, x in v.items()
              for b, d in x["bands"].items() if d["bias_change"] is not None]
    if shifts:
        _, m, b, change = max(shifts)
        parts.append(f"The largest bias change (path - direct) is {change:+.3f} px ({m} at "
                     f"{b} m).")
    return " ".join(parts)


def _class_paragraph(v: Mapping, kind: str, biases: bool = True) -> str:
    if not v:
        return (f"Not measured: no `materials` row has both diffuse and {kind} surfaces "
                "among its evaluated pixels.")
    entries = [(m, c, e) for m, cs in v.items() for c, e in cs.items()]
    m, c, e = max(entries, key=lambda t: t[2]["drop"])
    fails = [f"{m} ({c})" for m, c, e in entries if e["fails"]]
    text = (f"Against the diffuse surfaces of the same render, the worst change is "
            f"{_pts(-e['drop'])} points of correct pixels, {m} on {c} ({100 * e['correct']:.1f} "
            f"% correct; {_pts(e['holes'])} points more holes, {_pts(e['wrong'])} more wrong "
            f"estimates; bias {_px(e['bias'])} px). Losing at least "
            f"{100 * MATERIALS_DROP:g} points: {_who(fails)}.")
    best = min(entries, key=lambda t: t[2]["drop"])
    text += (f" The best: {best[0]} on {best[1]} ({_pts(-best[2]['drop'])} points).")
    for c in dict.fromkeys(c for _, c, _ in entries) if biases else ():
        biases = [e["bias"] for _, k, e in entries if k == c and e["bias"] is not None]
        if biases:
            text += (f" Bias on {c}: {min(biases):+.2f} to {max(biases):+.2f} px over the "
                     "methods.")
    return text


def _transmission_paragraph(v: Mapping) -> str:
    text = _class_paragraph(v, "glass", biases=False)
    if not v:
        return text
    biases = [e["bias"] for cs in v.values() for e in cs.values() if e["bias"] is not None]
    if biases:
        behind = sum(b < 0 for b in biases)
        text += (f" The ground truth is the glass's front face; the cameras see through it, "
                 f"so an estimate of what lies behind has a negative bias (a smaller "
                 f"disparity): {behind} of {len(biases)} methods have a negative bias on glass "
                 f"(from {min(biases):+.2f} to {max(biases):+.2f} px).")
    return text


def _class_order(classes: Mapping[str, Mapping]) -> list[str]:
    """The material classes of ``classes`` ({method: {class: ...}}): diffuse, glossy,
    transmissive, then any other."""
    seen = list(dict.fromkeys(c for cs in classes.values() for c in cs))
    known = ("diffuse", *GLOSSY_CLASSES, *TRANSMISSIVE_CLASSES)
    return [c for c in known if c in seen] + [c for c in seen if c not in known]


def materials_markdown(table: Mapping, verdicts: Mapping, title: str = "materials",
                       error_maps: Sequence[str] = ()) -> str:
    """The answer as Markdown: correct %, coverage % and bias per method and material class,
    per depth band (path, direct and their difference), one paragraph per failure kind
    (:func:`materials_verdicts`) and the error maps' file names."""
    lines = [f"# {title}: which failures come from interreflection, gloss and transmission", "",
             "Correct = evaluated pixels (non-occluded and lit) with an estimate within 1 px, "
             "holes wrong; coverage = estimated / evaluated; bias = mean (estimate - GT) over "
             "the estimates, px (negative = the estimate lies farther than the GT surface). A "
             "failure kind costs a method when it loses at least "
             f"{100 * MATERIALS_DROP:g} points of correct pixels against its reference: the "
             "direct-light control for interreflection, the diffuse surfaces of the same render "
             "for gloss and transmission.", ""]
    classes = table["classes"]
    if classes:
        cols = _class_order(classes)
        px = {c: next(int(cs[c]["n_evaluated"] or 0) for cs in classes.values() if c in cs)
              for c in cols}
        lines += ["## Per material class (`materials`, path-traced)", "",
                  "Evaluated pixels: " + ", ".join(f"{c} {px[c]}" for c in cols) + ".", ""]
        for head, key, fmt in (("correct %", "correct", _pct), ("coverage %", "coverage", _pct),
                               ("bias px", "bias", _px)):
            lines += _wide(head, classes, cols, key, fmt) + [""]
    if table["bands"]:
        lines += ["## Per depth band (`corner`, camera z in m; the corner line at the far end)",
                  ""]
        band_cols = list(dict.fromkeys(b for t in table["bands"].values() for m in t.values()
                                       for b in m))
        for head, key, fmt in (("correct %", "correct", _pct), ("coverage %", "coverage", _pct),
                               ("bias px", "bias", _px)):
            merged = {f"{m} ({t})": cells for t in ("path", "direct")
                      for m, cells in table["bands"].get(t, {}).items()}
            lines += _wide(head, merged, band_cols, key, fmt) + [""]
        inter = verdicts["interreflection"]
        if inter:
            diff = {m: {b: {"d": -d["drop"]} for b, d in e["bands"].items()}
                    for m, e in inter.items()}
            lines += _wide("correct, path - direct (points)", diff, band_cols, "d", _pts) + [""]
    lines += ["## What the numbers say", "",
              "**Interreflection.** " + _inter_paragraph(verdicts["interreflection"]), "",
              "**Gloss** (rough plastic, rough metal against diffuse). "
              + _class_paragraph(verdicts["gloss"], "glossy"), "",
              "**Transmission** (glass against diffuse). "
              + _transmission_paragraph(verdicts["transmission"]), ""]
    if error_maps:
        lines += ["## Error maps (`materials`, estimate - GT over the evaluated pixels)", ""]
        lines += [f"- `{name}`" for name in error_maps] + [""]
    if table["failed"]:
        lines.append(f"{table['failed']} failed points were left out.\n")
    return "\n".join(lines)


def draw_materials(table: Mapping, path: str | Path, title: str = "materials") -> Path:
    """Three panels: correct (%) per material class and method, bias (px) per class and method,
    and correct (%) per depth band of the corner (solid: path-traced, dashed: direct)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from experiments.evaluation.visualize import write_figure

    fig, axes = plt.subplots(1, 3, figsize=(17, 4.8), constrained_layout=True)
    classes = table["classes"]
    methods = [m for m in table["methods"] if m in classes]
    cols = _class_order(classes)
    width = 0.8 / max(len(methods), 1)
    for ax, key, scale, label in ((axes[0], "correct", 100, "correct (%)"),
                                  (axes[1], "bias", 1, "bias, estimate - GT (px)")):
        for i, m in enumerate(methods):
            ys = [(classes[m].get(c, {}).get(key) or 0.0) * scale for c in cols]
            ax.bar([j + (i - (len(methods) - 1) / 2) * width for j in range(len(cols))], ys,
                   width, label=m)
        ax.set_xticks(range(len(cols)), cols, fontsize=8)
        ax.set_ylabel(label)
        ax.set_title(f"materials (path-traced): {label}", fontsize=9)
        ax.grid(alpha=0.3, axis="y")
        ax.axhline(0, color="k", lw=0.6)
    axes[0].set_ylim(0, 125)
    axes[0].legend(fontsize=7, ncol=2, loc="upper center")
    ax = axes[2]
    colours = {}
    for transport, style in (("path", "-"), ("direct", "--")):
        for m, cells in table["bands"].get(transport, {}).items():
            mids = [sum(_band_edges("depth:" + b)) / 2 for b in cells]
            ys = [100 * (cells[b]["correct"] or 0.0) for b in cells]
            line = ax.plot(mids, ys, style, marker="o", ms=3, color=colours.get(m),
                           label=f"{m} ({transport})")
            colours.setdefault(m, line[0].get_color())
    ax.set_xlabel("GT depth, camera z (m); the corner line at the right end")
    ax.set_ylabel("correct (%)")
    ax.set_title("corner: solid path-traced, dashed direct light only", fontsize=9)
    ax.grid(alpha=0.3)
    if table["bands"]:
        ax.set_ylim(top=100.5)
        ax.legend(fontsize=6, loc="lower right")
    fig.suptitle(f"{title}: correct share and bias per material class, correct share per "
                 "depth band", fontsize=10)
    return write_figure(fig, path, dpi=90)


def write_material_error_maps(table: Mapping, out: str | Path, *, cache: bool = True
                              ) -> list[Path]:
    """Re-run (through the render cache) the ``materials`` point of each method and write its
    signed error map over the evaluated pixels, ``out/materials_error_<pattern>_<engine>.png``
    (:func:`experiments.evaluation.visualize.save_error_png`, +-2 px). Returns the paths."""
    import numpy as np

    from experiments.evaluation.visualize import save_error_png
    from experiments.harness import point as runner

    paths = []
    for m, params in table["params"].items():
        p = parameters.check_point(params)
        _, _, capture = runner.render_point(p, cache=cache)
        maps = runner.match_point(p, capture)
        gt, mask = regions.gt_arrays(capture, 0)
        gt = np.where(mask == 255, gt, np.nan)
        name = f"materials_error_{p['pattern']}_{p['engine']}.png"
        paths.append(save_error_png(Path(out) / name, maps[0], gt,
                                    title=f"{p['scene']}: {m}, estimate - GT (px)"))
    return paths


def write_materials_analysis(folder: str | Path, out: str | Path | None = None, *,
                             error_maps: bool = True) -> dict:
    """Read a materials sweep's rows from ``folder``, write ``materials.md``, ``materials.png``
    and (``error_maps``) one error map per method into ``out`` (default ``folder/analysis``);
    returns {"markdown", "figure", "table", "verdicts", "error_maps"}."""
    name, table, out = _analysis_inputs(
        folder, out, materials_table, lambda t: not t["classes"] and not t["bands"],
        "no finished point with material or depth-band regions; run a materials sweep "
        "(experiments/sweeps/materials.yaml) first")
    verdicts = materials_verdicts(table)
    maps = write_material_error_maps(table, out) if error_maps else []
    md = atomic_write_text(out / "materials.md", materials_markdown(
        table, verdicts, name, [p.name for p in maps]))
    fig = draw_materials(table, out / "materials.png", name)
    return {"markdown": md, "figure": fig, "table": table, "verdicts": verdicts,
            "error_maps": maps}

#: name -> the analysis that ``activestereo plot DIR --analysis NAME`` writes
ANALYSES = {"claims": write_claims_analysis, "offbaseline": write_offbaseline_analysis,
            "materials": write_materials_analysis}
