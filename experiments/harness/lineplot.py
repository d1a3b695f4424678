"""Line plots of a sweep's rows: a metric of one region against a parameter, one line per hue, one
panel per facet, titled with the settings every plotted row shares (activestereo plot)."""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

__all__ = ["parse_axis", "axis_value", "is_fraction", "line_series", "draw_lines"]

_AXIS = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")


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
    """Whether ``metric`` is a rate in [0, 1] (shown in percent): a registered fraction."""
    from experiments.evaluation.registry import metric as metric_info

    try:
        return metric_info(metric).percent
    except KeyError:
        return False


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
