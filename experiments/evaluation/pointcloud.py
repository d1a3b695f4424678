"""Point clouds from disparity: left camera's OpenCV frame (x right, y down, z forward), metres.

``Z = f B / (d + doffs)``, ``X = (x - cx) Z / fx``, ``Y = (y - cy) Z / fy`` with the
Middlebury calibration (``cam0`` K in px, ``baseline`` in mm, ``doffs`` in px).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from sim.geometry.depth import calib_parameters
from sim.geometry.depth import disparity_to_depth as depth_formula
from sim.io import write_ply

__all__ = ["disparity_to_depth", "disparity_to_points", "disparity_to_ply", "render_points"]


def _colours(image, shape) -> np.ndarray:
    img = np.asarray(image)
    if img.shape[:2] != shape:
        raise ValueError(f"image shape {img.shape[:2]} differs from the disparity's {shape}")
    if img.dtype != np.uint8:
        f = img.astype(np.float64)
        if img.dtype == np.uint16:
            f = f / 65535.0
        img = (np.clip(f, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] < 3:
        raise ValueError(f"image must be grey (H, W) or RGB (H, W, 3), got {img.shape}")
    return img[:, :, :3]


def disparity_to_depth(disparity: np.ndarray, calib: Mapping) -> np.ndarray:
    """Depth Z = f B / (d + doffs) in metres (float64 (H, W)) of a left disparity map (px),
    :func:`sim.geometry.depth.disparity_to_depth` with the calibration ``calib``; NaN where
    the disparity is NaN/inf or ``d + doffs <= 0``."""
    d = np.asarray(disparity, dtype=np.float64)
    if d.ndim != 2:
        raise ValueError(f"disparity must be (H, W), got shape {d.shape}")
    fx, _, _, _, b, doffs = calib_parameters(calib)
    z = depth_formula(d, fx, b, doffs)
    return np.where(np.isfinite(z), z, np.nan)


def disparity_to_points(
    disparity: np.ndarray,
    calib: Mapping,
    *,
    image: np.ndarray | None = None,
    max_depth: float | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Back-project a left disparity map (px) to 3-D points.

    Pixels with NaN/inf disparity, ``d + doffs <= 0`` or depth beyond ``max_depth`` (m) are
    skipped. ``image`` (grey float in [0, 1], uint8, or RGB) gives per-point colours.

    Returns
    -------
    points : float64 (N, 3) in metres, left camera frame; row-major pixel order.
    colours : uint8 (N, 3) RGB, or None without ``image``.
    """
    z = disparity_to_depth(disparity, calib)
    fx, fy, cx, cy, _, _ = calib_parameters(calib)
    ok = np.isfinite(z)
    if max_depth is not None:
        ok &= z <= max_depth
    ys, xs = np.nonzero(ok)
    zz = z[ys, xs]
    pts = np.stack([(xs - cx) * zz / fx, (ys - cy) * zz / fy, zz], axis=1)
    cols = None if image is None else _colours(image, z.shape)[ys, xs]
    return pts, cols


def disparity_to_ply(path: str | os.PathLike, disparity: np.ndarray, calib: Mapping, *,
                     image: np.ndarray | None = None, max_depth: float | None = None) -> Path:
    """Back-project ``disparity`` (see :func:`disparity_to_points`) and write it as PLY."""
    pts, cols = disparity_to_points(disparity, calib, image=image, max_depth=max_depth)
    return write_ply(path, pts, cols)


def render_points(points: np.ndarray, *, yaw_deg: float = 35.0, pitch_deg: float = 20.0,
                  distance: float = 0.8, size: tuple[int, int] = (640, 480),
                  splat: int = 2) -> np.ndarray:
    """A picture of a point cloud seen from a virtual camera turned about its foreground.

    points: (N, 3) metres in the left camera frame (x right, y down, z forward). The virtual
    camera looks at the foreground (points within 25 cm of the nearest 1 %) from
    ``distance`` times its depth, turned ``yaw_deg`` about the vertical and ``pitch_deg``
    down. Points are coloured by their depth in the original camera (turbo, near = red) and
    z-buffered as ``splat`` px squares. Returns RGB uint8 (H, W, 3), black background.
    """
    from matplotlib import colormaps

    w, h = size
    img = np.zeros((h, w, 3), np.uint8)
    pts = np.asarray(points, dtype=np.float64)
    if pts.size == 0:
        return img
    near = pts[:, 2] <= np.percentile(pts[:, 2], 1) + 0.25
    centre = np.median(pts[near], axis=0)  # look at the foreground object
    yaw, pitch = np.radians(yaw_deg), np.radians(pitch_deg)
    ry = np.array([[np.cos(yaw), 0, -np.sin(yaw)], [0, 1, 0], [np.sin(yaw), 0, np.cos(yaw)]])
    rx = np.array([[1, 0, 0], [0, np.cos(pitch), np.sin(pitch)],
                   [0, -np.sin(pitch), np.cos(pitch)]])
    cam = (pts - centre) @ (rx @ ry).T + np.array([0.0, 0.0, distance * centre[2]])
    keep = cam[:, 2] > 0.05
    cam, z0 = cam[keep], pts[keep, 2]
    f = 0.9 * w
    u = np.round(f * cam[:, 0] / cam[:, 2] + (w - 1) / 2).astype(np.int64)
    v = np.round(f * cam[:, 1] / cam[:, 2] + (h - 1) / 2).astype(np.int64)
    lo, hi = np.percentile(z0, [1, 99]) if len(z0) > 1 else (z0[0], z0[0] + 1)
    t = np.clip((hi - z0) / max(hi - lo, 1e-9), 0, 1)
    rgb = (colormaps["turbo"](t)[:, :3] * 255).astype(np.uint8)
    order = np.argsort(-cam[:, 2])  # far first, near points overwrite
    for dy in range(splat):
        for dx in range(splat):
            uu, vv = u[order] + dx, v[order] + dy
            ok = (uu >= 0) & (uu < w) & (vv >= 0) & (vv < h)
            img[vv[ok], uu[ok]] = rgb[order][ok]
    return img
