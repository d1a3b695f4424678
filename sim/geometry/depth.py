"""The one depth formula of the project: camera-z depth Z = f B / (d + doffs) (metres; f and doffs
in px, B in metres) and its inverse, and the (f, B, doffs) of a Middlebury calib dict."""

from __future__ import annotations

import numpy as np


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
