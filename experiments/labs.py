"""Stereo-lab sweeps: how window size and matching cost change coverage and errors.

    python -m experiments.labs window DATASET --out DIR [--windows 3,5,9,15] [--costs sad,ssd]
    python -m experiments.labs temporal DATASET --out DIR [--max-wt 7]

``window`` runs block stereo on frame 0 of a dataset folder (one written by
``activestereo render`` or a Middlebury 2014 folder) for every window size and cost;
``temporal`` runs space-time stereo on the first 1..max_wt frames. Each writes
``<name>.csv`` (one row per setting, the ETH3D/Middlebury numbers of the evaluated mask)
and ``<name>.png`` (coverage and bad-1 against the setting).
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from experiments.metrics import evaluate_disparity
from experiments.visualize import write_figure
from sim.dataset import load_dataset
from sim.formats import atomic_write_text
from stereo import block_match, spacetime_match

COLUMNS = ("coverage", "bad_1_0", "bad_2_0", "rms", "avgerr", "totbad_1_0")


def _score(disp: np.ndarray, ds) -> dict:
    res = evaluate_disparity(disp, ds.gt_disparity, ds.mask, calib=ds.calib)
    return res["nonocc" if "nonocc" in res else "all"]


def window_sweep(dataset, windows: Sequence[int] = (3, 5, 7, 9, 11, 15),
                 costs: Sequence[str] = ("sad", "ssd", "zncc", "census"), *,
                 max_disp: int | None = None) -> list[dict]:
    """Block stereo (L/R check, sub-pixel) on frame 0 for every square window and cost.

    Returns one dict per (cost, window): the settings, the time in ms and the scores of the
    evaluated mask (rates are fractions, errors in px). Combinations an engine refuses (a
    census window over 64 bits) are skipped with a notice on stderr.
    """
    ds = load_dataset(dataset, require_gt=True) if not hasattr(dataset, "left") else dataset
    nd = int(max_disp or ds.ndisp or 64)
    rows = []
    for cost in costs:
        for w in windows:
            t0 = time.perf_counter()
            try:
                disp = block_match(ds.left[0], ds.right[0], nd, window=(w, w), cost=cost)
            except ValueError as exc:  # e.g. census codes hold at most 64 bits
                print(f"skipped {cost} {w}x{w}: {exc}", file=sys.stderr)
                continue
            ms = 1000.0 * (time.perf_counter() - t0)
            s = _score(disp, ds)
            rows.append({"cost": cost, "window": w, "ms": ms, **{k: s[k] for k in COLUMNS}})
    return rows


def temporal_sweep(dataset, max_wt: int = 7, window: tuple[int, int] = (5, 3), *,
                   cost: str = "sad", max_disp: int | None = None) -> list[dict]:
    """Space-time stereo on the first w_t frames, w_t = 1 .. min(max_wt, frames)."""
    ds = load_dataset(dataset, require_gt=True) if not hasattr(dataset, "left") else dataset
    nd = int(max_disp or ds.ndisp or 64)
    rows = []
    for wt in range(1, min(max_wt, ds.n_frames) + 1):
        t0 = time.perf_counter()
        disp = spacetime_match(ds.left[:wt], ds.right[:wt], nd, window=(*window, wt),
                               cost=cost)
        ms = 1000.0 * (time.perf_counter() - t0)
        s = _score(disp, ds)
        rows.append({"cost": cost, "wt": wt, "ms": ms, **{k: s[k] for k in COLUMNS}})
    return rows


def write_sweep(rows: list[dict], out_dir, name: str, x: str) -> dict:
    """Write ``name``.csv and ``name``.png (coverage and bad-1 against ``x``, one line per
    cost) into ``out_dir``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    csv_path = atomic_write_text(out / f"{name}.csv", buf.getvalue())
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    for cost in dict.fromkeys(r["cost"] for r in rows):
        sel = [r for r in rows if r["cost"] == cost]
        xs = [r[x] for r in sel]
        axes[0].plot(xs, [100 * r["coverage"] for r in sel], "o-", label=cost)
        axes[1].plot(xs, [100 * r["bad_1_0"] for r in sel], "o-", label=cost)
    axes[0].set_ylabel("coverage (%)")
    axes[1].set_ylabel("bad 1.0 px (% of estimates)")
    for ax in axes:
        ax.set_xlabel("window (px)" if x == "window" else "temporal window w_t (frames)")
        ax.grid(alpha=0.3)
        ax.legend()
    return {"csv": csv_path, "png": write_figure(fig, out / f"{name}.png", dpi=90)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.labs", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="lab", required=True)
    w = sub.add_parser("window", help="window size x matching cost, block stereo")
    w.add_argument("dataset")
    w.add_argument("--out", required=True)
    w.add_argument("--windows", default="3,5,7,9,11,15")
    w.add_argument("--costs", default="sad,ssd,zncc,census")
    t = sub.add_parser("temporal", help="temporal window, space-time stereo")
    t.add_argument("dataset")
    t.add_argument("--out", required=True)
    t.add_argument("--max-wt", type=int, default=7)
    args = parser.parse_args(argv)
    try:
        if args.lab == "window":
            windows = [int(v) for v in args.windows.split(",")]
            rows = window_sweep(args.dataset, windows, args.costs.split(","))
            paths = write_sweep(rows, args.out, "window_sweep", "window")
        else:
            rows = temporal_sweep(args.dataset, args.max_wt)
            paths = write_sweep(rows, args.out, "temporal_sweep", "wt")
    except (ValueError, FileNotFoundError) as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    for r in rows:
        print(", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}"
                        for k, v in r.items()))
    print(f"wrote {paths['csv']} and {paths['png']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
