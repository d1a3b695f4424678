"""Calibrating the projector as a camera from Gray-coded board views (Moreno & Taubin, "Simple,
accurate, and robust projector-camera calibration", 3DIMPVT 2012), and depth by triangulating
decoded projector columns through the calibrated camera and projector.

Each board pose is rendered under the complementary Gray code of columns and rows
(``gray-complementary``, ``rows=1``); the left camera's frames are decoded into projector
columns and rows, and around every board corner the camera -> projector map is fitted with a
homography (the board is a plane) from the decoded pixels within a window, which puts the
corner in projector pixels. ``cv2.calibrateCamera`` then calibrates the projector (one focal
length; the principal point at the image centre and no distortion, the renderer's projector
model) and ``cv2.stereoCalibrate`` (intrinsics fixed) the left camera -> projector pose.
Frames, pixels and units as :mod:`experiments.calibration.calibrate`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from experiments.calibration.detection import detect_corners
from experiments.calibration.targets import (
    CALIBRATION_SENSOR,
    CheckerBoard,
    Target,
    board_scene,
)
from sim.geometry import Rig

__all__ = ["ProjectorCalibration", "render_board_codes", "corners_in_projector",
           "calibrate_projector", "projector_errors", "projector_depth", "projector_stage",
           "HOMOGRAPHY_WINDOW_PX", "CODE_STRIPE_PX"]

#: half-size of the window (camera px) of decoded pixels each corner's homography is fitted to
HOMOGRAPHY_WINDOW_PX = 12
#: the least decoded pixels in a corner's window (else the corner is left out)
MIN_WINDOW_PIXELS = 40
#: the Gray code's stripe width (projector px) of the board views: 2 px is 1.25 camera px at the
#: default rig, whose finest decoded plane (2 stripes) the lenses still resolve
CODE_STRIPE_PX = 2


@dataclass(frozen=True)
class ProjectorCalibration:
    """The projector calibrated as a camera: K (3, 3) px, R (3, 3) and T (3,) metres, left
    camera -> projector (X_p = R X_left + T); rms_px of ``cv2.calibrateCamera`` (projector)
    and of ``cv2.stereoCalibrate``; views used and corners per view."""

    K: np.ndarray
    R: np.ndarray
    T: np.ndarray
    size: tuple[int, int]
    rms_px: float
    stereo_rms_px: float
    views: tuple[int, ...]
    corners: tuple[int, ...]

    def to_dict(self) -> dict:
        return {"K": self.K.tolist(), "R": self.R.tolist(), "T": self.T.tolist(),
                "size": list(self.size), "rms_px": self.rms_px,
                "stereo_rms_px": self.stereo_rms_px, "views": list(self.views),
                "corners": list(self.corners)}


def render_board_codes(rig: Rig, board: Target, poses, *, seed: int = 0, spp: int = 1,
                       cache=True, optics="default") -> list[dict]:
    """Per pose: {"image": uint8 (H, W) left view under the black frame (ambient light only,
    for the corners), "column", "row": float32 (H, W) decoded projector coordinates of the left
    view (NaN where not decoded)}; pose k's noise is seeded with (seed, 2000 + k)."""
    from experiments.harness.decode import decode_source
    from sim.patterns import pattern_set
    from sim.render import RenderSettings, render_capture

    p = rig.projector
    code = pattern_set("gray-complementary", width=p.width, height=p.height,
                       stripe_px=CODE_STRIPE_PX, rows=1)
    black = code.params["decode"]["black"]
    out = []
    for k, pose in enumerate(poses):
        cap = render_capture(board_scene(board, pose), rig, code, sensor=CALIBRATION_SENSOR,
                             seed=(int(seed), 2000 + k),
                             settings=RenderSettings(spp=spp, optics=optics), cache=cache)
        found = decode_source(cap)
        out.append({"image": cap.left[black], "column": found.column[0],
                    "row": found.row[0]})
    return out


