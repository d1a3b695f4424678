"""The lab sweeps: how the window size and matching cost, or the temporal window, change
coverage and errors (``activestereo lab sweep window|temporal``), run on the harness.

Each setting is a dataset point of :mod:`experiments.harness` (``dataset``: a folder written by
``activestereo render``, or a MiddEval3-style folder) checked before any work, matched and
scored by :func:`experiments.harness.point.run_point` in this process, its time one call after
a warm-up call with the same settings (the first call of a numba kernel compiles it or loads it
from the cache). ``window_sweep`` runs block stereo on one frame for every square window and
cost; ``temporal_sweep`` runs space-time stereo on the first w_t frames for every w_t. Each
returns a :class:`Sweep` (one row per setting with its time and the summary metrics of the
registry, and its disparity maps); :func:`write_sweep` writes one or several sweeps (several
datasets, e.g. two patterns, overlaid on one plot) as ``<name>.csv``, ``<name>.png`` (coverage
and bad-1 against the setting, titled with the datasets and the fixed settings) and
``<name>_maps.png`` (the ground truth and the coloured disparity map of every setting).
"""

from __future__ import annotations

import csv
import io
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from experiments.evaluation.registry import summary_keys
from experiments.evaluation.visualize import colorize_disparity, write_figure
from experiments.harness.executors import SerialExecutor
from experiments.harness.plan import PointAPI, plan_points
from experiments.harness.point import run_point
from experiments.harness.pointfile import SweepConfig
from sim.dataset import load_dataset
from sim.io import atomic_write_text

__all__ = ["Sweep", "window_sweep", "temporal_sweep", "sweep_title", "write_sweep", "COLUMNS"]

#: the metrics of a lab sweep's rows: the registry's summary metrics at 1 and 2 px
COLUMNS = summary_keys((1.0, 2.0), depth=False)
LR_TOLERANCE = 1.0  # px, the engines' default


@dataclass
class Sweep:
    """One sweep of one dataset: ``kind`` ("window" or "temporal"), ``x`` (the row key
    that varies: "window" or "wt"), ``dataset`` (the folder's name), ``settings`` (the fixed
    settings, in words), ``rows`` (one dict per setting: dataset, cost, the x value, ms and
    the :data:`COLUMNS` of the evaluated mask: rates as fractions, errors in px), ``maps``
    ((cost, x) -> float32 (H, W) left disparity, px, NaN = none), ``gt`` (the GT disparity of
    the scored frame, px, NaN = unknown) and ``max_disp``."""

    kind: str
    x: str
    dataset: str
    settings: str
    rows: list[dict] = field(default_factory=list)
    maps: dict = field(default_factory=dict)
    gt: np.ndarray | None = None
    max_disp: int = 64


def _load(dataset, frames: int | None):
    if hasattr(dataset, "left"):  # an already loaded sim.dataset.Dataset
        return dataset
    return load_dataset(dataset, frames=frames, require_gt=True)


def _max_disp(ds, max_disp: int | None) -> int:
    nd = int(max_disp or ds.ndisp or 64)
    width = ds.shape[1]
    if nd >= width:
        raise ValueError(f"{ds.path}: max_disp {nd} is not less than the image width {width}; "
                         f"pass max_disp {width - 1} or less")
    return nd


def _name(ds) -> str:
    return Path(str(getattr(ds, "path", "dataset"))).name


def _run(ds, sweep: Sweep, grid: dict, fixed: dict, label) -> Sweep:
    """Run the grid of dataset points of ``ds`` in this process (each timed after a warm-up
    call) into ``sweep``: a row and a map per point that works, a "skipped" line on stderr for
    one the engine refuses (a census window over 64 bits); ValueError when none is left."""
    maps: dict[str, dict] = {}

    def run(params: dict) -> dict:
        return run_point(params, warm_up=True, maps=maps.setdefault(repr(params), {}))

    from experiments.harness.parameters import PARAMETERS, check_point, point_key

    api = PointAPI(check_point, point_key, run, tuple(PARAMETERS))
    config = SweepConfig(f"lab {sweep.kind} sweep", "", {"dataset": str(ds.path), **fixed},
                         (grid,), (), source=f"lab sweep of {ds.path}")
    points = plan_points(config, api)
    for point, row in SerialExecutor().map_unordered(api.run, points):
        cost, x = label(point.params)
        if row["status"] != "ok":
            print(f"skipped {cost} {x}: {row['error']}", file=sys.stderr)
            continue
        scores = row["metrics"]["nonocc"]
        sweep.rows.append({"dataset": sweep.dataset, "cost": cost, sweep.x: x,
                           "ms": 1000.0 * row["timing"]["match_s"],
                           **{k: scores[k] for k in COLUMNS}})
        sweep.maps[(cost, x)] = maps[repr(point.params)][row["frames"][0]]
    if not sweep.rows:
        raise ValueError(f"{ds.path}: every setting was refused (see above); pass smaller "
                         "windows or other costs")
    return sweep


