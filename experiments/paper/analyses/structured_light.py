"""The structured-light analysis (``experiments/sweeps/structured-light.yaml``): which code wins
for how many frames, and Gupta et al.'s two claims (CVPR 2011) decided from the numbers:
conventional Gray codes fail under long-range interreflection where XOR codes hold, and codes
with a large minimum stripe width hold under defocus. Tables per setup, a frames-against-
accuracy figure, one paragraph per claim."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from experiments.harness.lineplot import _finite, _ok_rows
from experiments.paper.analyses.common import _analysis_inputs
from sim.io import atomic_write_text

__all__ = ["structured_light_table", "structured_light_verdicts", "structured_light_markdown",
           "draw_structured_light", "write_structured_light_analysis", "GUPTA_DROP",
           "BINARY_CODES"]

#: a code "fails" under an effect when it loses at least this share of exactly decoded
#: stripes (points / 100) against its reference (direct light; the default projector PSF)
GUPTA_DROP = 0.05
#: the decoded binary codes the claims compare, with their labels
BINARY_CODES = {"gray-complementary": "GRAY+INV", "xor-04": "XOR-04", "xor-02": "XOR-02"}
_LABELS = {"snb": "SNB", "random": "RAND", "gray": "GRAY", **BINARY_CODES,
           "snb-complementary": "SNB+INV", "phase-shift": "PS"}


def _scene_name(scene: str) -> str:
    """A built-in scene's name, a scene file's stem."""
    return Path(scene).stem if scene.endswith((".yaml", ".yml")) else scene


def _setup(p: Mapping) -> str:
    psf = p.get("projector_psf")
    name = f"{_scene_name(p['scene'])} ({p['transport']})"
    return name if psf is None else f"{name}, projector PSF {psf:g} px"


def _method(p: Mapping) -> str:
    label = _LABELS.get(p["pattern"], p["pattern"])
    if p["engine"].startswith("decode-"):
        steps = (p.get("pattern_options") or {}).get("steps")
        label = f"{label}-{steps}" if steps else label
        return f"{label} {p['engine']}"
    return f"{label} w_t={p['wt']} {p['engine']}"


def _frames(p: Mapping) -> int:
    """The frames the point's method uses: w_t for stereo, the whole set for a decoder."""
    if not p["engine"].startswith("decode-"):
        return int(p["wt"])
    from experiments.harness.parameters import rig_of
    from experiments.harness.point import patterns_for_rig

    return patterns_for_rig(p["pattern"], rig_of(p)[0], stripe_px=p["stripe_px"],
                            options=p.get("pattern_options")).n_frames


def min_stripe_width(p: Mapping) -> int:
    """The narrowest stripe (in code stripes) of the binary planes a decoder point projects."""
    from experiments.harness.parameters import rig_of
    from experiments.harness.point import patterns_for_rig

    ps = patterns_for_rig(p["pattern"], rig_of(p)[0], stripe_px=p["stripe_px"],
                          options=p.get("pattern_options"))
    widest = ps.images.shape[2]
    for i in ps.params["decode"]["columns"]["planes"]:
        row = ps.images[i, 0]
        edges = np.flatnonzero(np.diff(row)) + 1
        runs = np.diff(edges)  # the inner runs: the image's ends cut the outer ones
        if runs.size:
            widest = min(widest, int(runs.min()))
    return widest // ps.stripe_px


def structured_light_table(rows: Sequence[Mapping]) -> dict:
    """``cells`` {setup: {method: {"frames", "correct", "coverage" (the engines' nonocc
    scores, fractions), "stripe_exact", "within_1", "rms" (the left view's columns
    against the exact ones, nonocc; None for stereo)}}}, ``setups`` and ``methods`` in row
    order, ``params`` {method: params} (of the first row), ``failed`` (count)."""
    ok, failed = _ok_rows(rows)
    cells: dict[str, dict] = {}
    setups, methods, params = [], [], {}
    frames_of: dict[str, int] = {}
    for r in ok:
        p = r["params"]
        s, m = _setup(p), _method(p)
        if s not in cells:
            setups.append(s)
            cells[s] = {}
        if m not in params:
            methods.append(m)
            params[m] = p
            frames_of[m] = _frames(p)
        nonocc = (r.get("metrics") or {}).get("nonocc") or {}
        corr = (r.get("correspondence") or {}).get("nonocc") or {}
        cells[s][m] = {"frames": frames_of[m], "correct": _finite(nonocc.get("correct")),
                       "coverage": _finite(nonocc.get("coverage")),
                       "stripe_exact": _finite(corr.get("stripe_exact")),
                       "stripe_correct": _finite(corr.get("stripe_correct")),
                       "within_1": _finite(corr.get("within_1")),
                       "rms": _finite(corr.get("rms"))}
    return {"cells": cells, "setups": setups, "methods": methods, "params": params,
            "failed": failed}


def _stripes(table: Mapping, setup: str, code: str, key: str = "stripe_exact"
             ) -> float | None:
    cell = table["cells"].get(setup, {}).get(f"{BINARY_CODES[code]} decode-stereo")
    return None if cell is None else cell[key]


