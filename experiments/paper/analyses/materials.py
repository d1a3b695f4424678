"""The materials analysis (``experiments/sweeps/materials.yaml``): which failures come from
interreflection, gloss and transmission. Tables of correct share, coverage and bias per
material class and depth band, one paragraph per failure kind, a figure, and one error map
per method (re-rendered through the render cache)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from experiments.evaluation import regions
from experiments.harness import parameters
from experiments.harness.lineplot import _finite, _ok_rows
from experiments.paper.analyses.claims import _pct
from experiments.paper.analyses.common import _analysis_inputs
from experiments.paper.figures import pattern_label
from sim.io import atomic_write_text

__all__ = ["materials_table", "materials_verdicts", "materials_markdown", "draw_materials",
           "write_material_error_maps", "write_materials_analysis", "MATERIALS_DROP"]




#: a failure kind "costs" a method when it loses at least this share of correct pixels
#: (points / 100) against its reference: the direct-light control (interreflection) or the
#: matte (diffuse) surfaces of the same render (gloss, transmission)
MATERIALS_DROP = 0.05
GLOSSY_CLASSES = ("roughplastic", "roughconductor", "principled")
TRANSMISSIVE_CLASSES = ("dielectric", "thindielectric")
_SCORES = ("correct", "coverage", "bias", "n_evaluated")


def _material_method(params: Mapping) -> str:
    label = pattern_label(params["pattern"])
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