def window_sweep(dataset, windows: Sequence[int] = (3, 5, 7, 9, 11, 15),
                 costs: Sequence[str] = ("sad", "ssd", "zncc", "census"), *,
                 max_disp: int | None = None, frame: int = 0) -> Sweep:
    """Block stereo (L/R check 1 px, sub-pixel) on frame ``frame`` of ``dataset`` (a
    folder or a loaded Dataset) for every square window (px) and cost.

    Returns a :class:`Sweep` with one row and one map per (cost, window). Combinations an
    engine refuses (a census window over 64 bits) are skipped with a notice on stderr;
    ValueError when none is left or for a frame the dataset does not have.
    """
    ds = _load(dataset, frame + 1)
    if not 0 <= frame < ds.n_frames:
        raise ValueError(f"{ds.path}: no frame {frame} (it has {ds.n_frames}); pass a frame "
                         f"0..{ds.n_frames - 1}")
    nd = _max_disp(ds, max_disp)
    sweep = Sweep("window", "window", _name(ds),
                  f"block stereo, L/R check {LR_TOLERANCE:g} px, sub-pixel, {nd} disparities, "
                  f"frame {frame}", gt=ds.gt_for_frame(frame)[0], max_disp=nd)
    return _run(ds, sweep, {"cost": list(costs), "window": [[w, w] for w in windows]},
                {"engine": "bm", "wt": 1, "start": frame, "max_disp": nd,
                 "lr_tolerance": LR_TOLERANCE},
                lambda p: (p["cost"], p["window"][0]))


def temporal_sweep(dataset, wt: Sequence[int] = (1, 2, 3, 4, 5, 6, 7),
                   window: tuple[int, int] = (5, 3), *, costs: Sequence[str] = ("sad",),
                   max_disp: int | None = None) -> Sweep:
    """Space-time stereo (window wx x wy x w_t, L/R check 1 px, sub-pixel) on frames
    0 .. w_t - 1 of ``dataset``, for every temporal window w_t of ``wt`` (frames) and cost;
    scored against frame 0's GT (a dataset with GT per frame: against the GT of every frame
    from w_t - 1 on, each map over its trailing w_t frames, pooled).

    Returns a :class:`Sweep` with one row and one map per (cost, w_t). ValueError when the
    dataset has fewer frames than the largest w_t (the sweep would stop early).
    """
    wt = sorted({int(w) for w in wt})
    if not wt or wt[0] < 1:
        raise ValueError(f"wt must be temporal windows >= 1 frame, got {wt!r}")
    ds = _load(dataset, None)
    if ds.n_frames < wt[-1]:
        raise ValueError(f"{ds.path}: a temporal window of up to {wt[-1]} frames needs "
                         f"{wt[-1]} frames, but the dataset has {ds.n_frames}; pass windows "
                         f"of {ds.n_frames} frames or less, or render the dataset with more "
                         f"frames (activestereo render ... --frames {wt[-1]})")
    nd = _max_disp(ds, max_disp)
    wx, wy = window
    sweep = Sweep("temporal", "wt", _name(ds),
                  f"space-time stereo {'/'.join(costs)} {wx}x{wy}xw_t, L/R check "
                  f"{LR_TOLERANCE:g} px, sub-pixel, {nd} disparities, frames 0..w_t-1",
                  gt=ds.gt_for_frame(0)[0], max_disp=nd)
    return _run(ds, sweep, {"cost": list(costs), "wt": wt},
                {"engine": "spacetime", "window": [wx, wy], "max_disp": nd,
                 "lr_tolerance": LR_TOLERANCE},
                lambda p: (p["cost"], p["wt"]))


def sweep_title(sweeps: Sequence[Sweep]) -> str:
    """The plots' title: the sweep, every dataset and the fixed settings of each."""
    kind = sweeps[0].kind
    settings = list(dict.fromkeys(s.settings for s in sweeps))
    names = ", ".join(s.dataset for s in sweeps)
    if len(settings) == 1:
        return f"{kind} sweep on {names}: {settings[0]}"
    return f"{kind} sweep: " + "; ".join(f"{s.dataset}: {s.settings}" for s in sweeps)


