"""The stereo pipeline on an unrectified rig: calibrate, rectify, match, triangulate, score.

:func:`run_pipeline` renders a checkerboard (or a ChArUco board) at seeded poses through the rig
(:mod:`experiments.calibration.calibrate`), calibrates both cameras and the pair with OpenCV, rectifies
(``cv2.stereoRectify``, ``cv2.initUndistortRectifyMap``, ``cv2.remap``), renders the scene
under a projector pattern through the same unrectified rig, matches the rectified images with
one of our engines, triangulates (``cv2.reprojectImageTo3D`` with Q) and scores the cloud
against the truth only a simulator knows. :func:`write_pipeline` writes its folder.

How the depth is scored (``docs/rig.md``, "The pipeline"): for every rectified left pixel p,
the estimated rectification map gives the raw left pixel q it shows; the exact GT depth of
the left camera, interpolated at q (inverse depth, bilinear, only where the four pixels
around q see one object, lit and seen by both cameras, with inverse depths within 2 %),
gives the true surface point X. Its true depth in the (estimated) rectified frame is
``Z = (R1 @ X_left)_z``; its true disparity is ``x_l - x_r`` of X projected through the
true cameras and rectified with the estimated calibration (what a perfect matcher would
find), and ``y_l - y_r`` is the rectification's row error. The depth error of p is
``Z_est - Z`` (Z_est from Q); the disparity error ``d_est - d_true`` predicts it as
``Z^2 / (f B) * (d_est - d_true)`` (f, B of the rectified pair); what remains is the
calibration's share.

Frames: world = the rig frame (``docs/rig.md``); the cloud and Z are in the rectified left
camera frame of the estimated calibration (metres); disparity in rectified px.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from experiments.calibration.calibrate import (
    CALIBRATION_SENSOR,
    CALIBRATION_TARGETS,
    CHARUCO_MIN_CORNERS,
    CharucoTarget,
    StereoCalibration,
    Target,
    board_poses,
    calibrate_rig,
    calibration_errors,
    padded_distortion,
    render_board_views,
)
from sim.dataset.names import CALIB, LEFT_FRAMES, RIGHT_FRAMES
from sim.geometry import Rig

__all__ = [
    "DEFAULT_SCENE",
    "TARGETS",
    "Rectification",
    "PipelineResult",
    "rectify_pair",
    "triangulate",
    "rectified_truth",
    "score_depth",
    "error_budget",
    "run_pipeline",
    "write_pipeline",
]

DEFAULT_SCENE = "slanted"

#: The issue's targets: |focal error| <= 0.5 % (each camera), |baseline error| <= 1 %, and in
#: every depth band the measured depth rms <= ``depth_ratio`` x the rms that the disparity
#: errors predict (Z^2 / (f B) per px). The 20 % allow for the linearisation and the GT
#: interpolation; fixed before the default run was measured.
TARGETS = {"focal_percent": 0.5, "baseline_percent": 1.0, "depth_ratio": 1.2}

_POINT_CRITERIA = None  # built on first use (needs cv2)


def _criteria():
    global _POINT_CRITERIA
    if _POINT_CRITERIA is None:
        import cv2

        _POINT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    return _POINT_CRITERIA


def _pair(source) -> tuple:
    """(K1, D1, K2, D2, R, T, (W, H)) of a StereoCalibration or a Rig (its truth)."""
    if isinstance(source, StereoCalibration):
        return (source.left.K, source.left.dist, source.right.K, source.right.dist, source.R,
                source.T.reshape(3), source.image_size)
    if isinstance(source, Rig):
        return (source.left.K, source.left.distortion, source.right.K,
                source.right.distortion, source.R, source.T.reshape(3), source.left.size)
    raise ValueError(f"expected a StereoCalibration or a Rig, got {type(source).__name__}")


@dataclass(frozen=True, eq=False)
class Rectification:
    """A rectified pair (``cv2.stereoRectify`` with CALIB_ZERO_DISPARITY and ``alpha``).

    R1, R2 (3x3): raw camera -> rectified camera; P1, P2 (3x4): rectified projections; Q
    (4x4): (x, y, d, 1) -> rectified left frame, metres. K1, D1, K2, D2: the intrinsics the
    rectification undistorts with. maps: (map1x, map1y, map2x, map2y) float32 (H, W), the raw
    pixel each rectified pixel samples; valid_left / valid_right: bool (H, W), rectified
    pixels that sample inside the raw image.
    """

    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray
    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    image_size: tuple[int, int]
    alpha: float
    maps: tuple
    valid_left: np.ndarray
    valid_right: np.ndarray

    @property
    def focal(self) -> float:
        """Rectified focal length, px."""
        return float(self.P1[0, 0])

    @property
    def baseline(self) -> float:
        """Rectified baseline -P2[0, 3] / P2[0, 0], metres."""
        return float(-self.P2[0, 3] / self.P2[0, 0])

    def rectify_images(self, images, view: str) -> np.ndarray:
        """(H, W) or (T, H, W) raw images of ``view`` ('left' / 'right') -> float32 rectified
        images (bilinear, 0 outside the raw image), same leading shape."""
        import cv2

        mx, my = self.maps[:2] if view == "left" else self.maps[2:]
        a = np.asarray(images, dtype=np.float32)
        flat = a.reshape(-1, *a.shape[-2:])
        out = [cv2.remap(im, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=0) for im in flat]
        return np.stack(out).reshape(*a.shape[:-2], *mx.shape)

    def rectify_points(self, points, view: str) -> np.ndarray:
        """(N, 2) raw pixel coordinates of ``view`` -> (N, 2) rectified coordinates
        (``cv2.undistortPoints`` with R and P, iterated to 1e-14)."""
        import cv2

        k, d, r, p = ((self.K1, self.D1, self.R1, self.P1) if view == "left"
                      else (self.K2, self.D2, self.R2, self.P2))
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 1, 2)
        if len(pts) == 0:
            return np.zeros((0, 2))
        return cv2.undistortPoints(pts, k, d, R=r, P=p, criteria=_criteria()).reshape(-1, 2)

    def calib(self, ndisp: int) -> dict:
        """Middlebury calib dict of the rectified pair (``sim.io.write_calib_txt``):
        doffs 0 (CALIB_ZERO_DISPARITY), baseline in mm."""
        w, h = self.image_size
        k = np.array(self.P1[:, :3], dtype=np.float64)
        return {"cam0": k, "cam1": np.array(self.P2[:, :3], dtype=np.float64), "doffs": 0.0,
                "baseline": self.baseline * 1000.0, "width": w, "height": h,
                "ndisp": int(ndisp), "isint": 0, "vmin": 0.0, "vmax": float(ndisp - 1)}


def rectify_pair(source, *, alpha: float = 0.0) -> Rectification:
    """Rectify the pair of ``source`` (a StereoCalibration, or a Rig for its true geometry).

    alpha: ``cv2.stereoRectify``'s free scaling, 0 (only valid pixels, zoomed) .. 1 (every
    raw pixel kept). The rectified images keep the raw size.
    """
    import cv2

    if not (np.isfinite(alpha) and 0 <= alpha <= 1):
        raise ValueError(f"alpha must be in [0, 1], got {alpha!r}")
    k1, d1, k2, d2, r, t, size = _pair(source)
    k1, k2 = (np.asarray(k, np.float64) for k in (k1, k2))
    d1, d2 = (np.asarray(d, np.float64).ravel() for d in (d1, d2))
    r1, r2, p1, p2, q, _, _ = cv2.stereoRectify(
        k1, d1, k2, d2, tuple(size), np.asarray(r, np.float64),
        np.asarray(t, np.float64).reshape(3, 1), flags=cv2.CALIB_ZERO_DISPARITY, alpha=alpha)
    maps = []
    valid = []
    w, h = size
    for k, d, rr, p in ((k1, d1, r1, p1), (k2, d2, r2, p2)):
        mx, my = cv2.initUndistortRectifyMap(k, d, rr, p, tuple(size), cv2.CV_32FC1)
        maps += [mx, my]
        valid.append((mx >= 0) & (mx <= w - 1) & (my >= 0) & (my <= h - 1))
    return Rectification(r1, r2, p1, p2, q, k1, d1, k2, d2, (int(w), int(h)), float(alpha),
                         tuple(maps), valid[0], valid[1])


def triangulate(disparity: np.ndarray, rect: Rectification) -> np.ndarray:
    """(H, W, 3) float32 points in the rectified left frame (metres) from a rectified
    disparity map, ``cv2.reprojectImageTo3D`` with Q; NaN where the disparity is NaN or <= 0."""
    import cv2

    d = np.asarray(disparity, dtype=np.float32)
    ok = np.isfinite(d) & (d > 0)
    pts = cv2.reprojectImageTo3D(np.where(ok, d, 1.0).astype(np.float32), rect.Q)
    pts[~ok] = np.nan
    return pts


def rectified_truth(rig: Rig, rect: Rectification, gt) -> dict:
    """The truth on the rectified left grid (see the module docstring).

    gt: the left camera's ``ViewGroundTruth`` (raw grid). Returns float64 (H, W) arrays
    ``depth`` (true Z in the rectified left frame, m), ``disparity`` (true rectified
    correspondence x_l - x_r, px), ``vertical`` (y_l - y_r, px) and ``ideal_disparity``
    (f B / Z of the rectified pair, px), NaN where ``valid`` (bool (H, W)) is False.
    """
    mx, my = rect.maps[0].astype(np.float64), rect.maps[1].astype(np.float64)
    h, w = gt.depth.shape
    x0, y0 = np.floor(mx), np.floor(my)
    inside = rect.valid_left & (x0 >= 0) & (y0 >= 0) & (x0 < w - 1) & (y0 < h - 1)
    xi = np.where(inside, x0, 0).astype(np.int64)
    yi = np.where(inside, y0, 0).astype(np.int64)
    fx, fy = mx - x0, my - y0
    ev = gt.evaluated
    depth = np.asarray(gt.depth, np.float64)
    oid = gt.object_id
    corners = [(yi, xi), (yi, xi + 1), (yi + 1, xi), (yi + 1, xi + 1)]
    ok = inside.copy()
    inv = []
    for yy, xx in corners:
        ok &= ev[yy, xx] & (oid[yy, xx] == oid[yi, xi])
        inv.append(np.where(np.isfinite(depth[yy, xx]), 1.0 / depth[yy, xx], 0.0))
    inv = np.stack(inv)
    with np.errstate(invalid="ignore", divide="ignore"):
        ok &= (inv.max(0) - inv.min(0)) <= 0.02 * inv.mean(0)
        z_raw = 1.0 / ((1 - fy) * ((1 - fx) * inv[0] + fx * inv[1])
                       + fy * ((1 - fx) * inv[2] + fx * inv[3]))
    ys, xs = np.nonzero(ok)
    q = np.stack([mx[ys, xs], my[ys, xs]], 1)
    world = rig.left.backproject(q[:, 0], q[:, 1], z_raw[ys, xs])
    x_rect = rig.left.world_to_camera(world) @ rect.R1.T
    qr = rig.right.project(world)
    seen = (np.isfinite(qr).all(1) & (qr[:, 0] >= 0) & (qr[:, 0] <= rig.right.width - 1)
            & (qr[:, 1] >= 0) & (qr[:, 1] <= rig.right.height - 1))
    pl = rect.rectify_points(q, "left")
    pr = np.full_like(pl, np.nan)
    pr[seen] = rect.rectify_points(qr[seen], "right")
    out = {k: np.full((h, w), np.nan) for k in ("depth", "disparity", "vertical",
                                                 "ideal_disparity")}
    out["depth"][ys, xs] = x_rect[:, 2]
    out["disparity"][ys, xs] = pl[:, 0] - pr[:, 0]
    out["vertical"][ys, xs] = pl[:, 1] - pr[:, 1]
    out["ideal_disparity"][ys, xs] = rect.focal * rect.baseline / x_rect[:, 2]
    valid = np.zeros((h, w), bool)
    valid[ys[seen], xs[seen]] = True
    for k in out:
        out[k][~valid] = np.nan
    out["valid"] = valid
    return out


def _rms(a) -> float:
    a = np.asarray(a, dtype=np.float64)
    return float(np.sqrt(np.mean(a ** 2))) if a.size else float("nan")


def score_depth(disparity: np.ndarray, points: np.ndarray, truth: dict, rect: Rectification, *,
                band_m: float = 0.25, outlier_px: float = 1.0) -> dict:
    """Measured depth error against the one the disparity error predicts, per depth band.

    Pixels: ``truth['valid']`` with an estimate. Outliers (``|d_est - d_true| > outlier_px``)
    are counted and left out of the rms (a wrong match is not a disparity accuracy). Per band
    of true depth [z, z + band_m): ``n``, ``disparity_rms_px``, ``predicted_depth_rms_m``
    (rms of Z^2 / (f B) * (d_est - d_true)), ``measured_depth_rms_m`` (rms of Z_est - Z),
    ``measured_depth_mean_m``, ``calibration_bias_m`` and ``calibration_rms_m`` (mean and
    rms of Z^2 / (f B) * (d_ideal - d_true): the depth error a perfect matcher would make,
    which varies over the image), ``vertical_rms_px`` and
    ``ratio`` = measured / predicted. ``overall`` holds the same over all inliers, with
    ``coverage`` (estimated / scored pixels) and ``outlier_share``.
    """
    d = np.asarray(disparity, dtype=np.float64)
    valid = truth["valid"]
    est = valid & np.isfinite(d) & np.isfinite(points[..., 2])
    e_d = d - truth["disparity"]
    inlier = est & (np.abs(e_d) <= outlier_px)
    z = truth["depth"]
    k = z ** 2 / (rect.focal * rect.baseline)
    e_z = points[..., 2].astype(np.float64) - z
    pred = k * e_d
    bias = k * (truth["ideal_disparity"] - truth["disparity"])

    def stats(sel) -> dict:
        n = int(sel.sum())
        p, m = _rms(pred[sel]), _rms(e_z[sel])
        return {"n": n, "disparity_rms_px": _rms(e_d[sel]), "predicted_depth_rms_m": p,
                "measured_depth_rms_m": m,
                "measured_depth_mean_m": float(e_z[sel].mean()) if n else float("nan"),
                "calibration_bias_m": float(bias[sel].mean()) if n else float("nan"),
                "calibration_rms_m": _rms(bias[sel]),
                "vertical_rms_px": _rms(truth["vertical"][sel]),
                "ratio": m / p if n and p > 0 else float("nan")}

    bands = []
    if inlier.any():
        lo = math.floor(np.nanmin(z[inlier]) / band_m) * band_m
        hi = np.nanmax(z[inlier])
        while lo <= hi:
            sel = inlier & (z >= lo) & (z < lo + band_m)
            if sel.sum() >= 20:
                bands.append({"band_m": [round(lo, 6), round(lo + band_m, 6)], **stats(sel)})
            lo += band_m
    overall = stats(inlier)
    overall["coverage"] = float(est.sum() / valid.sum()) if valid.any() else float("nan")
    overall["outlier_share"] = float((est & ~inlier).sum() / est.sum()) if est.any() else 0.0
    overall["n_scored"] = int(valid.sum())
    return {"bands": bands, "overall": overall, "outlier_px": outlier_px, "band_m": band_m,
            "focal_px": rect.focal, "baseline_m": rect.baseline}


#: the calibration errors :func:`error_budget` takes one at a time
BUDGET_GROUPS = ("focal", "principal_point", "distortion", "baseline", "translation_direction",
                 "rotation", "all")


def _hybrid(rig: Rig, calib: StereoCalibration, group: str) -> tuple:
    """(K1, D1, K2, D2, R, T, size): the truth with ``group`` taken from the estimate."""
    k1, d1, k2, d2, r, t, size = _pair(rig)
    k1, k2 = np.array(k1), np.array(k2)
    d1, d2 = padded_distortion(d1), padded_distortion(d2)
    e = _pair(calib)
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
                                     criteria=_criteria()).reshape(-1, 2)
            pr = cv2.undistortPoints(qr[seen].reshape(-1, 1, 2), np.asarray(k2, float),
                                     np.asarray(d2, float), R=r2, P=p2,
                                     criteria=_criteria()).reshape(-1, 2)
            disp = pl[:, 0] - pr[:, 0]
            xyz = cv2.perspectiveTransform(np.c_[pl, disp].reshape(-1, 1, 3), q).reshape(-1, 3)
            z_left = (xyz @ r1)[:, 2]  # rectified -> left camera frame: R1^T x
            err = z_left - rig.left.world_to_camera(world[seen])[:, 2]
            rms[str(z)] = _rms(err)
            mean[str(z)] = float(err.mean())
            vert.append(pl[:, 1] - pr[:, 1])
        rows.append({"group": group, "depth_rms_m": rms, "depth_mean_m": mean,
                     "vertical_rms_px": _rms(np.concatenate(vert))})
    return rows


@dataclass(frozen=True, eq=False)
class PipelineResult:
    """Everything :func:`run_pipeline` computed (plain data; :func:`write_pipeline` writes it).

    rig: the true rig; calibration: the OpenCV estimate; errors: :func:`calibration_errors`;
    rectification: of the estimate; board_views: [(left, right)] uint8 calibration images;
    raw: (left, right) uint8 (T, H, W) pattern frames; rectified: (left, right) float32
    (T, H, W) in [0, 1]; disparity: float32 (H, W) rectified px, NaN = none; points: float32
    (H, W, 3) rectified left frame, m; ground_truth: the left camera's exact
    ``ViewGroundTruth`` (raw grid); truth: :func:`rectified_truth`; depth:
    :func:`score_depth`; budget: :func:`error_budget`; targets: {name: {value, limit, met}};
    settings: what made the run.
    """

    rig: Rig
    calibration: StereoCalibration
    errors: dict
    rectification: Rectification
    board_views: list
    raw: tuple
    rectified: tuple
    disparity: np.ndarray
    points: np.ndarray
    ground_truth: object
    truth: dict
    depth: dict
    budget: list
    targets: dict
    settings: dict = field(default_factory=dict)

    def report(self) -> dict:
        """The JSON report: settings, calibration, errors, targets, depth bands, budget."""
        return {"settings": self.settings, "calibration": self.calibration.to_dict(),
                "errors": self.errors, "targets": self.targets, "depth": self.depth,
                "error_budget": self.budget,
                "rectification": {"alpha": self.rectification.alpha,
                                  "focal_px": self.rectification.focal,
                                  "baseline_m": self.rectification.baseline,
                                  "R1": self.rectification.R1.tolist(),
                                  "R2": self.rectification.R2.tolist(),
                                  "P1": self.rectification.P1.tolist(),
                                  "P2": self.rectification.P2.tolist(),
                                  "Q": self.rectification.Q.tolist()}}


def _targets(errors: dict, depth: dict) -> dict:
    out = {}
    for cam in ("left", "right"):
        v = errors[cam]["focal_error_percent"]
        out[f"focal_{cam}"] = {"value_percent": v, "limit_percent": TARGETS["focal_percent"],
                               "met": abs(v) <= TARGETS["focal_percent"]}
    v = errors["baseline_error_percent"]
    out["baseline"] = {"value_percent": v, "limit_percent": TARGETS["baseline_percent"],
                       "met": abs(v) <= TARGETS["baseline_percent"]}
    ratios = [b["ratio"] for b in depth["bands"]]
    worst = max(ratios) if ratios else float("nan")
    out["depth"] = {"worst_band_ratio": worst, "limit_ratio": TARGETS["depth_ratio"],
                    "met": bool(ratios) and worst <= TARGETS["depth_ratio"]}
    return out


def _engine_options(engine: str, wt: int) -> dict:
    from stereo.engines import ENGINES

    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; pass one of {', '.join(ENGINES)}")
    return {"window": (5, 3, wt)} if ENGINES[engine].spacetime else {}


def _target_name(board: Target) -> str:
    return next(k for k, v in CALIBRATION_TARGETS.items() if isinstance(board, v))


def _board_settings(board: Target) -> dict:
    """The board's geometry for the report (corners, square and marker in metres)."""
    out = {"cols": board.cols, "rows": board.rows, "square_m": board.square}
    if isinstance(board, CharucoTarget):
        out |= {"marker_m": board.marker * board.square, "dictionary": board.dictionary}
    return out


