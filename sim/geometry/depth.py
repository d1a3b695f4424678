"""The one depth formula of the project: camera-z depth Z = f B / (d + doffs) (metres; f and doffs
in px, B in metres) and its inverse, and the (f, B, doffs) of a Middlebury calib dict."""

from __future__ import annotations

import numpy as np

__all__ = ["calib_parameters", "depth_to_disparity", "disparity_to_depth"]


def depth_to_disparity(z, focal: float, baseline: float, doffs: float = 0.0) -> np.ndarray:
    """Disparity ``d = focal * baseline / z - doffs`` in px (float64); inf where z is not > 0.

    ``z`` is camera-z depth in metres, ``baseline`` in metres, ``focal`` and ``doffs`` in px.
    """
    z = np.asarray(z, dtype=np.float64)
    ok = np.isfinite(z) & (z > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ok, focal * baseline / np.where(ok, z, 1.0) - doffs, np.inf)


def disparity_to_depth(d, focal: float, baseline: float, doffs: float = 0.0) -> np.ndarray:
    """Camera-z depth ``Z = focal * baseline / (d + doffs)`` in metres; inf where d + doffs <= 0.

    NaN or inf disparities give inf.
    """
    d = np.asarray(d, dtype=np.float64) + doffs
    ok = np.isfinite(d) & (d > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ok, focal * baseline / np.where(ok, d, 1.0), np.inf)


def calib_parameters(calib) -> tuple[float, float, float, float, float, float]:
    """(fx, fy, cx, cy in px, baseline in metres, doffs in px) of a Middlebury calib dict
    (``cam0`` K in px, ``baseline`` in mm, as :func:`sim.io.read_calib_txt` returns it);
    ValueError naming what is missing."""
    try:
        k = np.asarray(calib["cam0"], dtype=np.float64)
        fx, fy, cx, cy = (float(v) for v in (k[0, 0], k[1, 1], k[0, 2], k[1, 2]))
        baseline = float(calib["baseline"]) / 1000.0
    except (KeyError, IndexError, TypeError):
        raise ValueError("calib needs 'cam0' (3x3 K) and 'baseline' (mm), as read_calib_txt "
                         "returns") from None
    return fx, fy, cx, cy, baseline, float(calib.get("doffs", 0.0))
