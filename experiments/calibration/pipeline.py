"""The stereo pipeline on an unrectified rig: calibrate, rectify, match, triangulate, score.

:func:`run_pipeline` renders a checkerboard (or a ChArUco board) at seeded poses through the rig
(:mod:`experiments.calibration.targets`), calibrates both cameras and the pair with OpenCV,
rectifies (``cv2.stereoRectify``, ``cv2.initUndistortRectifyMap``, ``cv2.remap``), renders the scene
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

import numpy as np

from experiments.calibration.budget import error_budget, root_mean_square
from experiments.calibration.calibrate import (
    CHARUCO_MIN_CORNERS,
    CharucoTarget,
    StereoCalibration,
    Target,
    calibrate_rig,
    calibration_errors,
)
from experiments.calibration.targets import (
    CALIBRATION_SENSOR,
    CALIBRATION_TARGETS,
    board_poses,
    render_board_views,
)
from sim.geometry import Rig
from sim.geometry.rectification import Rectification, rectify_pair, triangulate

__all__ = ["DEFAULT_SCENE", "TARGETS", "PipelineResult", "rectified_truth", "score_depth",
           "run_pipeline"]

DEFAULT_SCENE = "slanted"

#: The issue's targets: |focal error| <= 0.5 % (each camera), |baseline error| <= 1 %, and in
#: every depth band the measured depth rms <= ``depth_ratio`` x the rms that the disparity
#: errors predict (Z^2 / (f B) per px). The 20 % allow for the linearisation and the GT
#: interpolation; fixed before the default run was measured.
TARGETS = {"focal_percent": 0.5, "baseline_percent": 1.0, "depth_ratio": 1.2}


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
        p, m = root_mean_square(pred[sel]), root_mean_square(e_z[sel])
        return {"n": n, "disparity_rms_px": root_mean_square(e_d[sel]),
                "predicted_depth_rms_m": p,
                "measured_depth_rms_m": m,
                "measured_depth_mean_m": float(e_z[sel].mean()) if n else float("nan"),
                "calibration_bias_m": float(bias[sel].mean()) if n else float("nan"),
                "calibration_rms_m": root_mean_square(bias[sel]),
                "vertical_rms_px": root_mean_square(truth["vertical"][sel]),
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
    projector: dict | None = None  # experiments.calibration.projector.projector_stage's

    def report(self) -> dict:
        """The JSON report: settings, calibration, errors, targets, depth bands, budget."""
        extra = {} if self.projector is None else {"projector": self.projector}
        return {"settings": self.settings, "calibration": self.calibration.to_dict(),
                "errors": self.errors, "targets": self.targets, "depth": self.depth,
                "error_budget": self.budget, **extra,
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
                 pattern: str = "snb", engine: str = "spacetime", wt: int = 3,
                 alpha: float = 0.0, mode: str = "joint", spp: int = 4,
                 board_spp: int = 1, optics="default", cache=True,
                 progress: bool = False, projector: bool = False) -> PipelineResult:
    """Calibrate, rectify, match, triangulate and score (see the module docstring).

    scene: a name or path for ``scenes.load_scene``, or a Scene. rig: the unrectified rig
    (default ``Rig.verged_default(scale)``; ``scale`` only applies to it). n_poses, seed:
    board poses (:func:`experiments.calibration.board_poses`) and the noise of every
    render.
    target: "checkerboard" or "charuco" (``CALIBRATION_TARGETS``), its default board; or
    ``board``, a CheckerBoard or CharucoTarget (then ``target`` must name its kind).
    pattern: a ``sim.patterns`` family; its first ``wt`` frames are matched with ``engine``
    (a space-time engine gets a 5 x 3 x wt window). alpha: ``cv2.stereoRectify``'s. mode:
    the mode of :func:`experiments.calibration.calibrate_rig`. spp, board_spp: samples per pixel
    of the
    scene and board renders. optics: the lenses of every render ("thin-lens", "sharp" or a
    :class:`sim.render.lens.Optics`,
    None = sharp; default the package default's). projector: also calibrate the projector
    from Gray-coded board views and triangulate a phase-shift capture through it
    (:func:`experiments.calibration.projector.projector_stage`; checkerboard only).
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
    if projector and not isinstance(board, CALIBRATION_TARGETS["checkerboard"]):
        raise ValueError("projector calibration takes the checkerboard target (its corners "
                         "are found in every view); pass target checkerboard")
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
                               optics=optics, progress=progress)
    say("pipeline: calibrating")
    calib = calibrate_rig(views, board, mode=mode)
    if calib.too_few:
        say(f"pipeline: {len(calib.too_few)} of {n_poses} views dropped: fewer than "
            f"{CHARUCO_MIN_CORNERS} ChArUco corners found in both images")
    errors = calibration_errors(calib, rig)
    rect = rectify_pair(calib, alpha=alpha)
    projector_result = None
    if projector:
        from experiments.calibration.projector import projector_stage

        projector_result = projector_stage(rig, board, poses, scene, calib.left.K,
                                           calib.left.dist, seed=seed, spp=spp,
                                           board_spp=board_spp, optics=optics, cache=cache,
                                           say=say)

    p = rig.projector
    pats = pattern_set(pattern, width=p.width, height=p.height, stripe_px=4, seed=seed)
    n_frames = max(int(wt), 1)
    say(f"pipeline: rendering {scene.name} under {pattern}")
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
                "pattern": pattern, "stripe_px": 4, "engine": engine,
                "engine_options": {k: list(v) for k, v in options.items()}, "wt": int(wt),
                "max_disp": max_disp, "alpha": float(alpha), "mode": mode, "spp": int(spp),
                "board_spp": int(board_spp),
                "board_sensor_ambient": CALIBRATION_SENSOR.ambient}
    return PipelineResult(rig, calib, errors, rect, views, (cap.left, cap.right), (left, right),
                          disp, points, cap.gt_left[0], truth, depth, budget,
                          _targets(errors, depth), settings, projector_result)


