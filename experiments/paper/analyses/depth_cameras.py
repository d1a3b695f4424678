"""The depth-camera analyses: ``depth-error`` (``experiments/sweeps/depth-error.yaml``: depth
error against distance on a wall, beside the model users know for these cameras, RMS depth
error = z^2 x sub-pixel error / (focal px x baseline), its sub-pixel error fitted) and
``depth-cameras`` (``depth-cameras.yaml``: dots against single-shot SNB against passive
stereo, space-time over dot sequences, rising ambient light). Tables, one figure each."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from experiments.harness.lineplot import _finite, _hashable, _label, _ok_rows
from experiments.paper.analyses.common import _analysis_inputs
from sim.io import atomic_write_text

__all__ = ["depth_error_table", "depth_error_markdown", "draw_depth_error",
           "write_depth_error_analysis", "depth_cameras_table", "depth_cameras_markdown",
           "draw_depth_cameras", "write_depth_cameras_analysis", "MODEL_TOLERANCE"]

#: the model "holds" for a series when every distance's measured RMS is within this share of
#: the fitted model's
MODEL_TOLERANCE = 0.15


def _rig_name(p: Mapping) -> str:
    rig = p.get("rig")
    return "default rig" if rig is None else str(rig).removeprefix("preset:")


def _focal_baseline(p: Mapping) -> float:
    """f (px) x B (m) of the point's rig."""
    from experiments.harness.parameters import rig_of

    rig = rig_of(p)[0]
    return rig.left.f * rig.baseline


def _exposure_label(group: list[Mapping]) -> str:
    """"preset's fixed exposure", or "exposure = k z^2" when the exposures grow so."""
    given = [(e["z"], e["exposure"]) for e in group if e["exposure"] is not None]
    if not given:
        return "fixed exposure (the preset's)"
    ks = [x / (z * z) for z, x in given]
    if len({x for _, x in given}) == 1:
        return f"fixed exposure {given[0][1]:g}"
    return f"exposure = {sum(ks) / len(ks):.4g} z^2 (auto-exposure)"


def depth_error_table(rows: Sequence[Mapping]) -> dict:
    """The wall points grouped into series (rig, exposure rule), each distance with its
    scores and the fitted model. Returns {"series": [{"rig", "exposure", "f_b", "subpixel_px"
    (fitted), "entries": [{"z", "coverage", "bad_1", "rms_within_1", "depth_rms_m",
    "model_m", "ratio"}], "worst": max |ratio - 1|, "holds"}], "failed"}."""
    ok, failed = _ok_rows(rows)
    groups: dict[tuple, list] = {}
    params_of: dict[tuple, Mapping] = {}  # a point of each group (its rig gives f B)
    apart = ("wall_distance_m", "exposure", "rig")  # what varies along a series, its rig
    by_rig: dict[str, list] = {}
    for r in ok:
        by_rig.setdefault(_rig_name(r["params"]), []).append(r["params"])
    varying = {rig: [k for k in mine[0] if k not in apart  # the rest that varies per rig
                     and len({_hashable(p[k]) for p in mine}) > 1]
               for rig, mine in by_rig.items()}
    for r in ok:
        p = r["params"]
        z = p.get("wall_distance_m") or 1.5
        m = r["metrics"]["nonocc"]
        entry = {"z": float(z), "exposure": p.get("exposure"),
                 "coverage": _finite(m.get("coverage")), "bad_1": _finite(m.get("bad_1_0")),
                 "rms_within_1": _finite(m.get("rms_within_1")),
                 "depth_rms_m": _finite(m.get("depth_rms_within_1_m"))}
        rig = _rig_name(p)
        key = (rig, p.get("exposure") is None,
               tuple((k, _hashable(p[k])) for k in varying[rig]))
        groups.setdefault(key, []).append(entry)
        params_of.setdefault(key, p)
    split = {}
    for key, group in groups.items():  # given exposures that do not follow z^2: one series each
        ks = [e["exposure"] / e["z"] ** 2 for e in group if e["exposure"] is not None]
        if ks and max(ks) - min(ks) > 0.01 * max(ks):
            for e in group:
                split.setdefault((*key, e["exposure"]), []).append(e)
        else:
            split[(*key, None)] = group
    series = []
    for (rig, fixed, others, _exposure), group in split.items():
        group.sort(key=lambda e: e["z"])
        f_b = _focal_baseline(params_of[(rig, fixed, others)])
        implied = [e["depth_rms_m"] * f_b / e["z"] ** 2 for e in group
                   if e["depth_rms_m"] is not None]
        sigma = sum(implied) / len(implied) if implied else None  # relative least squares
        for e in group:
            e["model_m"] = None if sigma is None else e["z"] ** 2 * sigma / f_b
            e["ratio"] = (None if e["model_m"] in (None, 0) or e["depth_rms_m"] is None
                          else e["depth_rms_m"] / e["model_m"])
        ratios = [e["ratio"] for e in group if e["ratio"] is not None]
        worst = max((abs(x - 1) for x in ratios), default=None)
        setting = ", ".join(f"{k} {_label(v)}" for k, v in others)
        series.append({"rig": rig + (f" ({setting})" if setting else ""),
                       "exposure": _exposure_label(group), "f_b": f_b,
                       "subpixel_px": sigma, "entries": group, "worst": worst,
                       "holds": worst is not None and worst <= MODEL_TOLERANCE})
    series.sort(key=lambda s: (s["rig"], s["exposure"]))
    return {"series": series, "failed": failed}


