"""Calibrating a stereo rig from rendered board views with OpenCV, and the errors of the
result against the rig's truth.

:func:`calibrate_rig` detects the corners of every view (:mod:`~experiments.calibration.
detection`), runs ``cv2.calibrateCamera`` per camera and ``cv2.stereoCalibrate`` on the pair,
drops views that fit :data:`OUTLIER_VIEW_FACTOR` x worse than the median, and returns a
:class:`sim.geometry.calibration.StereoCalibration`; :func:`calibration_errors` compares it
with the rig's truth.

Frames (``docs/rig.md``): board frame = the OpenCV object frame, origin at inner corner 0
(ChArUco: at the outer corner of the first square, OpenCV's ChArUco frame), x along a row of
corners, y down the columns, z = 0 on the board; a pose maps board to world, ``x_world = R @
x_board + t``. Pixels: OpenCV (pixel centres at integers). Units: metres, px, degrees.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from experiments.calibration.detection import (
    CHARUCO_MIN_CORNERS,
    charuco_detector,
    detect_charuco,
    detect_corners,
)
from experiments.calibration.targets import CharucoTarget, Target
from sim.geometry import Rig
from sim.geometry.calibration import CameraCalibration, StereoCalibration

__all__ = ["calibrate_camera", "calibrate_rig", "calibration_errors", "OUTLIER_VIEW_FACTOR"]


#: a view whose per-view rms (the worse camera's) exceeds this times the median is dropped
OUTLIER_VIEW_FACTOR = 3.0

#: calibrateCamera's model: one focal length (fx / fy fixed at 1) and k1, k2, p1, p2 (k3 = 0)
_CAMERA_FLAGS = ("CALIB_FIX_ASPECT_RATIO", "CALIB_FIX_K3")


def _flag_value(names) -> int:
    import cv2

    value = 0
    for name in names:
        value |= getattr(cv2, name)
    return value


def calibrate_camera(object_points, image_points, image_size) -> CameraCalibration:
    """``cv2.calibrateCamera`` of one camera from matching lists of (N, 3) board points and
    (N, 2) pixel corners, with fx = fy and k1, k2, p1, p2 free (k3 = 0)."""
    import cv2

    obj = [np.asarray(o, np.float32).reshape(-1, 1, 3) for o in object_points]
    img = [np.asarray(p, np.float32).reshape(-1, 1, 2) for p in image_points]
    if len(obj) < 3:
        raise ValueError(f"calibrating a camera needs corners in at least 3 views, got "
                         f"{len(obj)}; render more board poses")
    w, h = image_size
    k0 = np.array([[1.0, 0, (w - 1) / 2], [0, 1.0, (h - 1) / 2], [0, 0, 1]])
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    out = cv2.calibrateCameraExtended(obj, img, (w, h), k0, np.zeros(5),
                                      flags=_flag_value(_CAMERA_FLAGS), criteria=crit)
    rms, k, dist, rvecs, tvecs = out[:5]
    per_view = np.asarray(out[7], dtype=np.float64).ravel()
    return CameraCalibration(np.asarray(k, np.float64), np.asarray(dist, np.float64).ravel(),
                             float(rms), per_view, tuple(rvecs), tuple(tvecs))


def calibrate_rig(views, board: Target, *, mode: str = "fix-intrinsic",
                  min_views: int = 3, min_corners: int = CHARUCO_MIN_CORNERS
                  ) -> StereoCalibration:
    """Calibrate a stereo pair from board images.

    views: [(left, right)] images (uint8 or float in [0, 1]) of ``board``; the views where
    either camera misses the board are dropped. A :class:`CharucoTarget` may be seen in
    part: each camera is calibrated from all the corners it found (object points chosen by
    id), stereoCalibrate from the ids found in both images, and a view sharing fewer than
    ``min_corners`` of them (or only collinear ones) is dropped
    (``StereoCalibration.too_few``). mode: "fix-intrinsic" (default:
    ``calibrateCamera`` per camera, then ``stereoCalibrate`` with CALIB_FIX_INTRINSIC for R
    and T) or "joint" (``stereoCalibrate`` refines intrinsics, distortion, R and T together,
    starting from the per-camera results). A view whose corners fit more than
    :data:`OUTLIER_VIEW_FACTOR` times worse than the median view (the per-view rms of
    ``calibrateCamera``, the worse camera's) is dropped once, and the cameras calibrated
    again without it (``StereoCalibration.rejected``). Raises ValueError with fewer than
    ``min_views`` usable views.
    """
    import cv2

    if mode not in ("fix-intrinsic", "joint"):
        raise ValueError(f"calibration mode must be 'fix-intrinsic' or 'joint', got {mode!r}")
    views = list(views)
    if not views:
        raise ValueError("no calibration views; render at least 3 board poses")
    h, w = np.asarray(views[0][0]).shape[:2]
    # per used view: (left ids, left px, right ids, right px, ids in both)
    found, too_few = _detect_views(views, board, int(min_corners))
    used = sorted(found)
    if len(used) < max(3, int(min_views)):
        raise ValueError(f"the board was found in both images of only {len(used)} of "
                         f"{len(views)} views (at least {max(3, int(min_views))} needed"
                         + (f"; {len(too_few)} dropped with fewer than {int(min_corners)} "
                            "corners in both" if too_few else "")
                         + "); render more poses, or a larger board")
    allpts = board.object_points()

    def cameras(used):
        left = calibrate_camera([allpts[found[i][0]] for i in used],
                                [found[i][1] for i in used], (w, h))
        right = calibrate_camera([allpts[found[i][2]] for i in used],
                                 [found[i][3] for i in used], (w, h))
        return left, right

    left, right = cameras(used)
    # a view whose corners fit far worse than the others holds a failed corner: drop it
    worst = np.maximum(left.per_view_rms, right.per_view_rms)
    keep = worst <= OUTLIER_VIEW_FACTOR * np.median(worst)
    rejected = tuple(i for i, k in zip(used, keep, strict=True) if not k)
    if rejected and keep.sum() >= max(3, int(min_views)):
        used = [i for i, k in zip(used, keep, strict=True) if k]
        left, right = cameras(used)
    else:
        rejected = ()
    obj, left_pts, right_pts = [], [], []
    for i in used:
        ia, pa, ib, pb, both = found[i]
        obj.append(allpts[both])
        left_pts.append(pa[np.searchsorted(ia, both)])
        right_pts.append(pb[np.searchsorted(ib, both)])
    names = ["CALIB_FIX_INTRINSIC"] if mode == "fix-intrinsic" else [
        "CALIB_USE_INTRINSIC_GUESS", *_CAMERA_FLAGS]
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    rms, k1, d1, k2, d2, r, t, _, _ = cv2.stereoCalibrate(
        [o.reshape(-1, 1, 3) for o in obj],
        [p.astype(np.float32).reshape(-1, 1, 2) for p in left_pts],
        [p.astype(np.float32).reshape(-1, 1, 2) for p in right_pts],
        left.K.copy(), left.dist.copy(), right.K.copy(), right.dist.copy(), (w, h),
        flags=_flag_value(names), criteria=crit)
    if mode == "joint":
        left = replace(left, K=np.asarray(k1, np.float64), dist=np.asarray(d1).ravel())
        right = replace(right, K=np.asarray(k2, np.float64), dist=np.asarray(d2).ravel())
    flags = {"calibrateCamera": list(_CAMERA_FLAGS), "stereoCalibrate": names}
    return StereoCalibration(left, right, np.asarray(r, np.float64),
                             np.asarray(t, np.float64).ravel(), float(rms), (int(w), int(h)),
                             tuple(used), mode, flags, rejected, tuple(too_few),
                             tuple(len(o) for o in obj))


def _detect_views(views, board: Target, min_corners: int) -> tuple[dict, list]:
    """({view: (left ids, left px, right ids, right px, ids in both)}, [ChArUco views dropped
    with too few shared corners]): the corners of each view found in both images (ids
    ascending; for the checkerboard all of them, 0 .. cols * rows - 1)."""
    found, too_few = {}, []
    if isinstance(board, CharucoTarget):
        det = charuco_detector(board)
        cv_board = board.cv_board()
        for i, (a, b) in enumerate(views):
            da, db = detect_charuco(a, board, det), detect_charuco(b, board, det)
            if da is None or db is None:
                continue
            both = np.intersect1d(da[0], db[0])
            if (len(both) < max(4, min_corners)
                    or cv_board.checkCharucoCornersCollinear(both.astype(np.int32))):
                too_few.append(i)
                continue
            found[i] = (*da, *db, both)
        return found, too_few
    ids = np.arange(board.cols * board.rows)
    for i, (a, b) in enumerate(views):
        ca, cb = detect_corners(a, board), detect_corners(b, board)
        if ca is not None and cb is not None:
            found[i] = (ids, ca, ids, cb, ids)
    return found, too_few


def _rotation_angle_deg(r: np.ndarray) -> float:
    """Angle of a rotation matrix, degrees."""
    return math.degrees(math.acos(float(np.clip((np.trace(r) - 1) / 2, -1, 1))))


def padded_distortion(coefficients) -> np.ndarray:
    """OpenCV distortion coefficients as a float64 vector of at least 5 (k1, k2, p1, p2, k3,
    then any rational / thin-prism / tilt terms): a 4-vector gets k3 = 0."""
    d = np.asarray(coefficients, dtype=np.float64).ravel()
    return np.concatenate([d, np.zeros(max(0, 5 - d.size))])


def calibration_errors(calib: StereoCalibration, rig: Rig) -> dict:
    """The calibration against the rig's truth (estimate - truth unless said otherwise).

    Per camera (``left``, ``right``): focal length (px and %, the mean of fx and fy),
    principal point (px, and its distance), each distortion coefficient k1, k2, p1, p2, k3,
    and ``distortion_shift_px``: the largest distance over the image between where the
    estimated and the true distortion put a point (same undistorted ray). Pair: baseline (m
    and %), rotation error (degrees, angle of R_est R_true^T, and its x/y/z components:
    the yaw about y shifts disparity, pitch/roll tilt rows), direction of T (degrees).
    """
    import cv2

    out = {}
    for name, cal, cam in (("left", calib.left, rig.left), ("right", calib.right, rig.right)):
        f_est = 0.5 * (cal.K[0, 0] + cal.K[1, 1])
        dist_true = padded_distortion(cam.distortion)
        dist_est = padded_distortion(cal.dist)
        # the largest shift the distortion error causes, over a grid of the image
        ys, xs = np.mgrid[0:cam.height:8, 0:cam.width:8].astype(np.float64)
        xn, yn = cam.normalized(xs.ravel(), ys.ravel())
        rays = np.stack([xn, yn, np.ones_like(xn)], 1).reshape(-1, 1, 3)
        a, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), cam.K, dist_true)
        b, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), cam.K, dist_est)
        out[name] = {
            "focal_px": {"true": cam.f, "estimated": f_est, "error": f_est - cam.f},
            "focal_error_percent": 100 * (f_est - cam.f) / cam.f,
            "fx_fy_px": [float(cal.K[0, 0]), float(cal.K[1, 1])],
            "principal_point_px": {"true": [cam.cx, cam.cy],
                                   "estimated": [float(cal.K[0, 2]), float(cal.K[1, 2])],
                                   "error": [float(cal.K[0, 2]) - cam.cx,
                                             float(cal.K[1, 2]) - cam.cy]},
            "principal_point_error_px": math.hypot(cal.K[0, 2] - cam.cx, cal.K[1, 2] - cam.cy),
            "distortion": {k: {"true": float(t), "estimated": float(e), "error": float(e - t)}
                           for k, t, e in zip(("k1", "k2", "p1", "p2", "k3"), dist_true[:5],
                                              dist_est[:5], strict=True)},
            "distortion_shift_px": float(np.linalg.norm(a - b, axis=-1).max()),
            "rms_px": cal.rms,
        }
    b_true, b_est = rig.baseline, calib.baseline
    dr = calib.R @ rig.R.T
    rvec = cv2.Rodrigues(dr)[0].ravel()
    t_true = rig.T / np.linalg.norm(rig.T)
    t_est = calib.T / np.linalg.norm(calib.T)
    out["baseline_m"] = {"true": b_true, "estimated": b_est, "error": b_est - b_true}
    out["baseline_error_percent"] = 100 * (b_est - b_true) / b_true
    out["rotation_error_deg"] = _rotation_angle_deg(dr)
    out["rotation_error_xyz_deg"] = [math.degrees(v) for v in rvec]
    out["translation_direction_error_deg"] = math.degrees(
        math.acos(float(np.clip(t_true @ t_est, -1, 1))))
    out["rms_stereo_px"] = calib.rms
    return out
