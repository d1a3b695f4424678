"""From decoded projector columns to geometry: camera-projector triangulation and two-camera
matching of column maps along rectified rows."""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from .binary import is_real

__all__ = ["depth_from_columns", "pinhole_rays", "match_columns"]

#: a ray is parallel to its column plane when sin(angle) is below this
PARALLEL_SIN = 1e-6


def _matrix(value, name: str, shape: tuple[int, ...], what: str) -> np.ndarray:
    a = np.asarray(value)
    if a.shape != shape or a.dtype.kind not in "fiu":
        raise ValueError(f"{name} must be a numeric {shape} array ({what}), got shape "
                         f"{a.shape} dtype {a.dtype}")
    a = a.astype(np.float64)
    if not np.isfinite(a).all():
        raise ValueError(f"{name} holds NaN or inf; pass a finite {what}")
    return a


def _number(value, name: str, *, positive: bool) -> float:
    if not is_real(value):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not np.isfinite(value) or (positive and value <= 0):
        raise ValueError(f"{name} must be finite{' and > 0' if positive else ''}, got {value}")
    return value


def _column_map(value, name: str) -> np.ndarray:
    if not isinstance(value, np.ndarray) or value.ndim != 2 or value.dtype not in (
            np.float32, np.float64):
        got = (f"shape {value.shape} dtype {value.dtype}" if isinstance(value, np.ndarray)
               else type(value).__name__)
        raise ValueError(f"{name} must be a float32 / float64 (H, W) map of projector columns "
                         f"(NaN = invalid), got {got}")
    return np.ascontiguousarray(value)