def _text(lines: list[str], failed: int) -> str:
    """The Markdown of ``lines``, with the count of failed points left out."""
    if failed:
        lines.append(f"{failed} failed points were left out.")
    return "\n".join(lines) + "\n"


def _mm(v) -> str:
    return "-" if v is None else f"{1000 * v:.2f}"


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.1f}"


def depth_error_markdown(table: Mapping, name: str = "depth-error") -> str:
    """The tables and the verdict of each series."""
    lines = [f"# {name}: depth error against distance", "",
             "Depth RMS over the pixels matched within 1 px of the truth (`depth_rms_within_1_m`:"
             " the noise of the right matches; bad-1 counts the mismatches) on a fronto-parallel"
             " 0.8-albedo wall, beside the model RMS = z^2 x s / (f x B), with the sub-pixel "
             "error s fitted per series (the mean of RMS x f B / z^2). The model holds for a "
             f"series when every distance is within {MODEL_TOLERANCE:.0%} of it.", ""]
    for s in table["series"]:
        verdict = ("holds" if s["holds"] else "does not hold") if s["worst"] is not None \
            else "cannot be fitted"
        sub = "-" if s["subpixel_px"] is None else f"{s['subpixel_px']:.3f} px"
        worst = "-" if s["worst"] is None else f"{100 * s['worst']:.0f} %"
        lines += [f"## {s['rig']}, {s['exposure']}", "",
                  f"f x B = {s['f_b']:.2f} px m; fitted sub-pixel error {sub}; largest "
                  f"departure from the model {worst}: the model {verdict}.", "",
                  "| z (m) | coverage % | bad-1 % | rms within 1 px (px) | depth RMS (mm) | "
                  "model (mm) | measured / model |", "|---|---|---|---|---|---|---|"]
        for e in s["entries"]:
            ratio = "-" if e["ratio"] is None else f"{e['ratio']:.2f}"
            rms = "-" if e["rms_within_1"] is None else f"{e['rms_within_1']:.3f}"
            lines.append(f"| {e['z']:g} | {_pct(e['coverage'])} | {_pct(e['bad_1'])} | {rms} | "
                         f"{_mm(e['depth_rms_m'])} | {_mm(e['model_m'])} | {ratio} |")
        lines.append("")
    return _text(lines, table["failed"])