def structured_light_verdicts(table: Mapping) -> dict:
    """{"interreflection": ..., "defocus": ...}: each {"holds": True / False / None
    (undecided: a setup is missing), "numbers": ..., "rule": text}."""
    setups = table["setups"]
    inter: dict = {"rule": f"on a scene rendered both ways, GRAY+INV loses >= "
                           f"{100 * GUPTA_DROP:g} points of exactly decoded stripes under "
                           "path-traced light against direct light, and XOR-02 and XOR-04 each "
                           "lose less; the claim holds where some scene shows it",
                   "holds": None, "numbers": {}, "by_scene": {}}
    for path in (s for s in setups if s.endswith(" (path)")):
        scene = path[:-len(" (path)")]
        direct = f"{scene} (direct)"
        if direct not in setups:
            continue
        drops = {}
        for code, label in BINARY_CODES.items():
            a, b = _stripes(table, direct, code), _stripes(table, path, code)
            if a is not None and b is not None:
                drops[label] = {"direct": a, "path": b, "drop": a - b}
        if len(drops) == 3:
            inter["numbers"][scene] = drops
            inter["by_scene"][scene] = bool(drops["GRAY+INV"]["drop"] >= GUPTA_DROP
                                            and drops["XOR-02"]["drop"] < GUPTA_DROP
                                            and drops["XOR-04"]["drop"] < GUPTA_DROP)
    if inter["by_scene"]:
        inter["holds"] = any(inter["by_scene"].values())
    defocus: dict = {"rule": "at the strongest projector defocus, the code of the widest "
                             "narrowest stripe loses less than "
                             f"{100 * GUPTA_DROP:g} points of exactly decoded stripes against "
                             "the default PSF while a code of narrower stripes loses more, and "
                             "the losses do not grow with the narrowest stripe's width",
                     "holds": None, "numbers": {}}
    base = next((s for s in setups if s == "table (direct)"), None)
    blurred = sorted((s for s in setups if s.startswith("table (direct), projector PSF")),
                     key=lambda s: float(s.split("PSF ")[1].split(" ")[0]))
    if base and blurred:
        widths = {BINARY_CODES[c]: min_stripe_width(table["params"][f"{BINARY_CODES[c]} "
                                                                     "decode-stereo"])
                  for c in BINARY_CODES if f"{BINARY_CODES[c]} decode-stereo" in table["params"]}
        levels, of_decoded = {}, {}
        for s in [base, *blurred]:
            levels[s] = {BINARY_CODES[c]: _stripes(table, s, c) for c in BINARY_CODES}
            of_decoded[s] = {BINARY_CODES[c]: _stripes(table, s, c, "stripe_correct")
                             for c in BINARY_CODES}
        worst = blurred[-1]
        losses = {k: levels[base][k] - levels[worst][k] for k in widths
                  if levels[base][k] is not None and levels[worst][k] is not None}
        defocus["numbers"] = {"min_stripe_width": widths, "stripes": levels,
                              "stripes_of_decoded": of_decoded,
                              "loss_at_strongest": losses, "strongest": worst}
        if len(losses) == len(widths) >= 2:
            order = sorted(losses, key=lambda k: (widths[k], -losses[k]))
            widest = max(widths.values())
            wide = [k for k in losses if widths[k] == widest]
            narrow = [k for k in losses if widths[k] < widest]
            monotone = all(losses[a] >= losses[b] - 1e-9 for a, b in zip(order, order[1:],
                                                                          strict=False)
                           if widths[a] < widths[b])
            defocus["holds"] = bool(all(losses[k] < GUPTA_DROP for k in wide)
                                    and any(losses[k] >= GUPTA_DROP for k in narrow)
                                    and monotone)
            defocus["ordered"] = bool(monotone and any(losses[k] > max(losses[j] for j in wide)
                                                       for k in narrow))
    return {"interreflection": inter, "defocus": defocus}


def _pct(v) -> str:
    return "n/a" if v is None else f"{100 * v:.1f}"


def _verdict(holds) -> str:
    return {True: "**holds**", False: "**does not hold here**", None: "undecided"}[holds]


