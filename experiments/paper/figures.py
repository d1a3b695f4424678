"""The reproduction's summary figures, drawn from the files and numbers in ``table1.json``.

Fig. 9 (disparity maps beside their GT) and Table I as curves. Each function reads what
:mod:`experiments.paper.reproduce` wrote under ``out`` and returns the figure's path relative to
``out``; :mod:`experiments.paper.report` calls them while it assembles the report.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from experiments.evaluation import visualize
from experiments.evaluation.metrics import correct_fraction
from sim.dataset import DISP_LEFT, MASK_LEFT, frame_file
from sim.io import read_pfm, read_png

__all__ = ["FIG9_ROWS", "FIG9_WT_VALUES", "pattern_label", "draw_fig9", "draw_table1_plot"]

#: How the paper names each pattern family in its tables and figures.
def pattern_label(family: str) -> str:
    """How figures and tables name a pattern family: its registered label ("SNB", "RAND",
    "GRAY"), else the name itself."""
    from sim.patterns import FAMILIES

    return FAMILIES[family].label if family in FAMILIES else family

# Fig. 9's rows: (section of Table I, {pattern: w_t}). The first two compare the patterns at
# w_t = 3, the last shows the dynamic scene at the paper's windows (SNB 3, RAND 5, GRAY 7).
FIG9_ROWS: tuple[tuple[str, Mapping[str, int]], ...] = (
    ("static", {"snb": 3, "random": 3, "gray": 3}),
    ("dynamic", {"snb": 3, "random": 3, "gray": 3}),
    ("dynamic", {"snb": 3, "random": 5, "gray": 7}),
)
# The frame of a dynamic row is the last scored frame of SNB's map at this w_t.
_FIG9_FRAME_WT = 3
# Every temporal window Fig. 9 reads.
FIG9_WT_VALUES: tuple[int, ...] = tuple(sorted(
    {wt for _, windows in FIG9_ROWS for wt in windows.values()} | {_FIG9_FRAME_WT}))


def draw_fig9(out: Path, table: Mapping, disparity_range: tuple[float, float]) -> str:
    """Fig. 9: SNB / RAND / GRAY disparity at w_t = 3, static and dynamic, and the dynamic
    scene at the paper's windows (SNB 3, RAND 5, GRAY 7), each row beside its GT.

    ``disparity_range`` (px) fixes the colour scale. Returns "figures/fig9.png".
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vmin, vmax = disparity_range
    fig, axes = plt.subplots(len(FIG9_ROWS), 4, figsize=(16, 3.2 * len(FIG9_ROWS)),
                             constrained_layout=True)
    for row, (section, windows) in enumerate(FIG9_ROWS):
        cells = table[section]
        first = cells["snb"][str(_FIG9_FRAME_WT)]
        ds = out / first["dataset"]
        frame = None if section == "static" else max(int(f) for f in first["frames"])
        gt = read_pfm(ds / frame_file(DISP_LEFT, frame))
        mask = read_png(ds / frame_file(MASK_LEFT, frame))
        panels = [("GT, evaluated mask",
                   np.where(np.isfinite(gt) & (mask == 255), gt, np.nan))]
        for p, wt in windows.items():
            c = cells[p][str(wt)]
            path = c["map"] if frame is None else c["frames"][str(frame)]["map"]
            panels.append((f"{pattern_label(p)}, w_t={wt}", read_pfm(out / path)))
        for ax, (title, d) in zip(axes[row], panels, strict=True):
            d = np.where(np.isfinite(d), d, np.nan)
            ax.imshow(visualize.colorize_disparity(d, vmin=vmin, vmax=vmax))
            ax.set_title(f"{section}" + ("" if frame is None else f" frame {frame}") + f": {title}")
            ax.axis("off")
    sm = plt.cm.ScalarMappable(cmap="turbo", norm=plt.Normalize(vmin, vmax))
    fig.colorbar(sm, ax=axes, shrink=0.8, label="disparity (px); black = no estimate")
    visualize.write_figure(fig, out / "figures/fig9.png", dpi=80)
    return "figures/fig9.png"


def draw_table1_plot(out: Path, table: Mapping) -> str:
    """Table I as curves: correct share (%) and RMS (px) against w_t, static and dynamic
    (the patterns a partial run has). Returns "figures/table1.png".
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), constrained_layout=True)
    wts = [int(w) for w in table["meta"]["wt"]]
    for p in table["meta"]["patterns"]:  # a pattern missing from a section is left out
        label = pattern_label(p)
        if p in table["static"]:
            s = [table["static"][p][str(w)] for w in wts]
            axes[0].plot(wts, [correct_fraction(c) * 100 for c in s], "o-", label=label)
            axes[1].plot(wts, [c["rms"] for c in s], "o-", label=label)
        if p in table["dynamic"]:
            d = [table["dynamic"][p][str(w)] for w in wts]
            axes[2].plot(wts, [correct_fraction(c) * 100 for c in d], "o-", label=label)
    axes[0].set_title("static: evaluated pixels within 1 px (%)")
    axes[1].set_title("static: RMS error of estimates (px)")
    axes[1].set_yscale("log")
    axes[2].set_title("dynamic: evaluated pixels within 1 px (%)")
    for ax in axes:
        ax.set_xlabel("temporal window w_t (frames)")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[1]:  # nothing to label when every stage failed
            ax.legend()
    visualize.write_figure(fig, out / "figures/table1.png", dpi=80)
    return "figures/table1.png"