def pinhole_rays(K, shape) -> np.ndarray:
    """float64 (H, W, 3): the camera-frame direction through each pixel centre of an
    undistorted pinhole camera with intrinsics ``K``, scaled to z = 1 (x right, y down)."""
    K = _matrix(K, "K", (3, 3), "camera matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
    if not (K[0, 0] > 0 and K[1, 1] > 0 and K[1, 0] == 0 and np.allclose(K[2], (0, 0, 1))):
        raise ValueError(f"K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, "
                         f"got {K.tolist()}")
    if (not isinstance(shape, (tuple, list)) or len(shape) != 2 or not all(
            isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n > 0
            for n in shape)):
        raise ValueError(f"shape must be (H, W) with positive integers, got {shape!r}")
    h, w = int(shape[0]), int(shape[1])
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    ry = (y - K[1, 2]) / K[1, 1]
    rx = (x - K[0, 2] - K[0, 1] * ry) / K[0, 0]
    return np.stack([rx, ry, np.ones_like(rx)], axis=-1)


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _depth_kernel(column, rays, rot, t, focal, cx, out):
    h, w = column.shape
    for y in prange(h):
        for x in range(w):
            out[y, x] = np.nan
            u = np.float64(column[y, x])
            r0, r1, r2 = rays[y, x, 0], rays[y, x, 1], rays[y, x, 2]
            if u != u or r0 != r0 or r1 != r1 or r2 != r2:
                continue
            a = (u - cx) / focal
            m0 = rot[0, 0] * r0 + rot[0, 1] * r1 + rot[0, 2] * r2
            m2 = rot[2, 0] * r0 + rot[2, 1] * r1 + rot[2, 2] * r2
            # plane of column u in projector coordinates: x_p - a z_p = 0, normal (1, 0, -a)
            denom = m0 - a * m2
            norm = math.sqrt(1.0 + a * a) * math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
            if not abs(denom) > PARALLEL_SIN * norm:
                continue
            z = (a * t[2] - t[0]) / denom
            if not (z > 0 and z * m2 + t[2] > 0):
                continue
            out[y, x] = z


def depth_from_columns(column, rays, rotation, translation, proj_focal, proj_cx) -> np.ndarray:
    """float32 (H, W): the camera-z depth in metres (units of ``translation``) of the point
    where each camera ray meets the plane of its projector column.

    ``column``: (H, W) projector columns u (float, NaN = invalid); ``rays``: float (H, W, 3)
    camera-frame directions with z = 1 (:func:`pinhole_rays`); ``rotation`` (3, 3) and
    ``translation`` (3,) map camera to projector coordinates, X_p = R X_c + t; the projector
    is a pinhole whose column u has x_p / z_p = (u - proj_cx) / proj_focal. NaN where the
    column or ray is NaN, the ray is parallel to the plane (sin angle < 1e-6) or the point is
    not in front of both devices. Computed in float64.
    """
    column = _column_map(column, "column")
    rays = np.asarray(rays)
    if rays.shape != (*column.shape, 3) or rays.dtype.kind != "f":
        raise ValueError(f"rays must be a float (H, W, 3) array matching column {column.shape}"
                         f", got shape {rays.shape} dtype {rays.dtype}")
    z = rays[..., 2]
    if np.any(np.abs(z[np.isfinite(z)] - 1.0) > 1e-9):
        raise ValueError("rays must have z = 1 (so the ray parameter is the camera z); pass "
                         "rays / rays[..., 2:3]")
    R = _matrix(rotation, "rotation", (3, 3), "rotation, camera to projector")
    if not (np.allclose(R @ R.T, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0):
        raise ValueError("rotation must be a proper rotation matrix (R R^T = I, det R = +1) "
                         "mapping camera to projector coordinates")
    t = _matrix(translation, "translation", (3,), "camera to projector translation")
    focal = _number(proj_focal, "proj_focal", positive=True)
    cx = _number(proj_cx, "proj_cx", positive=False)
    out = np.empty(column.shape, np.float32)
    _depth_kernel(column, np.ascontiguousarray(rays, np.float64), R, t, focal, cx, out)
    return out


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _match_kernel(left, right, min_disp, max_disp, max_step, out):
    h, w = left.shape
    for y in prange(h):
        prev = np.nan
        for x in range(w):
            out[y, x] = np.nan
            c = np.float64(left[y, x])
            if c != c:
                prev = np.nan
                continue
            best = np.inf
            best_d = np.nan
            lo = max(0, x - max_disp + 1)
            hi = min(w - 1, x - min_disp)
            for xr in range(lo, hi):  # the pair (xr, xr + 1), both in [lo, hi]
                a = np.float64(right[y, xr])
                b = np.float64(right[y, xr + 1])
                if not ((a <= c <= b) or (b <= c <= a)):  # also false for NaN
                    continue
                gap = abs(b - a)
                if gap > max_step:
                    continue
                t = 0.5 if gap == 0 else (c - a) / (b - a)
                d = x - (xr + t)
                score = max(abs(a - c), abs(b - c))
                if score < best:
                    best, best_d = score, d
                elif score == best and prev == prev:
                    if abs(d - prev) < abs(best_d - prev):
                        best_d = d
            out[y, x] = best_d
            prev = best_d


def match_columns(column_left, column_right, max_disp, *, min_disp=0,
                  max_step=None) -> np.ndarray:
    """float32 (H, W): the left-view disparity x_left - x_right (px) of rectified column maps.

    For each left pixel x with projector column c, every neighbouring pair (x', x' + 1) of
    valid right pixels inside [x - max_disp + 1, x - min_disp] whose columns bracket c
    (either order, so a decreasing code works) is a candidate; the sub-pixel x_r interpolates
    linearly between them (the middle for a flat pair), so disparities lie in
    [min_disp, max_disp - 1]. The candidate whose farther end column is nearest c wins (a
    bracket across a jump of the code loses to a local one); ties go to the disparity nearest
    the previous pixel's in the row, then to the larger disparity. ``max_step``: the largest
    column step |colR(x' + 1) - colR(x')| a bracket may span (None: any). NaN where no
    candidate. Piecewise-constant maps (stripe centres) match only to within a stripe; use
    phase columns for sub-pixel disparities.
    """
    left = _column_map(column_left, "column_left")
    right = _column_map(column_right, "column_right")
    if left.shape != right.shape:
        raise ValueError(f"column_left {left.shape} and column_right {right.shape} must have "
                         "the same shape (a rectified pair)")
    for name, v in (("max_disp", max_disp), ("min_disp", min_disp)):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
            raise ValueError(f"{name} must be an integer number of px, got {v!r}")
    if min_disp < 0 or max_disp <= min_disp:
        raise ValueError(f"need 0 <= min_disp < max_disp, got min_disp={min_disp}, "
                         f"max_disp={max_disp}; disparities min_disp .. max_disp - 1 are "
                         "searched")
    step = np.inf if max_step is None else _number(max_step, "max_step", positive=True)
    out = np.empty(left.shape, np.float32)
    _match_kernel(left, right, int(min_disp), int(max_disp), step, out)
    return out