def structured_light_markdown(table: Mapping, verdicts: Mapping, title: str) -> str:
    """The analysis as Markdown: the claims, then one table per setup."""
    lines = [f"# {title}: which code wins for how many frames", "",
             "Correct = evaluated pixels (non-occluded and lit) with a disparity within 1 px "
             "(holes wrong), as the engines are scored; for the decoders also the left view's "
             "decoded projector columns against the exact ones (nonocc): stripes = lit pixels "
             "whose stripe is decoded exactly (undecoded ones count as wrong), <=1 px = lit "
             "pixels within 1 projector px, RMS in projector px. Binary codes report stripe "
             "centres (4-px stripes), so their disparity is within a stripe, not within 1 px.",
             ""]
    inter, defocus = verdicts["interreflection"], verdicts["defocus"]
    lines += ["## Gupta et al.'s claims", "",
              f"- *Conventional Gray codes fail under long-range interreflection where XOR codes "
              f"hold*: {_verdict(inter['holds'])} ({inter['rule']})."]
    for scene, drops in inter["numbers"].items():
        shows = "shows it" if inter["by_scene"][scene] else "does not show it"
        lines.append(f"  - `{scene}` {shows}: " + "; ".join(
            f"{label} {_pct(n['direct'])}% direct, {_pct(n['path'])}% path-traced "
            f"({100 * n['drop']:+.1f} points)" for label, n in drops.items()))
    if inter["holds"] is None:
        lines.append("  - no scene of this sweep is rendered both ways with the three codes")
    lines.append(f"- *Codes with a large minimum stripe width hold under defocus*: "
                 f"{_verdict(defocus['holds'])} ({defocus['rule']}).")
    if defocus["holds"] is None:
        lines.append("  - this sweep has no projector-defocus range on `table`")
    nums = defocus["numbers"]
    if nums:
        for label, width in nums["min_stripe_width"].items():
            series = ", ".join(f"{_pct(v[label])}%" for v in nums["stripes"].values())
            decoded = ", ".join(f"{_pct(v[label])}%"
                                for v in nums["stripes_of_decoded"].values())
            lines.append(f"  - {label} (narrowest stripe {width} code stripe"
                         f"{'s' if width != 1 else ''}): stripes exact {series} of the lit "
                         f"pixels ({decoded} of those it decodes), from the default PSF to the "
                         "strongest")
        if "ordered" in defocus:
            lines.append(f"  - the losses {'are' if defocus['ordered'] else 'are not'} ordered "
                         "by the narrowest stripe (the narrower, the more lost), the claim's "
                         "relative form")
    lines.append("")
    for s in table["setups"]:
        lines += [f"## {s}", "", "| method | frames | correct % | coverage % | stripes % | "
                  "<=1 px % | RMS px |", "|---|---:|---:|---:|---:|---:|---:|"]
        for m in table["methods"]:
            c = table["cells"][s].get(m)
            if c is None:
                continue
            rms = "" if c["rms"] is None else f"{c['rms']:.3f}"
            stripes = "" if c["stripe_exact"] is None else _pct(c["stripe_exact"])
            within = "" if c["within_1"] is None else _pct(c["within_1"])
            lines.append(f"| {m} | {c['frames']} | {_pct(c['correct'])} | "
                         f"{_pct(c['coverage'])} | {stripes} | {within} | {rms} |")
        lines.append("")
    if table["failed"]:
        lines += [f"{table['failed']} point(s) failed and are left out.", ""]
    return "\n".join(lines)


def draw_structured_light(table: Mapping, path: str | Path, title: str) -> Path:
    """Correct (%) against frames, one panel per setup without extra defocus: space-time
    stereo as lines over w_t, decoders as markers at their set's size."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from experiments.evaluation.visualize import write_figure

    setups = [s for s in table["setups"] if "PSF" not in s] or table["setups"]
    fig, axes = plt.subplots(1, len(setups), figsize=(4.6 * len(setups), 4.4),
                             constrained_layout=True, squeeze=False)
    for ax, s in zip(axes[0], setups, strict=True):
        cells = table["cells"][s]
        lines: dict[str, list] = {}
        for m, c in cells.items():
            if " w_t=" in m:
                lines.setdefault(m.split(" w_t=")[0], []).append((c["frames"], c["correct"]))
        for name, pts in lines.items():
            pts.sort()
            ax.plot([f for f, _ in pts], [100 * (v or 0) for _, v in pts], marker="o", ms=3,
                    label=f"{name} space-time")
        for m, c in cells.items():
            if "decode-" in m:
                ax.plot(c["frames"], 100 * (c["correct"] or 0),
                        marker="s" if "stereo" in m else "^", ms=5, ls="none", label=m)
        ax.set_xlabel("frames")
        ax.set_ylabel("correct (%)")
        ax.set_title(s, fontsize=9)
        ax.set_ylim(0, 101)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=6, loc="lower right", ncol=2)
    fig.suptitle(f"{title}: correct share against the frames each code uses", fontsize=10)
    return write_figure(fig, path, dpi=90)


def write_structured_light_analysis(folder: str | Path, out: str | Path | None = None,
                                    **_ignored) -> dict:
    """Read a structured-light sweep's rows from ``folder``, write ``structured-light.md`` and
    ``structured-light.png`` into ``out`` (default ``folder/analysis``); returns
    {"markdown", "figure", "table", "verdicts"}."""
    name, table, out = _analysis_inputs(
        folder, out, structured_light_table, lambda t: not t["cells"],
        "no finished point; run the structured-light sweep "
        "(experiments/sweeps/structured-light.yaml) first")
    verdicts = structured_light_verdicts(table)
    out.mkdir(parents=True, exist_ok=True)
    md = atomic_write_text(out / f"{name}.md", structured_light_markdown(table, verdicts, name))
    fig = draw_structured_light(table, out / f"{name}.png", name)
    return {"markdown": md, "figure": fig, "table": table, "verdicts": verdicts}
