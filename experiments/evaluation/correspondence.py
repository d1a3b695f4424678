"""Scores of decoded projector coordinates against the exact ones the renderer knows
(``projcol0GT.pfm``, ...; ``docs/decoding.md``): how many lit pixels decode, how many within
0.5 and 1 projector px, RMS and bias of the error, the fraction of exactly right stripes,
per region and material class.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

__all__ = ["CORRESPONDENCE_KEYS", "correspondence_scores", "correspondence_regions",
           "interior_pixels"]

#: the keys of :func:`correspondence_scores`, in report order
CORRESPONDENCE_KEYS = ("lit_px", "coverage", "within_0.5", "within_1", "rms", "bias",
                       "median_abs", "stripe_exact", "stripe_correct", "interior_px",
                       "interior_decoded", "stripe_correct_interior")


def interior_pixels(gt_column: np.ndarray, stripe_px: int) -> np.ndarray:
    """bool (H, W): lit pixels whose whole footprint lies inside one stripe: the exact column
    is farther from a stripe edge than half the pixel's width in projector px (the local
    |d column / d x|, from the neighbours in the row)."""
    gt = np.asarray(gt_column, np.float64)
    step = np.full(gt.shape, np.nan)
    with np.errstate(invalid="ignore"):
        step[:, 1:-1] = np.abs(gt[:, 2:] - gt[:, :-2]) / 2
    off_centre = np.abs(((gt + 0.5) / stripe_px) % 1.0 - 0.5)  # 0 at a centre, 0.5 at an edge
    with np.errstate(invalid="ignore"):
        return (0.5 - off_centre) * stripe_px > step / 2


def correspondence_scores(column: np.ndarray, gt_column: np.ndarray, *,
                          region: np.ndarray | None = None,
                          stripe_px: int | None = None) -> dict:
    """Scores of a decoded projector-column map against the exact one.

    ``column``, ``gt_column``: (H, W) projector px, NaN where not decoded / not lit;
    ``region``: bool (H, W) of the pixels scored (default all). Rates are fractions of the
    lit pixels of the region (``coverage``: decoded; a lit pixel left undecoded counts against
    ``within_*``); errors (decoded minus exact: ``rms``, ``bias``, ``median_abs``) in projector
    px over the decoded ones. ``stripe_px``: also the fraction of the lit pixels whose stripe
    ``floor((column + 0.5) / stripe_px)`` is decoded exactly (``stripe_exact``: an undecoded
    pixel counts as wrong), the same over the decoded pixels (``stripe_correct``), and, over
    the :func:`interior_pixels` (``interior_px`` of them), the fraction decoded
    (``interior_decoded``) and the fraction of those decoded that is exact
    (``stripe_correct_interior``).
    """
    column, gt = (np.asarray(a, np.float64) for a in (column, gt_column))
    if column.shape != gt.shape or column.ndim != 2:
        raise ValueError(f"column maps must be two (H, W) arrays of one shape, got "
                         f"{column.shape} and {gt.shape}")
    lit = np.isfinite(gt) if region is None else np.isfinite(gt) & np.asarray(region, bool)
    n = int(lit.sum())
    decoded = lit & np.isfinite(column)
    err = column[decoded] - gt[decoded]
    out: dict = {"lit_px": n}
    share = (lambda k: float(k) / n) if n else (lambda k: float("nan"))
    out["coverage"] = share(decoded.sum())
    out["within_0.5"] = share(np.count_nonzero(np.abs(err) <= 0.5))
    out["within_1"] = share(np.count_nonzero(np.abs(err) <= 1.0))
    out["rms"] = float(np.sqrt(np.mean(err**2))) if err.size else float("nan")
    out["bias"] = float(np.mean(err)) if err.size else float("nan")
    out["median_abs"] = float(np.median(np.abs(err))) if err.size else float("nan")
    if stripe_px is not None:
        with np.errstate(invalid="ignore"):
            right = decoded & (np.floor((column + 0.5) / stripe_px)
                               == np.floor((gt + 0.5) / stripe_px))
        interior = lit & interior_pixels(gt, stripe_px)
        n_in, n_in_decoded = int(interior.sum()), int((interior & decoded).sum())
        n_decoded = int(decoded.sum())
        out["stripe_exact"] = share(right.sum())
        out["stripe_correct"] = float(right.sum()) / n_decoded if n_decoded else float("nan")
        out["interior_px"] = n_in
        out["interior_decoded"] = n_in_decoded / n_in if n_in else float("nan")
        out["stripe_correct_interior"] = (float((right & interior).sum()) / n_in_decoded
                                          if n_in_decoded else float("nan"))
    return out


def correspondence_regions(column: np.ndarray, gt_column: np.ndarray, *,
                           mask: np.ndarray | None = None,
                           materials: tuple[np.ndarray, list] | None = None,
                           stripe_px: int | None = None) -> dict:
    """{region: :func:`correspondence_scores`}: ``all`` (every lit pixel), ``nonocc`` (the
    dataset mask's 255 pixels, when a mask is given) and one region per material class
    (``materials``: (uint8 (H, W) index into the class names, 0 = "none"), names), where
    the scene has two classes or more, as the engines' regions."""
    regions: dict[str, np.ndarray | None] = {"all": None}
    if mask is not None:
        regions["nonocc"] = np.asarray(mask) == 255
    if materials is not None:
        ids, names = materials
        ids = np.asarray(ids)
        present = sorted(set(np.unique(ids).tolist()) - {0})
        if len(present) >= 2:
            for cid in present:
                regions[f"material:{names[cid]}"] = ids == cid
    return {name: correspondence_scores(column, gt_column, region=r, stripe_px=stripe_px)
            for name, r in regions.items()}


def summary_line(scores: Mapping) -> str:
    """One line of the headline scores (percent and projector px)."""
    def pct(key):
        v = scores.get(key)
        return "n/a" if v is None or v != v else f"{100 * v:.2f}%"
    parts = [f"coverage {pct('coverage')}", f"<=0.5 px {pct('within_0.5')}",
             f"<=1 px {pct('within_1')}", f"RMS {scores.get('rms', float('nan')):.4f} px",
             f"bias {scores.get('bias', float('nan')):+.4f} px"]
    if "stripe_correct" in scores:
        parts.append(f"stripes exact {pct('stripe_exact')} of lit, {pct('stripe_correct')} of "
                     f"decoded (inside stripes: "
                     f"{pct('interior_decoded')} decoded, {pct('stripe_correct_interior')} "
                     "right)")
    return ", ".join(parts)