def run_pipeline(scene=DEFAULT_SCENE, rig: Rig | None = None, *, scale: float = 1.0,
                 n_poses: int = 20, seed: int = 0, target: str = "checkerboard",
                 board: Target | None = None,
                 patterns: str = "snb", engine: str = "spacetime", wt: int = 3,
                 alpha: float = 0.0, mode: str = "joint", spp: int = 4,
                 board_spp: int = 1, optics="default", cache=True,
                 progress: bool = False) -> PipelineResult:
    """Calibrate, rectify, match, triangulate and score (see the module docstring).

    scene: a name or path for ``scenes.load_scene``, or a Scene. rig: the unrectified rig
    (default ``Rig.verged_default(scale)``; ``scale`` only applies to it). n_poses, seed:
    board poses (:func:`experiments.calibration.calibrate.board_poses`) and the noise of every render.
    target: "checkerboard" or "charuco" (``CALIBRATION_TARGETS``), its default board; or
    ``board``, a CheckerBoard or CharucoTarget (then ``target`` must name its kind).
    patterns: a ``sim.patterns`` family; its first ``wt`` frames are matched with ``engine``
    (a space-time engine gets a 5 x 3 x wt window). alpha: ``cv2.stereoRectify``'s. mode:
    :func:`experiments.calibration.calibrate.calibrate_rig`'s. spp, board_spp: samples per pixel of the
    scene and board renders. optics: the lenses of every render (:class:`sim.render.lens.Optics`,
    None = sharp; default the package default's).
    """
    from scenes import load_scene
    from scenes.scene import Scene
    from sim.patterns import pattern_set
    from sim.render import RenderSettings, render_capture
    from sim.sensor import SensorModel
    from stereo.engines import run_engine

    rig = Rig.verged_default(scale) if rig is None else rig
    if target not in CALIBRATION_TARGETS:
        raise ValueError(f"unknown calibration target {target!r}; pass one of "
                         f"{', '.join(CALIBRATION_TARGETS)}")
    if board is None:
        board = CALIBRATION_TARGETS[target]()
    elif not isinstance(board, CALIBRATION_TARGETS[target]):
        raise ValueError(f"board is a {type(board).__name__}, not a {target} target; pass "
                         f"target={_target_name(board)!r}")
    if isinstance(wt, bool) or int(wt) != wt or wt < 1:
        raise ValueError(f"wt must be an integer >= 1, got {wt!r}")
    options = _engine_options(engine, int(wt))
    scene = scene if isinstance(scene, Scene) else load_scene(scene)

    def say(text):
        if progress:
            import sys

            print(text, file=sys.stderr, flush=True)

    say(f"pipeline: rendering the board at {n_poses} poses")
    poses = board_poses(rig, board, n_poses, seed=seed)
    views = render_board_views(rig, board, poses, seed=seed, spp=board_spp, cache=cache,
                               optics=optics)
    say("pipeline: calibrating")
    calib = calibrate_rig(views, board, mode=mode)
    if calib.too_few:
        say(f"pipeline: {len(calib.too_few)} of {n_poses} views dropped: fewer than "
            f"{CHARUCO_MIN_CORNERS} ChArUco corners found in both images")
    errors = calibration_errors(calib, rig)
    rect = rectify_pair(calib, alpha=alpha)

    p = rig.projector
    pats = pattern_set(patterns, width=p.width, height=p.height, stripe_px=4, seed=seed)
    n_frames = max(int(wt), 1)
    say(f"pipeline: rendering {scene.name} under {patterns}")
    cap = render_capture(scene, rig, pats, n_frames=n_frames, sensor=SensorModel(),
                         seed=(int(seed), 1000), settings=RenderSettings(spp=spp, optics=optics),
                         cache=cache,
                         progress=progress)
    full = float(cap.sensor.max_dn)
    left = rect.rectify_images(cap.left.astype(np.float32) / full, "left")
    right = rect.rectify_images(cap.right.astype(np.float32) / full, "right")
    near = rig.working_range[0]
    max_disp = int(min(math.ceil(rect.focal * rect.baseline / near) + 2, rig.left.width // 2))
    say(f"pipeline: matching with {engine} (disparities 0..{max_disp - 1})")
    disp = run_engine(engine, left, right, max_disp=max_disp, **options)
    disp = np.where(rect.valid_left, disp, np.nan).astype(np.float32)
    points = triangulate(disp, rect)
    truth = rectified_truth(rig, rect, cap.gt_left[0])
    depth = score_depth(disp, points, truth, rect)
    budget = error_budget(rig, calib, alpha=alpha)
    settings = {"scene": scene.name, "rig": rig.to_dict(), "n_poses": int(n_poses),
                "views_used": len(calib.views), "views_rejected": len(calib.rejected),
                "views_found": len(calib.views) + len(calib.rejected),
                "views_too_few_corners": len(calib.too_few), "seed": int(seed),
                "target": _target_name(board), "board": _board_settings(board),
                "patterns": patterns, "stripe_px": 4, "engine": engine,
                "engine_options": {k: list(v) for k, v in options.items()}, "wt": int(wt),
                "max_disp": max_disp, "alpha": float(alpha), "mode": mode, "spp": int(spp),
                "board_spp": int(board_spp),
                "board_sensor_ambient": CALIBRATION_SENSOR.ambient}
    return PipelineResult(rig, calib, errors, rect, views, (cap.left, cap.right), (left, right),
                          disp, points, cap.gt_left[0], truth, depth, budget,
                          _targets(errors, depth), settings)


def calibration_yaml(result: PipelineResult) -> str:
    """OpenCV FileStorage YAML of the estimate: image size, K1 D1 K2 D2 R T E F (as
    ``cv2.stereoCalibrate``), R1 R2 P1 P2 Q (``cv2.stereoRectify``), the rms errors, the
    views used and the mode."""
    import cv2

    c, r = result.calibration, result.rectification
    t = c.T.reshape(3)
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    e = tx @ c.R
    f = np.linalg.inv(c.right.K).T @ e @ np.linalg.inv(c.left.K)
    fs = cv2.FileStorage(".yaml", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    fs.write("image_width", c.image_size[0])
    fs.write("image_height", c.image_size[1])
    for key, value in (("K1", c.left.K), ("D1", c.left.dist.reshape(1, -1)), ("K2", c.right.K),
                       ("D2", c.right.dist.reshape(1, -1)), ("R", c.R), ("T", t.reshape(3, 1)),
                       ("E", e), ("F", f / f[2, 2]), ("R1", r.R1), ("R2", r.R2), ("P1", r.P1),
                       ("P2", r.P2), ("Q", r.Q)):
        fs.write(key, np.asarray(value, dtype=np.float64))
    fs.write("rms_left_px", c.left.rms)
    fs.write("rms_right_px", c.right.rms)
    fs.write("rms_stereo_px", c.rms)
    fs.write("baseline_m", c.baseline)
    fs.write("alpha", r.alpha)
    fs.write("n_views", len(c.views))
    fs.write("mode", c.mode)
    return fs.releaseAndGetString()


def _fmt(v, digits=3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}f}"


def report_markdown(result: PipelineResult) -> str:
    """The Markdown report: targets, calibration vs truth, error budget, depth bands."""
    e, s, d = result.errors, result.settings, result.depth
    lines = [f"# Stereo pipeline on an unrectified rig: {s['scene']}", ""]
    solve = ("with CALIB_FIX_INTRINSIC" if s["mode"] == "fix-intrinsic"
             else "refining intrinsics, distortion, R and T together")
    b = s["board"]
    kind = (f"ChArUco board ({b['dictionary']}, {1000 * b['marker_m']:g} mm markers) "
            if "dictionary" in b else "Board ")
    few = s.get("views_too_few_corners", 0)
    lines += [f"{kind}{b['cols']} x {b['rows']} inner corners, "
              f"{1000 * b['square_m']:g} mm squares, {s['n_poses']} seeded poses "
              f"(seed {s['seed']}), found in both images in {s['views_found']}"
              + (f" ({few} more with too few corners in both)" if few else "")
              + f", {s['views_rejected']} of them dropped as outliers; calibration "
              f"mode `{s['mode']}` (calibrateCamera: fx = fy, k1 k2 p1 p2, k3 = 0; then "
              f"stereoCalibrate {solve}); rectified with alpha {s['alpha']:g}; "
              f"{s['patterns']} patterns, "
              f"{s['engine']} engine, w_t = {s['wt']}, disparities 0..{s['max_disp'] - 1}.", ""]
    lines += ["## Targets", "", "| target | value | limit | met |", "|---|---:|---:|---|"]
    t = result.targets
    for cam in ("left", "right"):
        x = t[f"focal_{cam}"]
        lines.append(f"| focal length, {cam} | {x['value_percent']:+.3f} % | "
                     f"{x['limit_percent']:g} % | {'yes' if x['met'] else 'NO'} |")
    x = t["baseline"]
    lines.append(f"| baseline | {x['value_percent']:+.3f} % | {x['limit_percent']:g} % | "
                 f"{'yes' if x['met'] else 'NO'} |")
    x = t["depth"]
    lines.append(f"| depth rms / predicted, worst band | {_fmt(x['worst_band_ratio'], 2)} | "
                 f"{x['limit_ratio']:g} | {'yes' if x['met'] else 'NO'} |")
    lines += ["", "## Calibration against the truth", "",
              f"Reprojection rms: left {e['left']['rms_px']:.3f} px, right "
              f"{e['right']['rms_px']:.3f} px, stereo {e['rms_stereo_px']:.3f} px.", "",
              "| parameter | true | estimated | error |", "|---|---:|---:|---:|"]
    for cam in ("left", "right"):
        c = e[cam]
        lines.append(f"| {cam} focal (px) | {c['focal_px']['true']:.3f} | "
                     f"{c['focal_px']['estimated']:.3f} | {c['focal_error_percent']:+.3f} % |")
        pp = c["principal_point_px"]
        lines.append(f"| {cam} principal point (px) | ({pp['true'][0]:.2f}, {pp['true'][1]:.2f})"
                     f" | ({pp['estimated'][0]:.2f}, {pp['estimated'][1]:.2f}) | "
                     f"{c['principal_point_error_px']:.2f} px |")
        for k, v in c["distortion"].items():
            lines.append(f"| {cam} {k} | {v['true']:+.5f} | {v['estimated']:+.5f} | "
                         f"{v['error']:+.5f} |")
        lines.append(f"| {cam} distortion, largest shift over the image | | | "
                     f"{c['distortion_shift_px']:.3f} px |")
    b = e["baseline_m"]
    lines.append(f"| baseline (m) | {b['true']:.5f} | {b['estimated']:.5f} | "
                 f"{e['baseline_error_percent']:+.3f} % |")
    rx, ry, rz = e["rotation_error_xyz_deg"]
    lines.append(f"| rotation R (deg) | | | {e['rotation_error_deg']:.4f} (x {rx:+.4f}, "
                 f"y {ry:+.4f}, z {rz:+.4f}) |")
    lines.append(f"| direction of T (deg) | | | {e['translation_direction_error_deg']:.3f} |")
    zs = list(result.budget[0]["depth_rms_m"])
    lines += ["", "## What each calibration error does to depth", "",
              "True points at each depth (a grid over the left image), projected through the "
              "true cameras, rectified and triangulated with the truth except the one group "
              "taken from the estimate: rms depth error in mm (perfect matching), and the rms "
              "row error y_l - y_r of the true correspondences.", "",
              "| error | " + " | ".join(f"Z = {z} m" for z in zs) + " | rows (px) |",
              "|---|" + "---:|" * (len(zs) + 1)]
    for row in result.budget:
        lines.append(f"| {row['group']} | " + " | ".join(
            _fmt(1000 * row["depth_rms_m"][z], 2) for z in zs)
                     + f" | {_fmt(row['vertical_rms_px'], 3)} |")
    o = d["overall"]
    lines += ["", "## Depth: measured against what the disparity accuracy predicts", "",
              f"Scored pixels: {o['n_scored']} (the rectified left pixels whose true surface "
              f"both cameras see, lit); estimated {100 * o['coverage']:.1f} %; outliers "
              f"(|d_est - d_true| > {d['outlier_px']:g} px) {100 * o['outlier_share']:.2f} % "
              f"(left out below). Rectified f = {d['focal_px']:.2f} px, B = "
              f"{1000 * d['baseline_m']:.2f} mm. Predicted = rms of Z^2 / (f B) x (d_est - "
              "d_true); calibration mean and rms = of Z^2 / (f B) x (d_ideal - d_true), the "
              "error a perfect matcher would make (d_ideal = f B / Z).", "",
              "| depth band (m) | n | disparity rms (px) | predicted (mm) | measured rms (mm) "
              "| measured mean (mm) | calibration mean (mm) | calibration rms (mm) | rows rms "
              "(px) | measured / predicted |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for bnd in [*d["bands"], {"band_m": None, **o}]:
        band = bnd["band_m"]
        name = "all" if band is None else f"{band[0]:.2f} - {band[1]:.2f}"
        lines.append(f"| {name} | {bnd['n']} | {_fmt(bnd['disparity_rms_px'], 3)} | "
                     f"{_fmt(1000 * bnd['predicted_depth_rms_m'], 2)} | "
                     f"{_fmt(1000 * bnd['measured_depth_rms_m'], 2)} | "
                     f"{_fmt(1000 * bnd['measured_depth_mean_m'], 2)} | "
                     f"{_fmt(1000 * bnd['calibration_bias_m'], 2)} | "
                     f"{_fmt(1000 * bnd['calibration_rms_m'], 2)} | "
                     f"{_fmt(bnd['vertical_rms_px'], 3)} | {_fmt(bnd['ratio'], 2)} |")
    lines += ["", "## Files", "",
              "`calibration.yaml` (the estimate, OpenCV FileStorage), `rig_true.yaml` (the "
              "truth, a rig file), `board/im0|im1/NNNN.png` (calibration images), "
              "`rectified/im0|im1/NNNN.png` + `rectified/calib.txt` (the rectified pattern "
              "frames, a folder `activestereo match` reads), `disparity.pfm` / "
              "`disparity.png`, `points.ply` (rectified left frame, m), `report.json`.", ""]
    return "\n".join(lines)


def write_pipeline(result: PipelineResult, out: str | Path) -> Path:
    """Write the pipeline folder (``docs/rig.md``, "The pipeline"); returns ``out``. Every
    file is written atomically; the folder is written file by file."""
    from experiments.evaluation.visualize import save_disparity_png
    from sim.io import (
        atomic_write_text,
        write_calib_txt,
        write_json,
        write_pfm,
        write_ply,
        write_png,
    )

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    counts = {"board": len(result.board_views), "rectified": len(result.rectified[0])}
    for folder, n in counts.items():  # frames of an earlier, longer run would be stale
        for view in (LEFT_FRAMES, RIGHT_FRAMES):
            for old in (out / folder / view).glob("[0-9][0-9][0-9][0-9].png"):
                if int(old.stem) >= n:
                    old.unlink()
    atomic_write_text(out / "calibration.yaml", calibration_yaml(result))
    result.rig.write_opencv_yaml(out / "rig_true.yaml")
    for k, (a, b) in enumerate(result.board_views):
        write_png(out / "board" / LEFT_FRAMES / f"{k:04d}.png", a)
        write_png(out / "board" / RIGHT_FRAMES / f"{k:04d}.png", b)
    for view, stack in zip((LEFT_FRAMES, RIGHT_FRAMES), result.rectified, strict=True):
        for k, img in enumerate(stack):
            write_png(out / "rectified" / view / f"{k:04d}.png",
                      np.clip(np.round(img * 255), 0, 255).astype(np.uint8))
    write_calib_txt(out / "rectified" / CALIB,
                    result.rectification.calib(result.settings["max_disp"]))
    write_pfm(out / "disparity.pfm", result.disparity)
    save_disparity_png(out / "disparity.png", result.disparity, vmin=0,
                       vmax=result.settings["max_disp"], title="rectified disparity [px]")
    ok = np.isfinite(result.points).all(-1)
    grey = np.clip(np.round(result.rectified[0][0] * 255), 0, 255).astype(np.uint8)[ok]
    write_ply(out / "points.ply", result.points[ok], np.repeat(grey[:, None], 3, 1),
                     comment="rectified left camera frame of the estimated calibration, metres")
    write_json(out / "report.json", result.report())
    atomic_write_text(out / "report.md", report_markdown(result))
    return out