def draw_depth_error(table: Mapping, path: str | Path, title: str = "depth-error") -> Path:
    """Depth RMS (mm, log) against distance (m, log) per series with its fitted model, and the
    sub-pixel error (px) against distance."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from experiments.evaluation.visualize import write_figure

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10.5, 4.2), constrained_layout=True)
    for n, s in enumerate(table["series"]):
        colour = f"C{n}"
        label = f"{s['rig']}, {s['exposure'].split(' (')[0]}"
        pts = [(e["z"], e["depth_rms_m"]) for e in s["entries"] if e["depth_rms_m"]]
        ax.plot([z for z, _ in pts], [1000 * v for _, v in pts], "o", color=colour, ms=4,
                label=label)
        if s["subpixel_px"] is not None:
            zs = [s["entries"][0]["z"] * (s["entries"][-1]["z"] / s["entries"][0]["z"]) **
                  (i / 40) for i in range(41)]
            ax.plot(zs, [1000 * z * z * s["subpixel_px"] / s["f_b"] for z in zs], "-",
                    color=colour, lw=0.9, label=f"model, s = {s['subpixel_px']:.3f} px")
        sub = [(e["z"], e["rms_within_1"]) for e in s["entries"] if e["rms_within_1"]]
        ax2.plot([z for z, _ in sub], [v for _, v in sub], "o-", color=colour, ms=4,
                 label=label)
    ax.set_xscale("log")
    ax.set_yscale("log")
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter

    ax.xaxis.set_major_locator(FixedLocator([0.3, 0.5, 0.7, 1, 1.5, 2, 3]))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("distance z (m)")
    ax.set_ylabel("depth RMS within 1 px (mm)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=6)
    ax2.set_xlabel("distance z (m)")
    ax2.set_ylabel("disparity RMS within 1 px (px)")
    ax2.set_ylim(bottom=0)
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=6)
    fig.suptitle(f"{title}: RMS = z^2 s / (f B) against the measured depth error", fontsize=10)
    return write_figure(fig, path, dpi=90)


def _write_analysis(folder, out, analyse, markdown, draw, sweep: str, entries: str) -> dict:
    """Write the analysis ``analyse`` / ``markdown`` / ``draw`` of the sweep ``sweep``'s rows in
    ``folder``; ValueError when its table's ``entries`` are empty."""
    name, table, out = _analysis_inputs(
        folder, out, analyse, lambda t: not t[entries],
        f"no finished point; run the {sweep} sweep (experiments/sweeps/{sweep}.yaml) first")
    out.mkdir(parents=True, exist_ok=True)
    md = atomic_write_text(out / f"{name}.md", markdown(table, name))
    return {"markdown": md, "figure": draw(table, out / f"{name}.png", name), "table": table}


def write_depth_error_analysis(folder: str | Path, out: str | Path | None = None,
                               **_ignored) -> dict:
    """Read a depth-error sweep's rows from ``folder``, write ``NAME.md`` and ``NAME.png``
    into ``out`` (default ``folder/analysis``); returns {"markdown", "figure", "table"}."""
    return _write_analysis(folder, out, depth_error_table, depth_error_markdown,
                           draw_depth_error, "depth-error", "series")


# --------------------------------------------------------------------------------------------
# dots against stripes against passive
# --------------------------------------------------------------------------------------------

def _setup_name(r: Mapping) -> str:
    labels = r.get("labels") or {}
    if labels:
        return str(next(iter(labels.values())))
    p = r["params"]
    return f"{p['pattern']} {p['engine']}"


