"""Disparity error metrics against ground truth (ETH3D, Middlebury SDK and KITTI definitions).

Conventions (``docs/evaluation.md``):

- Evaluated pixels: finite ground truth; for the ``"nonocc"`` mask also ``mask == 255``
  (non-occluded and lit). ``"all"`` is every pixel with finite ground truth.
- An estimate is *missing* (a hole) where it is NaN/inf or ``|d| > width``.
- Error ``e = estimate - gt`` in pixels. Thresholds are strict: a pixel is bad if ``|e| > t``.
- Rates are fractions in [0, 1], not percent.
- Numbers are pooled over pixels: every evaluated pixel (of every frame, when pooling
  frames) weighs the same.

The keys of one result (one mask) are the registered metrics
(:data:`experiments.evaluation.registry.METRICS`: each with its definition, unit and
direction; docs/evaluation.md has the table) and the counts ``n_evaluated``, ``n_estimated``,
``n_missing`` (and ``n_depth`` with a calibration).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from experiments.evaluation.registry import (
    DEFAULT_THRESHOLDS,
    FAMILY_KEYS,
    METRICS,
    THRESHOLD_FAMILIES,
    PixelErrors,
)
from sim.geometry.depth import calib_parameters, disparity_to_depth

__all__ = ["AGGREGATION_POOLED", "correct_fraction", "missing_estimate", "evaluated_pixels",
           "evaluate_disparity", "evaluate_frames", "evaluate_pixels", "average_results",
           "disparity_std_map", "disparity_std_over_trials", "RunningDisparityStats"]

AGGREGATION_POOLED = "pooled over pixels"
MASK_NAMES = ("nonocc", "all")


def missing_estimate(estimate: np.ndarray, width: int | None = None) -> np.ndarray:
    """Boolean map of holes: NaN/inf, or ``|d| > width`` (default: the map's own width)."""
    est = np.asarray(estimate)
    width = est.shape[-1] if width is None else width
    with np.errstate(invalid="ignore"):
        return ~np.isfinite(est) | (np.abs(est) > width)


def evaluated_pixels(gt: np.ndarray, mask: np.ndarray | None, which: str) -> np.ndarray:
    """Boolean map of evaluated pixels for mask name ``which`` (``"nonocc"`` or ``"all"``).

    ``"all"`` is every pixel with finite ground truth; ``"nonocc"`` also needs
    ``mask == 255`` (a boolean ``mask`` is used as is).
    """
    gt = np.asarray(gt)
    finite = np.isfinite(gt)
    if which == "all":
        return finite
    if which != "nonocc":
        raise ValueError(f"mask must be 'nonocc' or 'all', got {which!r}")
    if mask is None:
        raise ValueError("the 'nonocc' mask needs a mask array (255 = evaluated); pass mask=")
    mask = np.asarray(mask)
    if mask.shape != gt.shape:
        raise ValueError(f"mask shape {mask.shape} differs from ground truth shape {gt.shape}")
    sel = mask if mask.dtype == bool else (mask == 255)
    return finite & sel


def _check_thresholds(thresholds: Sequence[float]) -> tuple[float, ...]:
    ts = tuple(float(t) for t in thresholds)
    if not ts or any(not np.isfinite(t) or t < 0 for t in ts):
        raise ValueError(f"thresholds must be finite, non-negative px values, got {thresholds!r}")
    return ts


def evaluate_pixels(
    estimate: np.ndarray,
    gt: np.ndarray,
    *,
    calib: Mapping | None = None,
    thresholds: Sequence[float] = DEFAULT_THRESHOLDS,
    width: int,
    max_disparity: float | None = None,
) -> dict:
    """Every registered metric (:data:`experiments.evaluation.registry.METRICS`, bad-T at
    ``thresholds``) over a flat list of evaluated pixels.

    Parameters
    ----------
    estimate, gt : (N,) arrays of the evaluated pixels (gt finite), px.
    width : image width in px (estimates with ``|d| > width`` are holes).
    calib : Middlebury calib dict; with it the depth metrics (Z = f B / (d + doffs), metres).
    max_disparity : if given, finite estimates are clipped to [0, max_disparity] before the
        error is taken (as the Middlebury SDK's ``maxdisp``).

    Returns
    -------
    dict of the metrics plus ``n_evaluated``, ``n_estimated``, ``n_missing``, ``thresholds``,
    ``aggregation`` (and ``n_depth`` with a calibration).
    """
    est = np.asarray(estimate, dtype=np.float64).ravel()
    g = np.asarray(gt, dtype=np.float64).ravel()
    if est.shape != g.shape:
        raise ValueError(f"estimate has {est.size} pixels, ground truth {g.size}")
    if not np.all(np.isfinite(g)):
        raise ValueError("evaluate_pixels needs finite ground truth at every evaluated pixel")
    ts = _check_thresholds(thresholds)
    hole = missing_estimate(est, width)
    e_est = est[~hole]
    if max_disparity is not None:
        e_est = np.clip(e_est, 0.0, float(max_disparity))
    g_est = g[~hole]
    err = e_est - g_est
    depth = {}
    if calib is not None:
        f, _, _, _, b, doffs = calib_parameters(calib)
        z_est, z_gt = (disparity_to_depth(d, f, b, doffs) for d in (e_est, g_est))
        ok = np.isfinite(z_est) & np.isfinite(z_gt)
        depth = {"depth_estimate": z_est[ok], "depth_gt": z_gt[ok],
                 "depth_within_1": (np.abs(err) <= 1.0)[ok]}
    errors = PixelErrors(e_est, g_est, err, np.abs(err), int(g.size), int(err.size), **depth)
    out: dict = {
        "n_evaluated": errors.n_evaluated,
        "n_estimated": errors.n_estimated,
        "n_missing": errors.n_missing,
        "thresholds": list(ts),
        "aggregation": AGGREGATION_POOLED,
        "units": "disparity errors in px; rates as fractions in [0, 1]",
        "max_disparity": None if max_disparity is None else float(max_disparity),
    }
    for key, m in METRICS.items():
        if m.compute is not None and key not in FAMILY_KEYS and (calib is not None
                                                                  or not m.depth):
            out[key] = m.compute(errors)
    for family in THRESHOLD_FAMILIES.values():
        for t in ts:
            out[family.key(t)] = family.compute(errors, t)
    if calib is not None:
        out["n_depth"] = int(errors.depth_error.size)
    return out


def _as_2d(name: str, a) -> np.ndarray:
    a = np.asarray(a)
    if a.ndim != 2:
        raise ValueError(f"{name} must be an (H, W) array, got shape {a.shape}")
    return a


def evaluate_disparity(
    estimate: np.ndarray,
    gt: np.ndarray,
    mask: np.ndarray | None = None,
    *,
    calib: Mapping | None = None,
    thresholds: Sequence[float] = DEFAULT_THRESHOLDS,
    max_disparity: float | None = None,
) -> dict:
    """Score one (H, W) disparity map against ground truth.

    Parameters
    ----------
    estimate : (H, W) disparity in px, NaN/inf (or ``|d| > W``) where missing.
    gt : (H, W) ground-truth disparity in px, NaN/inf where unknown.
    mask : (H, W) uint8 Middlebury/ETH3D mask (255 = evaluated) or bool; without it only
        ``"all"`` is computed.
    calib : Middlebury calib dict (``read_calib_txt``) for depth errors in metres.
    thresholds : bad-pixel thresholds in px (strict ``|e| > t``).
    max_disparity : clip finite estimates to [0, max_disparity] first (Middlebury
        ``maxdisp``); None = no clipping.

    Returns
    -------
    dict mapping ``"nonocc"`` (if a mask is given) and ``"all"`` to result dicts (see the
    module docstring); each also records ``region``, ``resolution`` and ``aggregation``.
    """
    est = _as_2d("estimate", estimate)
    gt = _as_2d("gt", gt)
    if est.shape != gt.shape:
        raise ValueError(f"estimate shape {est.shape} differs from ground truth shape "
                         f"{gt.shape}; pass a disparity map of the dataset's resolution")
    return evaluate_frames(est[None], gt[None], None if mask is None else np.asarray(mask)[None],
                           calib=calib, thresholds=thresholds, max_disparity=max_disparity)


def evaluate_frames(
    estimates: np.ndarray,
    gts: np.ndarray,
    masks: np.ndarray | None = None,
    *,
    calib: Mapping | None = None,
    thresholds: Sequence[float] = DEFAULT_THRESHOLDS,
    max_disparity: float | None = None,
) -> dict:
    """Score F frames pooled over pixels: the evaluated pixels of all frames are concatenated.

    ``estimates``, ``gts`` and ``masks`` are (F, H, W) stacks (a single (H, W) ground truth /
    mask is broadcast to every frame, for static scenes). Returns the same layout as
    :func:`evaluate_disparity`, with ``n_frames`` recorded.
    """
    est = np.asarray(estimates)
    if est.ndim != 3:
        raise ValueError(f"estimates must be an (F, H, W) stack, got shape {est.shape}")
    gts = np.asarray(gts)
    if gts.ndim == 2:
        gts = np.broadcast_to(gts, est.shape)
    if gts.shape != est.shape:
        raise ValueError(f"ground truth shape {gts.shape} differs from estimates {est.shape}")
    if masks is not None:
        masks = np.asarray(masks)
        if masks.ndim == 2:
            masks = np.broadcast_to(masks, est.shape)
        if masks.shape != est.shape:
            raise ValueError(f"mask shape {masks.shape} differs from estimates {est.shape}")
    n_frames, h, w = est.shape
    out = {}
    for which in MASK_NAMES:
        if which == "nonocc" and masks is None:
            continue
        sel = evaluated_pixels(gts, masks, which)
        res = evaluate_pixels(est[sel], gts[sel], calib=calib, thresholds=thresholds, width=w,
                              max_disparity=max_disparity)
        res["region"] = which
        res["resolution"] = {"width": int(w), "height": int(h)}
        res["n_frames"] = int(n_frames)
        out[which] = res
    return out


_COUNT_KEYS = ("n_evaluated", "n_estimated", "n_missing", "n_depth", "n_frames")


def average_results(results: Sequence[Mapping]) -> dict:
    """Average per-image results: each numeric metric is the mean over images.

    ``results`` are result dicts of one mask (e.g. ``evaluate_disparity(...)["all"]``) or
    whole ``evaluate_disparity`` outputs (then each mask is averaged). Counts are summed and
    ``aggregation`` becomes ``"mean over N images"``. For numbers pooled over pixels use
    :func:`evaluate_frames` instead (percentiles cannot be pooled from summaries).
    """
    results = list(results)
    if not results:
        raise ValueError("average_results needs at least one result dict")
    first = results[0]
    if all(k in MASK_NAMES for k in first):
        return {k: average_results([r[k] for r in results]) for k in first}
    out = dict(first)
    for key, value in first.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value is None:
            continue
        vals = [r[key] for r in results]
        if key in _COUNT_KEYS:
            out[key] = int(sum(vals))
        else:
            out[key] = float(np.mean(np.asarray(vals, dtype=np.float64)))
    out["aggregation"] = f"mean over {len(results)} images"
    return out


def disparity_std_map(stack: np.ndarray, *, ddof: int = 0) -> np.ndarray:
    """Per-pixel standard deviation (px) of R disparity maps (R, H, W) over the trials.

    Only pixels estimated in *every* trial get a value (NaN elsewhere), so a pixel that is
    a hole in some trials does not get a std from its surviving trials alone.
    Returns float32 (H, W).
    """
    s = np.asarray(stack, dtype=np.float64)
    if s.ndim != 3 or s.shape[0] < 2:
        raise ValueError(f"need an (R, H, W) stack with R >= 2 trials, got shape {s.shape}")
    valid = ~missing_estimate(s).any(axis=0)
    sd = np.full(s.shape[1:], np.nan)
    sd[valid] = s[:, valid].std(axis=0, ddof=ddof)
    return sd.astype(np.float32)


def disparity_std_over_trials(stack: np.ndarray, mask: np.ndarray | None = None, *,
                              ddof: int = 0) -> float:
    """Average per-pixel standard deviation of disparity over R trials, in px.

    Averaged over pixels inside ``mask`` (uint8: 255 = evaluated; bool used as is; None =
    every pixel) that are estimated in **all** R trials (see :func:`disparity_std_map`).
    Population std (``ddof=0``) by default. Returns NaN if no pixel qualifies.
    """
    return _mean_std_inside(disparity_std_map(stack, ddof=ddof), mask)


def _mean_std_inside(sd: np.ndarray, mask: np.ndarray | None) -> float:
    """Mean of the finite values of the float32 std map ``sd`` inside ``mask`` (uint8: 255 =
    inside; bool used as is; None = every pixel), in px; NaN if none."""
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != sd.shape:
            raise ValueError(f"mask shape {mask.shape} differs from the maps' {sd.shape}")
        sel = mask if mask.dtype == bool else (mask == 255)
        sd = sd[sel]
    sd = sd[np.isfinite(sd)]
    return float(sd.mean()) if sd.size else float("nan")


class RunningDisparityStats:
    """Per-pixel mean and standard deviation of disparity maps added one trial at a time, in
    constant memory: the streaming form of :func:`disparity_std_map` and
    :func:`disparity_std_over_trials` (same numbers, same holes rule).

    A pixel counts only if it is estimated (:func:`missing_estimate`, width = the map's) in
    every map added. The accumulators are float64 sums of ``x - k`` and ``(x - k)^2`` with
    ``k`` = the first map's value (the shifted-data form of a running variance): for float32
    maps every term is exact and the std maps agree with the two-pass ``numpy.std`` to the
    float32 bit (none of 16 million random pixels differed; textbook Welford updates rounded
    177 of them differently).
    """

    def __init__(self):
        self.count = 0
        self._shift: np.ndarray | None = None
        self._sum: np.ndarray | None = None
        self._sum_sq: np.ndarray | None = None
        self._valid: np.ndarray | None = None

    @property
    def shape(self) -> tuple[int, int] | None:
        """(H, W) of the maps, or None before the first."""
        return None if self._shift is None else self._shift.shape

    def add(self, disparity: np.ndarray) -> None:
        """Add one (H, W) disparity map (px; NaN, inf or |d| > W = a hole)."""
        x = np.asarray(disparity, dtype=np.float64)
        if x.ndim != 2:
            raise ValueError(f"need an (H, W) disparity map, got shape {x.shape}")
        estimated = ~missing_estimate(x)
        if self._shift is None:
            self._valid = estimated
            self._shift = np.where(estimated, x, 0.0)
            self._sum = np.zeros(x.shape)
            self._sum_sq = np.zeros(x.shape)
        elif x.shape != self._shift.shape:
            raise ValueError(f"map shape {x.shape} differs from the earlier maps' "
                             f"{self._shift.shape}")
        else:
            self._valid &= estimated
        dev = np.zeros(x.shape)
        np.subtract(x, self._shift, out=dev, where=estimated)
        self._sum += dev
        dev *= dev
        self._sum_sq += dev
        self.count += 1

    def _need_trials(self, least: int) -> None:
        if self.count < least:
            raise ValueError(f"need at least {least} maps, got {self.count}")

    def mean_map(self) -> np.ndarray:
        """float64 (H, W) per-pixel mean in px; NaN where a map had a hole."""
        self._need_trials(1)
        mean = self._shift + self._sum / self.count
        return np.where(self._valid, mean, np.nan)

    def std_map(self, *, ddof: int = 0) -> np.ndarray:
        """float32 (H, W) per-pixel standard deviation in px, as :func:`disparity_std_map` of
        the maps added (needs 2 of them); NaN where a map had a hole."""
        self._need_trials(2)
        n = self.count
        var = (self._sum_sq - self._sum * self._sum / n) / (n - ddof)
        sd = np.sqrt(np.maximum(var, 0.0))
        return np.where(self._valid, sd, np.nan).astype(np.float32)

    def std_over_trials(self, mask: np.ndarray | None = None, *, ddof: int = 0) -> float:
        """:func:`disparity_std_over_trials` of the maps added: the mean per-pixel std in px
        inside ``mask`` over the pixels estimated in every map; NaN if none."""
        return _mean_std_inside(self.std_map(ddof=ddof), mask)


def correct_fraction(cell: Mapping) -> float:
    """Fraction of evaluated pixels estimated within 1 px (holes count as wrong):
    ``1 - totbad_1_0`` of a result of :func:`evaluate_pixels`."""
    return 1.0 - float(cell["totbad_1_0"])