def corners_in_projector(corners: np.ndarray, column: np.ndarray, row: np.ndarray, *,
                         window: int = HOMOGRAPHY_WINDOW_PX) -> np.ndarray:
    """(N, 2) projector (column, row) of camera-pixel ``corners`` (N, 2): the local homography
    of the decoded pixels within ``window`` px of each corner applied to it; NaN where fewer
    than :data:`MIN_WINDOW_PIXELS` pixels decode there."""
    import cv2

    h, w = column.shape
    out = np.full((len(corners), 2), np.nan)
    for i, (x, y) in enumerate(np.asarray(corners, np.float64)):
        x0, x1 = max(0, int(x) - window), min(w, int(x) + window + 1)
        y0, y1 = max(0, int(y) - window), min(h, int(y) + window + 1)
        c, r = column[y0:y1, x0:x1], row[y0:y1, x0:x1]
        ok = np.isfinite(c) & np.isfinite(r)
        if ok.sum() < MIN_WINDOW_PIXELS:
            continue
        ys, xs = np.nonzero(ok)
        cam = np.stack([xs + x0, ys + y0], -1).astype(np.float64)
        proj = np.stack([c[ok], r[ok]], -1).astype(np.float64)
        hom, _ = cv2.findHomography(cam, proj, 0)
        if hom is None:
            continue
        q = hom @ np.array([x, y, 1.0])
        out[i] = q[:2] / q[2]
    return out


