"""Pictures of disparity maps and errors: plain RGB arrays and PNG figures with a legend.

Signed error is ``estimate - gt`` in px (positive = estimate too large, i.e. too near).
Figures are drawn on a bare ``matplotlib.figure.Figure`` (Agg canvas, no pyplot state) and
written atomically.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from sim.io import atomic_write_bytes

__all__ = [
    "write_figure",
    "HOLE_RGB",
    "NO_GT_RGB",
    "colorize",
    "colorize_disparity",
    "colorize_error",
    "save_disparity_png",
    "save_error_png",
]

HOLE_RGB = (0, 0, 0)  # missing estimate
NO_GT_RGB = (128, 128, 128)  # no ground truth (error maps)


def _lut(cmap: str, n: int = 256) -> np.ndarray:
    import matplotlib

    try:
        cm = matplotlib.colormaps[cmap]
    except KeyError:
        raise ValueError(f"unknown matplotlib colormap {cmap!r}") from None
    cm = cm.resampled(n) if cm.N != n else cm
    return (cm(np.arange(n))[:, :3] * 255.0 + 0.5).astype(np.uint8)


def _range(values: np.ndarray, vmin, vmax) -> tuple[float, float]:
    finite = values[np.isfinite(values)]
    lo = float(finite.min()) if vmin is None and finite.size else (0.0 if vmin is None else vmin)
    hi = float(finite.max()) if vmax is None and finite.size else (1.0 if vmax is None else vmax)
    if not hi > lo:
        hi = lo + 1.0
    return float(lo), float(hi)


def colorize(values: np.ndarray, *, vmin: float | None = None, vmax: float | None = None,
             cmap: str = "turbo", invalid_rgb: tuple[int, int, int] = HOLE_RGB) -> np.ndarray:
    """Map an (H, W) float array to RGB uint8 (H, W, 3) through ``cmap``.

    Values are clipped to [vmin, vmax] (default: the finite min/max); NaN/inf get
    ``invalid_rgb``. Fixed vmin/vmax make maps of different runs comparable.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2:
        raise ValueError(f"colorize needs an (H, W) array, got shape {v.shape}")
    lo, hi = _range(v, vmin, vmax)
    lut = _lut(cmap)
    ok = np.isfinite(v)
    idx = np.zeros(v.shape, dtype=np.intp)
    # matplotlib's own rule (floor of x * N), so the colours match the colourbar
    idx[ok] = np.clip(np.floor((v[ok] - lo) / (hi - lo) * len(lut)), 0, len(lut) - 1)
    rgb = lut[idx]
    rgb[~ok] = invalid_rgb
    return rgb


def colorize_disparity(disparity: np.ndarray, *, vmin: float | None = None,
                       vmax: float | None = None, cmap: str = "turbo") -> np.ndarray:
    """Disparity (px) to RGB uint8; holes (NaN/inf or |d| > width) black."""
    d = np.asarray(disparity, dtype=np.float64)
    if d.ndim != 2:
        raise ValueError(f"disparity must be (H, W), got shape {d.shape}")
    with np.errstate(invalid="ignore"):
        d = np.where(np.abs(d) > d.shape[1], np.nan, d)
    return colorize(d, vmin=vmin, vmax=vmax, cmap=cmap)


def _signed_error(estimate, gt):
    est = np.asarray(estimate, dtype=np.float64)
    g = np.asarray(gt, dtype=np.float64)
    if est.ndim != 2 or est.shape != g.shape:
        raise ValueError(f"estimate {est.shape} and gt {g.shape} must be the same (H, W) shape")
    no_gt = ~np.isfinite(g)
    with np.errstate(invalid="ignore"):
        hole = ~np.isfinite(est) | (np.abs(est) > est.shape[1])
        err = np.where(no_gt | hole, np.nan, est - g)
    return err, hole & ~no_gt, no_gt


def colorize_error(estimate: np.ndarray, gt: np.ndarray, *, limit: float = 2.0,
                   cmap: str = "RdBu_r") -> np.ndarray:
    """Signed error ``estimate - gt`` as RGB uint8, diverging over [-limit, +limit] px.

    Holes (missing estimate with GT) are black (:data:`HOLE_RGB`), pixels without GT grey
    (:data:`NO_GT_RGB`).
    """
    if not limit > 0:
        raise ValueError(f"limit must be > 0 px, got {limit}")
    err, hole, no_gt = _signed_error(estimate, gt)
    rgb = colorize(err, vmin=-limit, vmax=limit, cmap=cmap)
    rgb[hole] = HOLE_RGB
    rgb[no_gt] = NO_GT_RGB
    return rgb


def write_figure(fig, path: str | os.PathLike, *, dpi: int | None = None,
                 tight: bool = False) -> Path:
    """Write a matplotlib figure as PNG atomically, close it, and return the path."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight" if tight else None)
    if hasattr(fig, "number"):  # a pyplot figure: release it
        import matplotlib.pyplot as plt

        plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def _save_figure(path, rgb, *, vmin, vmax, cmap, label, title, legend, dpi) -> Path:
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    h, w = rgb.shape[:2]
    fig = Figure(figsize=(max(4.0, w / dpi * 1.3), max(3.0, h / dpi + 0.8)), dpi=dpi)
    ax = fig.add_subplot(1, 1, 1)
    ax.imshow(rgb, interpolation="nearest")
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=9)
    sm = ScalarMappable(norm=Normalize(vmin, vmax), cmap=cmap)
    cb = fig.colorbar(sm, ax=ax, fraction=0.046, pad=0.02)
    cb.set_label(label)
    if legend:
        handles = [Patch(facecolor=np.asarray(c) / 255.0, edgecolor="0.3", label=n)
                   for n, c in legend]
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.01),
                  ncol=len(handles), fontsize=8, frameon=False)
    return write_figure(fig, path, tight=True)


def save_disparity_png(path: str | os.PathLike, disparity: np.ndarray, *,
                       vmin: float | None = None, vmax: float | None = None,
                       cmap: str = "turbo", title: str | None = None, dpi: int = 100) -> Path:
    """Write a colour-mapped disparity figure with a colourbar in px; holes black.

    Pass fixed ``vmin``/``vmax`` (e.g. 0 and ndisp) to make figures comparable.
    Returns the path written.
    """
    d = np.asarray(disparity, dtype=np.float64)
    rgb = colorize_disparity(d, vmin=vmin, vmax=vmax, cmap=cmap)
    with np.errstate(invalid="ignore"):
        lo, hi = _range(np.where(np.abs(d) > d.shape[1], np.nan, d), vmin, vmax)
    return _save_figure(path, rgb, vmin=lo, vmax=hi, cmap=cmap, label="disparity [px]",
                        title=title, legend=[("no estimate", HOLE_RGB)], dpi=dpi)


def save_error_png(path: str | os.PathLike, estimate: np.ndarray, gt: np.ndarray, *,
                   limit: float = 2.0, cmap: str = "RdBu_r", title: str | None = None,
                   dpi: int = 100) -> Path:
    """Write a signed error map (estimate - gt, clipped to ±limit px) with a colourbar.

    Holes black, pixels not scored (GT NaN: occluded, unlit or none) grey, both named in a
    legend. Returns the path written.
    """
    rgb = colorize_error(estimate, gt, limit=limit, cmap=cmap)
    return _save_figure(path, rgb, vmin=-limit, vmax=limit, cmap=cmap,
                        label="signed error (estimate - GT) [px]", title=title,
                        legend=[("no estimate", HOLE_RGB),
                                ("not scored (occluded, unlit or no GT)", NO_GT_RGB)],
                        dpi=dpi)