def depth_cameras_table(rows: Sequence[Mapping]) -> dict:
    """{"scenes": [...], "setups": [...], "cells": {scene: {setup: {"correct", "coverage",
    "bad_1", "depth_rms_m", "depth_rms_all_m", "frames", "engine", "pattern", "ambient"}}},
    "failed"} of a depth-cameras sweep (``nonocc`` scores)."""
    ok, failed = _ok_rows(rows)
    cells: dict[str, dict] = {}
    scenes, setups = [], []
    for r in ok:
        p = r["params"]
        scene, setup = str(p["scene"]), _setup_name(r)
        m = r["metrics"]["nonocc"]
        if scene not in scenes:
            scenes.append(scene)
        if setup not in setups:
            setups.append(setup)
        cells.setdefault(scene, {})[setup] = {
            "correct": _finite(m.get("correct")), "coverage": _finite(m.get("coverage")),
            "bad_1": _finite(m.get("bad_1_0")),
            "depth_rms_m": _finite(m.get("depth_rms_within_1_m")),
            "depth_rms_all_m": _finite(m.get("depth_rms_m")), "frames": int(p["wt"]),
            "engine": p["engine"], "pattern": p["pattern"], "ambient": p.get("ambient")}
    return {"scenes": scenes, "setups": setups, "cells": cells, "failed": failed}


def depth_cameras_markdown(table: Mapping, name: str = "depth-cameras") -> str:
    """One table per scene, and the comparisons a reader looks for."""
    lines = [f"# {name}: dots, stripes and passive stereo on a depth camera", "",
             "Scores over the non-occluded evaluated pixels. *correct*: estimated within 1 px "
             "(holes count as wrong); *depth RMS*: over the pixels within 1 px "
             "(`depth_rms_within_1_m`); *all*: over every estimate (`depth_rms_m`, mismatches "
             "included).", ""]
    for scene in table["scenes"]:
        lines += [f"## {scene}", "", "| setup | pattern | engine | frames | correct % | "
                  "coverage % | bad-1 % | depth RMS (mm) | all (mm) |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for setup in table["setups"]:
            c = table["cells"].get(scene, {}).get(setup)
            if c is None:
                continue
            pattern = c["pattern"] + ("" if c["ambient"] is None else f", ambient {c['ambient']:g}")
            lines.append(f"| {setup} | {pattern} | {c['engine']} | {c['frames']} | "
                         f"{_pct(c['correct'])} | {_pct(c['coverage'])} | {_pct(c['bad_1'])} | "
                         f"{_mm(c['depth_rms_m'])} | {_mm(c['depth_rms_all_m'])} |")
        lines.append("")
    return _text(lines, table["failed"])


def draw_depth_cameras(table: Mapping, path: str | Path, title: str = "depth-cameras") -> Path:
    """Correct share (%) per setup, one group of bars per scene."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from experiments.evaluation.visualize import write_figure

    setups, scenes = table["setups"], table["scenes"]
    size = min(12.0, max(6.0, 0.3 * len(setups) * len(scenes) + 2))
    fig, ax = plt.subplots(figsize=(size, 4.4), constrained_layout=True)
    width = 0.8 / max(len(scenes), 1)
    for j, scene in enumerate(scenes):
        xs = [i + (j - (len(scenes) - 1) / 2) * width for i in range(len(setups))]
        ys = [100 * ((table["cells"].get(scene, {}).get(s) or {}).get("correct") or 0)
              for s in setups]
        ax.bar(xs, ys, width=width * 0.95, label=scene)
    ax.set_xticks(range(len(setups)))
    ax.set_xticklabels(setups, rotation=35, ha="right", fontsize=8)
    ax.set_ylabel("correct (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    ax.set_title(f"{title}: correct share per setup (one frame unless space-time)",
                 fontsize=10)
    return write_figure(fig, path, dpi=90)


def write_depth_cameras_analysis(folder: str | Path, out: str | Path | None = None,
                                 **_ignored) -> dict:
    """Read a depth-cameras sweep's rows from ``folder``, write ``NAME.md`` and ``NAME.png``
    into ``out`` (default ``folder/analysis``); returns {"markdown", "figure", "table"}."""
    return _write_analysis(folder, out, depth_cameras_table, depth_cameras_markdown,
                           draw_depth_cameras, "depth-cameras", "scenes")