def calibrate_projector(codes: list[dict], board: Target, camera_K: np.ndarray,
                        camera_dist: np.ndarray, projector_size: tuple[int, int]
                        ) -> ProjectorCalibration:
    """The projector's calibration from :func:`render_board_codes` views of a checkerboard
    and the left camera's calibration (K, distortion). ValueError with fewer than 3 views in
    which the board's corners are found and decoded."""
    import cv2

    if not isinstance(board, CheckerBoard):
        raise ValueError("projector calibration takes the checkerboard target (its corners are "
                         "found in every view); pass target checkerboard")
    allpts = board.object_points()
    obj, cam_pts, proj_pts, used = [], [], [], []
    for k, view in enumerate(codes):
        corners = detect_corners(view["image"], board)
        if corners is None:
            continue
        proj = corners_in_projector(corners, view["column"], view["row"])
        keep = np.isfinite(proj).all(1)
        if keep.sum() < 6:
            continue
        obj.append(allpts[keep].reshape(-1, 1, 3))
        cam_pts.append(corners[keep].astype(np.float32).reshape(-1, 1, 2))
        proj_pts.append(proj[keep].astype(np.float32).reshape(-1, 1, 2))
        used.append(k)
    if len(used) < 3:
        raise ValueError(f"the board's corners were found and decoded in {len(used)} of "
                         f"{len(codes)} views (3 needed); render more poses")
    wp, hp = projector_size
    guess = float(camera_K[0, 0]) * wp / max(1.0, 2 * float(camera_K[0, 2]))
    k0 = np.array([[guess, 0, (wp - 1) / 2], [0, guess, (hp - 1) / 2], [0, 0, 1.0]])
    flags = (cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_PRINCIPAL_POINT
             | cv2.CALIB_FIX_ASPECT_RATIO | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K1
             | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    rms, kp, dp, _, _ = cv2.calibrateCamera(obj, proj_pts, (wp, hp), k0, np.zeros(5),
                                            flags=flags, criteria=crit)
    srms, _, _, _, _, r, t, _, _ = cv2.stereoCalibrate(
        obj, cam_pts, proj_pts, np.asarray(camera_K, np.float64),
        np.asarray(camera_dist, np.float64), kp, dp, (wp, hp),
        flags=cv2.CALIB_FIX_INTRINSIC, criteria=crit)
    return ProjectorCalibration(np.asarray(kp, np.float64), np.asarray(r, np.float64),
                                np.asarray(t, np.float64).ravel(), (int(wp), int(hp)),
                                float(rms), float(srms), tuple(used),
                                tuple(len(o) for o in obj))


def projector_errors(calib: ProjectorCalibration, rig: Rig) -> dict:
    """The calibration against the truth: focal length (px, relative), rotation (degrees),
    translation (mm) and its direction (degrees)."""
    r_true, t_true = rig.projector_pose()
    f_true = rig.projector.focal
    f = float(calib.K[0, 0])
    cos = (np.trace(calib.R.T @ r_true) - 1) / 2
    t = calib.T
    direction = float(np.dot(t, t_true) / (np.linalg.norm(t) * np.linalg.norm(t_true)))
    return {"focal_px": f, "focal_true_px": f_true, "focal_rel": f / f_true - 1,
            "rotation_deg": math.degrees(math.acos(min(1.0, max(-1.0, cos)))),
            "translation_mm": 1e3 * float(np.linalg.norm(t - t_true)),
            "translation_true_mm": 1e3 * float(np.linalg.norm(t_true)),
            "direction_deg": math.degrees(math.acos(min(1.0, max(-1.0, direction)))),
            "rms_px": calib.rms_px, "stereo_rms_px": calib.stereo_rms_px,
            "views": len(calib.views)}


def projector_depth(column: np.ndarray, camera_K: np.ndarray, camera_dist: np.ndarray,
                    calib: ProjectorCalibration) -> np.ndarray:
    """float32 (H, W) left camera-z depth (m) of decoded projector ``column`` (H, W),
    triangulated through the calibrated camera (undistorted rays) and projector."""
    import cv2

    from stereo.decoding import depth_from_columns

    h, w = column.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    pts = np.stack([xs.ravel(), ys.ravel()], -1).reshape(-1, 1, 2)
    und = cv2.undistortPoints(pts, np.asarray(camera_K, np.float64),
                              np.asarray(camera_dist, np.float64)).reshape(h, w, 2)
    rays = np.concatenate([und, np.ones((h, w, 1))], -1)
    return depth_from_columns(column, rays, calib.R, calib.T, float(calib.K[0, 0]),
                              float(calib.K[0, 2]))


def _depth_scores(depth: np.ndarray, truth: np.ndarray, evaluated: np.ndarray) -> dict:
    """Coverage of the evaluated pixels, and the error (estimate - truth) over those with an
    estimate: median |relative|, mean and rms in metres."""
    n = int(evaluated.sum())
    ok = evaluated & np.isfinite(depth)
    err = depth[ok].astype(np.float64) - truth[ok].astype(np.float64)
    if not err.size:
        return {"n": n, "coverage": 0.0, "median_rel": None, "mean_m": None, "rms_m": None}
    return {"n": n, "coverage": float(ok.sum()) / max(n, 1),
            "median_rel": float(np.median(np.abs(err) / truth[ok])),
            "mean_m": float(err.mean()), "rms_m": float(np.sqrt(np.mean(err**2)))}


def projector_stage(rig: Rig, board: Target, poses, scene, camera_K: np.ndarray,
                    camera_dist: np.ndarray, *, seed: int = 0, spp: int = 4,
                    board_spp: int = 1, optics="default", cache=True, say=print) -> dict:
    """The pipeline's projector stage: calibrate the projector from Gray-coded views of the
    board at ``poses``, then decode ``scene`` under ``phase-shift`` and triangulate its left
    columns through the calibrated camera and projector, and through the true rig, each scored
    against the true depth. Returns {"calibration", "errors", "depth": {"calibrated",
    "exact"}, "settings"}."""
    from experiments.harness.decode import decode_source
    from sim.patterns import pattern_set
    from sim.render import RenderSettings, render_capture
    from sim.sensor import SensorModel

    p = rig.projector
    say(f"pipeline: rendering the board under the Gray code at {len(poses)} poses")
    codes = render_board_codes(rig, board, poses, seed=seed, spp=board_spp, cache=cache,
                               optics=optics)
    say("pipeline: calibrating the projector")
    calib = calibrate_projector(codes, board, camera_K, camera_dist, (p.width, p.height))
    phase = pattern_set("phase-shift", width=p.width, height=p.height)
    say(f"pipeline: rendering {scene.name} under phase-shift, decoding, triangulating")
    cap = render_capture(scene, rig, phase, sensor=SensorModel(), seed=(int(seed), 3000),
                         settings=RenderSettings(spp=spp, optics=optics), cache=cache)
    found = decode_source(cap)
    gt = cap.gt_left[0]
    calibrated = projector_depth(found.column[0], camera_K, camera_dist, calib)
    return {"calibration": calib.to_dict(), "errors": projector_errors(calib, rig),
            "depth": {"calibrated": _depth_scores(calibrated, gt.depth, gt.evaluated),
                      "exact": _depth_scores(found.depth, gt.depth, gt.evaluated)},
            "settings": {"code": "gray-complementary", "stripe_px": CODE_STRIPE_PX,
                         "rows": 1, "window_px": HOMOGRAPHY_WINDOW_PX,
                         "scene_pattern": "phase-shift", "n_frames_board": len(codes)}}
