"""The error budget of a calibration: the depth error each group of calibration errors alone causes
(focal, principal point, distortion, baseline, direction of T, rotation), at depths of 1 to 3 m,
with perfect matching."""

from __future__ import annotations

import numpy as np

from experiments.calibration.calibrate import (
    StereoCalibration,
    padded_distortion,
)
from sim.geometry import Rig
from sim.geometry.rectification import point_criteria, stereo_parameters

__all__ = ["error_budget"]

#: the calibration errors :func:`error_budget` takes one at a time
BUDGET_GROUPS = ("focal", "principal_point", "distortion", "baseline", "translation_direction",
                 "rotation", "all")


def _hybrid(rig: Rig, calib: StereoCalibration, group: str) -> tuple:
    """(K1, D1, K2, D2, R, T, size): the truth with ``group`` taken from the estimate."""
    k1, d1, k2, d2, r, t, size = stereo_parameters(rig)
    k1, k2 = np.array(k1), np.array(k2)
    d1, d2 = padded_distortion(d1), padded_distortion(d2)
    e = stereo_parameters(calib)
    if group == "all":
        return e
    if group == "focal":
        k1[0, 0], k1[1, 1] = e[0][0, 0], e[0][1, 1]
        k2[0, 0], k2[1, 1] = e[2][0, 0], e[2][1, 1]
    elif group == "principal_point":
        k1[:2, 2], k2[:2, 2] = e[0][:2, 2], e[2][:2, 2]
    elif group == "distortion":
        d1, d2 = padded_distortion(e[1]), padded_distortion(e[3])
    elif group == "baseline":
        t = t / np.linalg.norm(t) * np.linalg.norm(e[5])
    elif group == "translation_direction":
        t = e[5] / np.linalg.norm(e[5]) * np.linalg.norm(t)
    elif group == "rotation":
        r = e[4]
    else:
        raise ValueError(f"unknown error group {group!r}; pass one of {', '.join(BUDGET_GROUPS)}")
    return k1, d1, k2, d2, r, t, size


def error_budget(rig: Rig, calib: StereoCalibration, *, alpha: float = 0.0,
                 depths=(1.0, 1.5, 2.0, 2.5, 3.0), grid: tuple[int, int] = (16, 12)) -> list:
    """What each calibration error alone does to depth, with perfect matching.

    For each group of :data:`BUDGET_GROUPS` (the truth with that group of parameters taken
    from ``calib``; "all" = the whole estimate): true points on a ``grid`` of left pixels at
    each camera-z depth of ``depths`` (m) are projected through the true cameras, rectified
    and triangulated with that calibration (``cv2.undistortPoints``, Q). Returns
    [{group, depth_rms_m: {Z: rms of the left-camera depth error}, depth_mean_m, vertical_rms_px
    (y_l - y_r of the true correspondences)}].
    """
    import cv2

    w, h = rig.left.size
    gx = np.linspace(0.08 * (w - 1), 0.92 * (w - 1), grid[0])
    gy = np.linspace(0.08 * (h - 1), 0.92 * (h - 1), grid[1])
    xs, ys = (a.ravel() for a in np.meshgrid(gx, gy))
    rows = []
    for group in BUDGET_GROUPS:
        k1, d1, k2, d2, r, t, size = _hybrid(rig, calib, group)
        r1, r2, p1, p2, q, _, _ = cv2.stereoRectify(
            np.asarray(k1, float), np.asarray(d1, float), np.asarray(k2, float),
            np.asarray(d2, float), tuple(size), np.asarray(r, float),
            np.asarray(t, float).reshape(3, 1), flags=cv2.CALIB_ZERO_DISPARITY, alpha=alpha)
        rms, mean, vert = {}, {}, []
        for z in depths:
            world = rig.left.backproject(xs, ys, np.full(xs.shape, float(z)))
            ql, qr = rig.left.project(world), rig.right.project(world)
            seen = (np.isfinite(qr).all(1) & (qr[:, 0] >= 0) & (qr[:, 0] <= w - 1)
                    & (qr[:, 1] >= 0) & (qr[:, 1] <= h - 1))
            pl = cv2.undistortPoints(ql[seen].reshape(-1, 1, 2), np.asarray(k1, float),
                                     np.asarray(d1, float), R=r1, P=p1,
                                     criteria=point_criteria()).reshape(-1, 2)
            pr = cv2.undistortPoints(qr[seen].reshape(-1, 1, 2), np.asarray(k2, float),
                                     np.asarray(d2, float), R=r2, P=p2,
                                     criteria=point_criteria()).reshape(-1, 2)
            disp = pl[:, 0] - pr[:, 0]
            xyz = cv2.perspectiveTransform(np.c_[pl, disp].reshape(-1, 1, 3), q).reshape(-1, 3)
            z_left = (xyz @ r1)[:, 2]  # rectified -> left camera frame: R1^T x
            err = z_left - rig.left.world_to_camera(world[seen])[:, 2]
            rms[str(z)] = root_mean_square(err)
            mean[str(z)] = float(err.mean())
            vert.append(pl[:, 1] - pr[:, 1])
        rows.append({"group": group, "depth_rms_m": rms, "depth_mean_m": mean,
                     "vertical_rms_px": root_mean_square(np.concatenate(vert))})
    return rows


def root_mean_square(a) -> float:
    a = np.asarray(a, dtype=np.float64)
    return float(np.sqrt(np.mean(a ** 2))) if a.size else float("nan")
