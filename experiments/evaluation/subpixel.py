"""Sub-pixel accuracy of space-time SNB: is the disparity pixel-locked?

:func:`measure` (``activestereo subpixel [SCENE] [--wall-slant-deg D] [lens options]``)
renders the 3-pattern SNB set (default sensor, seed 0), matches it with space-time SAD 5x3x3
(L/R check, sub-pixel) and measures, over the evaluated pixels (non-occluded, lit):

- the share of estimates within 1 px of the truth and their mean |e| (px);
- the mean error (bias, px) in 10 bins of the fractional part of the true disparity;
- the flatness of the estimates' fractional parts (largest / smallest of 10 bins: 1 = flat,
  large = pixel-locked).

Issue 12's targets with default optics: mean |e| <= 0.1 px, every bin's bias within +-0.05 px,
flatness <= 1.5 (on a slanted plane, whose disparity sweeps every sub-pixel position; the
built-in ``slanted`` also has a fronto-parallel back wall at one disparity).
"""

from __future__ import annotations

import numpy as np

N_BINS = 10


def subpixel_metrics(est: np.ndarray, gt: np.ndarray, mask: np.ndarray) -> dict:
    """Sub-pixel metrics of disparity ``est`` (px, NaN = none) against ``gt`` over ``mask``:
    within_1px (share of the masked pixels), mean_abs_within_1px (px), bias_per_bin (px, 10
    bins of frac(gt), None for an empty bin), max_abs_bias (px), flatness (largest / smallest
    count of frac(est) in 10 bins, estimates within 1 px; inf when a bin is empty),
    flatness_truth (the same of frac(gt): 1 where the truth sweeps every sub-pixel position
    evenly) and flatness_relative (of the ratio of the two histograms: 1 = no pixel locking
    whatever the truth's spread)."""
    m = mask & np.isfinite(gt)
    e = est[m].astype(np.float64) - gt[m]
    ok = np.isfinite(e) & (np.abs(e) <= 1.0)
    e_ok, g_ok, d_ok = e[ok], gt[m][ok].astype(np.float64), est[m][ok].astype(np.float64)
    bins = np.minimum((np.mod(g_ok, 1.0) * N_BINS).astype(int), N_BINS - 1)
    bias = [float(e_ok[bins == b].mean()) if np.any(bins == b) else None for b in range(N_BINS)]
    counts = np.bincount(np.minimum((np.mod(d_ok, 1.0) * N_BINS).astype(int), N_BINS - 1),
                         minlength=N_BINS)
    truth = np.bincount(bins, minlength=N_BINS)
    rel = counts / np.maximum(truth, 1)
    return {
        "pixels": int(m.sum()),
        "within_1px": float(ok.sum() / max(m.sum(), 1)),
        "mean_abs_within_1px": float(np.abs(e_ok).mean()) if e_ok.size else None,
        "bias_per_bin": bias,
        "max_abs_bias": max((abs(b) for b in bias if b is not None), default=None),
        "flatness": float(counts.max() / counts.min()) if counts.min() > 0 else float("inf"),
        "flatness_truth": float(truth.max() / truth.min()) if truth.min() > 0 else float("inf"),
        "flatness_relative": (float(rel.max() / rel.min()) if truth.min() > 0 and rel.min() > 0
                              else float("inf")),
    }


def measure(scene_name: str, settings=None, scale: float = 1.0, seed: int = 0,
            wall_slant_deg: float | None = None) -> dict:
    """:func:`subpixel_metrics` of space-time SNB 5x3x3 on ``scene_name`` (or the built-in
    ``wall`` turned by ``wall_slant_deg`` about the vertical: one slanted plane) rendered with
    ``settings`` (RenderSettings; default the package default) on ``Rig.default(scale)``."""
    from scenes import load_scene, slanted_wall
    from sim.geometry import Rig
    from sim.patterns import pattern_set
    from sim.render import RenderSettings, render_capture
    from stereo import spacetime_match

    rig = Rig.default(scale)
    pats = pattern_set("snb", width=rig.projector.width, height=rig.projector.height)
    scene = load_scene(scene_name) if wall_slant_deg is None else slanted_wall(wall_slant_deg)
    cap = render_capture(scene, rig, pats, seed=seed,
                         settings=settings or RenderSettings(), cache=False)
    left, right = (np.asarray(x, np.float32) for x in (cap.left, cap.right))
    est = spacetime_match(left, right, rig.ndisp, window=(5, 3, 3), lr_check=True,
                          subpixel=True)
    gt = cap.gt_left[0]
    return subpixel_metrics(est, gt.disparity, gt.evaluated)
