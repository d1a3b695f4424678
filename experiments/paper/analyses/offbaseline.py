"""The off-baseline analysis (experiments/sweeps/offbaseline.yaml): where a projector moved or
rolled off the baseline breaks the single-shot pattern, per placement and scene."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from experiments.harness.lineplot import _finite, _hashable, _label, _ok_rows
from experiments.paper import claims as paper_claims
from experiments.paper.analyses.claims import _pct
from experiments.paper.analyses.common import _analysis_inputs
from sim.io import atomic_write_text

__all__ = ["offbaseline_table", "breaks", "offbaseline_markdown", "draw_offbaseline",
           "write_offbaseline_analysis", "OFFBASELINE_FAIL"]

#: the single-shot pattern "breaks" below this share of correct pixels (a point of 98 %
#: on the baseline losing more than the report's OFFBASELINE_DROP lands here too)
OFFBASELINE_FAIL = 0.90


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
    least ``paper_claims.OFFBASELINE_DROP`` against the same point on the baseline, or falls below
    :data:`OFFBASELINE_FAIL` where the baseline point is above it."""
    c, ref, drop = entry["correct"], entry["reference"], entry["drop"]
    if c is None or ref is None:
        return False
    return drop >= paper_claims.OFFBASELINE_DROP or (c < OFFBASELINE_FAIL <= ref)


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
             f"{100 * paper_claims.OFFBASELINE_DROP:g} points of correct pixels (the paper's "
             "claim, `experiments/paper/claims.py`) against the same point with the projector "
             f"on the baseline (offset 0, roll 0), or falls below {OFFBASELINE_FAIL:.0%} where "
             f"that point is above it. Points below {OFFBASELINE_FAIL:.0%} on the baseline too "
             "fail for another reason (the surface, the bands), not the placement.", "",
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
                     f"within {100 * paper_claims.OFFBASELINE_DROP:g} points and stays above "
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
