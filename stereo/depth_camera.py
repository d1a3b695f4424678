"""The matching chain of an active-stereo depth camera (Intel RealSense D4xx class, as SAPIEN's
SimSense models it): census cost, 4-path semi-global matching, left/right check, sub-pixel
refinement and a median post-filter of the disparity map. A configuration of this package's
own kernels (:func:`stereo.sgm`), not a vendor's algorithm.
"""

from __future__ import annotations

import numpy as np

from .semiglobal import sgm

__all__ = ["depth_camera_match", "nan_median_filter"]


def nan_median_filter(disparity: np.ndarray, size: int = 3) -> np.ndarray:
    """float32 (H, W): the median of the valid (finite) values in each ``size`` x ``size``
    window (edges replicated); NaN where the pixel itself is NaN (a filter does not invent
    estimates) or no value of its window is valid."""
    d = np.asarray(disparity, np.float32)
    if d.ndim != 2:
        raise ValueError(f"disparity must be (H, W), got shape {d.shape}")
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1 \
            or size % 2 == 0:
        raise ValueError(f"median size must be an odd integer >= 1, got {size!r}")
    if size == 1:
        return d.copy()
    r = size // 2
    pad = np.pad(d, r, mode="edge")
    h, w = d.shape
    windows = np.stack([pad[dy:dy + h, dx:dx + w] for dy in range(size) for dx in range(size)])
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows
            out = np.nanmedian(windows, axis=0).astype(np.float32)
    out[~np.isfinite(d)] = np.nan
    return out


def depth_camera_match(left, right, max_disp, window=(7, 7), *, min_disp=0, paths=4, P1=None,
                       P2=None, lr_tolerance=1.0, subpixel=True, median=3):
    """Left disparity (float32 (H, W), px, NaN invalid) of one rectified pair by the depth
    camera's chain: census over ``window``, ``paths``-path SGM (4), L/R check within
    ``lr_tolerance`` px, sub-pixel, then a ``median`` x ``median`` NaN-aware median filter
    (3; 1 = none). Frame 0 of (T, H, W) stacks.

    Penalties (None): P1 = a sixth of the census code's bits, P2 = 8 P1 (8 and 64 at 7 x 7),
    stronger than :func:`stereo.sgm`'s census defaults, because between a dot camera's dots
    the census bits are noise (docs/presets.md, "The matching preset").
    """
    left = left[0] if isinstance(left, np.ndarray) and left.ndim == 3 else left
    right = right[0] if isinstance(right, np.ndarray) and right.ndim == 3 else right
    size = (window, window) if isinstance(window, (int, np.integer)) else window
    try:
        bits = int(size[0]) * int(size[1]) - 1
    except (TypeError, ValueError, IndexError):
        bits = 0  # sgm refuses the window in its own words
    if P1 is None and bits > 0:
        P1 = bits / 6.0
        P2 = 8.0 * P1 if P2 is None else P2
    disp = sgm(left, right, max_disp, window, min_disp=min_disp, cost="census", paths=paths,
               P1=P1, P2=P2, lr_check=True, lr_tolerance=lr_tolerance, subpixel=subpixel)
    return nan_median_filter(disp, median)