_LINESTYLES = ("-", "--", ":", "-.")


def _plot_curves(sweeps: Sequence[Sweep], title: str):
    from matplotlib.figure import Figure

    x = sweeps[0].x
    fig = Figure(figsize=(11, 4.4), constrained_layout=True)
    axes = fig.subplots(1, 2)
    costs = list(dict.fromkeys(r["cost"] for s in sweeps for r in s.rows))
    colours = {c: f"C{i}" for i, c in enumerate(costs)}
    for k, sweep in enumerate(sweeps):
        style = _LINESTYLES[k % len(_LINESTYLES)]
        for cost in costs:
            sel = [r for r in sweep.rows if r["cost"] == cost]
            if not sel:
                continue
            label = cost if len(sweeps) == 1 else f"{cost} ({sweep.dataset})"
            xs = [r[x] for r in sel]
            axes[0].plot(xs, [100 * r["coverage"] for r in sel], marker="o", ls=style,
                         color=colours[cost], label=label)
            axes[1].plot(xs, [100 * r["bad_1_0"] for r in sel], marker="o", ls=style,
                         color=colours[cost], label=label)
    axes[0].set_ylabel("coverage (% of evaluated pixels)")
    axes[1].set_ylabel("bad 1.0 px (% of estimates)")
    for ax in axes:
        ax.set_xlabel("window (px)" if x == "window" else "temporal window w_t (frames)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=9, wrap=True)
    return fig


def _plot_maps(sweeps: Sequence[Sweep], title: str):
    """Rows = (dataset, cost), columns = the ground truth then every setting."""
    from matplotlib.figure import Figure

    x = sweeps[0].x
    lines = [(s, cost) for s in sweeps
             for cost in dict.fromkeys(r["cost"] for r in s.rows)]
    values = list(dict.fromkeys(r[x] for s in sweeps for r in s.rows))
    h, w = next(iter(sweeps[0].maps.values())).shape
    n_cols = len(values) + 1
    cell = 1.9
    fig = Figure(figsize=(cell * n_cols, cell * h / w * len(lines) + 0.9),
                 constrained_layout=True)
    axes = np.atleast_2d(fig.subplots(len(lines), n_cols, squeeze=False))
    for i, (sweep, cost) in enumerate(lines):
        vmax = sweep.max_disp
        for j in range(n_cols):
            ax = axes[i, j]
            ax.set_xticks([])
            ax.set_yticks([])
            if j == 0:
                if sweep.gt is not None:
                    ax.imshow(colorize_disparity(sweep.gt, vmin=0, vmax=vmax),
                              interpolation="nearest")
                ax.set_title("ground truth", fontsize=7)
                ax.set_ylabel(f"{sweep.dataset}\n{cost}", fontsize=7)
                continue
            disp = sweep.maps.get((cost, values[j - 1]))
            if disp is None:
                ax.set_axis_off()
                continue
            ax.imshow(colorize_disparity(disp, vmin=0, vmax=vmax), interpolation="nearest")
            label = f"{values[j - 1]}x{values[j - 1]}" if x == "window" else \
                f"w_t = {values[j - 1]}"
            ax.set_title(label, fontsize=7)
    fig.suptitle(f"{title}\ndisparity 0 (blue) .. max (red), black = no estimate", fontsize=8,
                 wrap=True)
    return fig


def write_sweep(sweeps: Sweep | Sequence[Sweep], out_dir, name: str) -> dict:
    """Write ``name``.csv (every row of every sweep), ``name``.png (coverage and bad-1
    against the setting, one line per cost and dataset) and ``name``_maps.png (the
    disparity maps) into ``out_dir``; returns {"csv", "png", "maps"} paths."""
    sweeps = [sweeps] if isinstance(sweeps, Sweep) else list(sweeps)
    if not sweeps or any(s.kind != sweeps[0].kind for s in sweeps):
        raise ValueError("write_sweep needs one or more sweeps of the same kind")
    out = Path(out_dir)
    rows = [r for s in sweeps for r in s.rows]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    csv_path = atomic_write_text(out / f"{name}.csv", buf.getvalue())
    title = sweep_title(sweeps)
    png = write_figure(_plot_curves(sweeps, title), out / f"{name}.png", dpi=90)
    maps = write_figure(_plot_maps(sweeps, title), out / f"{name}_maps.png", dpi=90)
    return {"csv": csv_path, "png": png, "maps": maps}
