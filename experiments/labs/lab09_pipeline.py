# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Lab 9: the pipeline: calibration, rectification and what calibration errors cost
#
# Labs 1-8 started from a rectified pair. A real rig is not one: its cameras are turned
# towards each other, their lenses bend straight lines, and nobody tells you f, B or the
# principal points. The lectures' "Stereo reconstruction pipeline" (CSCI 455 and Snavely
# CS5670, *Stereo*, slide "Stereo reconstruction pipeline"; Szeliski CSE 576, slide 55
# "Stereo Reconstruction") has four steps: calibrate cameras, rectify images, compute
# disparity, estimate depth; the same slide asks "What will cause errors?" and lists
# "camera calibration errors" first. The overview's pre-processing steps say the same in
# more detail: undistort (barrel and tangential distortion), project both images back to a
# common plane (rectification), match, and project the disparity map into a point cloud with
# the cameras' projective parameters.
#
# The rig of this lab is `Rig.verged_default`: each camera toed in by 2 degrees, barrel
# distortion of about 30 px at the image corners (at 640 x 480), focal lengths 600 and
# 603 px, principal points a few px off the centre. The simulator knows all of it exactly;
# the pipeline must find it from images of a checkerboard, and every check below compares
# what the pipeline found with that truth.

# %%
import dataclasses
import math

import cv2
import matplotlib.pyplot as plt
import numpy as np

import scenes
from experiments.calibration.calibrate import calibrate_rig, calibration_errors, detect_corners
from experiments.calibration.pipeline import (
    TARGETS,
    error_budget,
    rectified_truth,
    rectify_pair,
    score_depth,
    triangulate,
)
from experiments.calibration.targets import CheckerBoard, board_poses, render_board_views
from experiments.evaluation.visualize import colorize_disparity, colorize_error
from experiments.labs.common import Lab, projector_patterns, to_float
from sim.geometry import Rig
from sim.render import RenderSettings, render_capture
from stereo.local import spacetime_match

lab = Lab("lab09_pipeline")
# 320 x 240 or 640 x 480 cameras (smaller images make the board's squares narrower than the
# 10 px that cv2.cornerSubPix needs)
SCALE = lab.pick(test=0.5, classroom=1.0)
POSES = lab.pick(test=8, classroom=20)  # board poses of the calibration
CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)  # for undistortion
DEPTHS = (1.0, 1.5, 2.0, 2.5, 3.0)  # m, the rig's working range
# Ideal lenses (sharp optics). With the default lenses (OPTICS = "default": camera PSF
# 0.5 px) the blurred corners move more under noise, the calibration error about doubles and
# its share of the depth error passes the 1.2 target in one band: try it.
OPTICS = None

rig = Rig.verged_default(SCALE)  # the truth, which only a simulator knows
board = CheckerBoard()  # 9 x 6 inner corners, 60 mm squares
poses = board_poses(rig, board, POSES, seed=0)
views = render_board_views(rig, board, poses, seed=0, optics=OPTICS)  # [(left, right)] uint8
W, H = rig.left.size
print(f"{W} x {H} px, {len(views)} board views; true f = {rig.left.f:.1f} / "
      f"{rig.right.f:.1f} px, B = {rig.baseline * 1000:.1f} mm")

# %% [markdown]
# ## Exercise 1: where the board's corners really are
#
# A camera maps a world point X (m) to a pixel in three steps (OpenCV's model, the one
# `cv2.calibrateCamera` fits): into the camera frame, X_c = R X + t, and onto the normalised
# image plane, (x, y) = (X_c / Z_c, Y_c / Z_c); then the lens: with r^2 = x^2 + y^2,
#
# x'' = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2),
#
# y'' = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y
#
# (radial "barrel" distortion k1, k2, k3 and tangential distortion p1, p2: the overview's
# step 1); then the intrinsics, u = fx x'' + cx, v = fy y'' + cy.
#
# Write `project_with_distortion(camera, points)` from `camera.R`, `camera.t`, `camera.K`
# and `camera.distortion` (k1, k2, p1, p2, k3). The check compares it with
# `cv2.projectPoints`, then uses it for the true corners of every board view and compares
# those with the corners that `detect_corners` (`cv2.findChessboardCorners` and
# `cv2.cornerSubPix`) finds in the rendered images.

# %%
def project_with_distortion(camera, points):
    """(N, 2) float64 pixel positions (x, y) of world points (N, 3) (m) through ``camera``,
    lens distortion included."""
    # BEGIN SOLUTION
    pc = np.asarray(points, np.float64) @ camera.R.T + camera.t
    x, y = pc[:, 0] / pc[:, 2], pc[:, 1] / pc[:, 2]
    k1, k2, p1, p2, k3 = camera.distortion[:5]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    k = camera.K
    return np.stack([k[0, 0] * xd + k[0, 2], k[1, 1] * yd + k[1, 2]], 1)
    # END SOLUTION


# %%
found = [(detect_corners(a, board), detect_corners(b, board)) for a, b in views]
true_px, found_err, lens_shift, vs_opencv = [], [], [], []
view_worst = []  # per view: the largest corner error of both images (px)
for pose, pair in zip(poses, found, strict=True):
    world = pose.apply(board.object_points())
    true_px.append([])
    for cam, got in zip((rig.left, rig.right), pair, strict=True):
        mine = project_with_distortion(cam, world)
        ref = cv2.projectPoints(world, cv2.Rodrigues(cam.R)[0], cam.t, cam.K,
                                cam.distortion)[0].reshape(-1, 2)
        vs_opencv.append(np.abs(mine - ref).max())
        pinhole = project_with_distortion(dataclasses.replace(cam, dist=None), world)
        lens_shift.append(np.linalg.norm(mine - pinhole, axis=1).max())
        true_px[-1].append(mine)
        if got is not None:
            found_err.append(np.linalg.norm(got - mine, axis=1))
    view_worst.append(max((np.linalg.norm(g - t, axis=1).max() for g, t in
                           zip(pair, true_px[-1], strict=True) if g is not None), default=np.nan))
found_err = np.concatenate(found_err)
lab.check("project_with_distortion agrees with cv2.projectPoints", max(vs_opencv) < 1e-6,
          f"largest difference {max(vs_opencv):.3g} px: check the order of k1, k2, p1, p2, k3 "
          "and the tangential terms")
lab.check("the lens moves the corners by several px (the pinhole model is not enough)",
          max(lens_shift) > 4 * SCALE, f"largest shift {max(lens_shift):.2f} px")
lab.check("the detected corners are sub-pixel: mean error below 0.1 px",
          len(found_err) >= 0.8 * 2 * len(views) * len(board.object_points())
          and found_err.mean() < 0.1,
          f"{len(found_err)} corners, mean {found_err.mean():.3f} px, "
          f"99th percentile {np.percentile(found_err, 99):.3f} px")
print(f"corners: mean error {found_err.mean():.3f} px, 99th percentile "
      f"{np.percentile(found_err, 99):.3f} px, largest {found_err.max():.3f} px; the lens "
      f"moves them by up to {max(lens_shift):.1f} px")

# %%
fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
for ax, image, got, name in zip(axes[:2], views[0], found[0], ("left", "right"), strict=True):
    ax.imshow(image, cmap="gray", vmin=0, vmax=255)
    if got is not None:
        ax.plot(got[:, 0], got[:, 1], "r+", ms=5)
        ax.plot(got[0, 0], got[0, 1], "yo", ms=5)
    ax.set_title(f"view 0, {name}: corners found")
    ax.set_axis_off()
axes[2].hist(found_err, bins=40, color="C0")
axes[2].set_xlabel("|found - true| (px)")
axes[2].set_ylabel("corners")
axes[2].set_title(f"{len(found_err)} corners of {len(views)} views")
fig.suptitle(f"Lab 9: the calibration board through the verged, distorted rig, {W}x{H} "
             "(corner 0 yellow)")
lab.save(fig, "lab09_board")

# %% [markdown]
# ## Exercise 2: calibrate, and compare with the truth
#
# `calibrate_rig` runs `cv2.calibrateCamera` for each camera (Zhang's method: K and the
# distortion from the corners of all views) and `cv2.stereoCalibrate` for the pair (R and T:
# left camera -> right camera, T in metres), refining both cameras' intrinsics with them
# (`mode="joint"`, the pipeline's default). A view whose corners fit far worse than the
# others is dropped. Write `calibration_summary(calib, rig)`: the focal-length errors of
# both cameras in % (the estimate's focal length is the mean of fx and fy; the truth's are
# `rig.left.f` and `rig.right.f`), the baseline error in % (the baseline is |T|; the
# truth's, `rig.baseline`, is the distance between the camera centres) and the principal
# points' distances from the truth (px).

# %%
calib = calibrate_rig(views, board, mode="joint")
print(f"reprojection rms: left {calib.left.rms:.3f} px, right {calib.right.rms:.3f} px, "
      f"stereo {calib.rms:.3f} px; {len(calib.views)} views used, dropped {calib.rejected}")
for i in calib.rejected:
    print(f"view {i} was dropped: a corner {view_worst[i]:.2f} px off (the views used: at most "
          f"{max(view_worst[j] for j in calib.views):.2f} px)")


def calibration_summary(calib, rig):
    """{"focal_left", "focal_right", "baseline"}: errors in % of the truth (estimate -
    truth); {"principal_left", "principal_right"}: distance estimate - truth in px."""
    # BEGIN SOLUTION
    out = {}
    for name, cal, cam in (("left", calib.left, rig.left), ("right", calib.right, rig.right)):
        f = 0.5 * (cal.K[0, 0] + cal.K[1, 1])
        out[f"focal_{name}"] = 100 * (f - cam.f) / cam.f
        out[f"principal_{name}"] = math.hypot(cal.K[0, 2] - cam.cx, cal.K[1, 2] - cam.cy)
    out["baseline"] = 100 * (np.linalg.norm(calib.T) - rig.baseline) / rig.baseline
    return out
    # END SOLUTION


# %%
summary = calibration_summary(calib, rig)
errors = calibration_errors(calib, rig)
expected = {"focal_left": errors["left"]["focal_error_percent"],
            "focal_right": errors["right"]["focal_error_percent"],
            "baseline": errors["baseline_error_percent"],
            "principal_left": errors["left"]["principal_point_error_px"],
            "principal_right": errors["right"]["principal_point_error_px"]}
lab.check("calibration_summary agrees with experiments.calibration.calibrate.calibration_errors",
          all(abs(summary[k] - v) < 1e-9 for k, v in expected.items()),
          f"yours {summary}, expected {expected}")
for cam in ("left", "right"):
    lab.check(f"the {cam} focal length is within {TARGETS['focal_percent']} % of the truth",
              abs(summary[f"focal_{cam}"]) <= TARGETS["focal_percent"],
              f"{summary[f'focal_{cam}']:+.3f} %")
lab.check(f"the baseline is within {TARGETS['baseline_percent']} % of the truth",
          abs(summary["baseline"]) <= TARGETS["baseline_percent"],
          f"{summary['baseline']:+.3f} %")
print(", ".join(f"{k} {v:+.3f} {'px' if k.startswith('principal') else '%'}"
                for k, v in summary.items()))

# %% [markdown]
# ## Exercise 3: rectify, and check that the rows agree
#
# Epipolar geometry (Szeliski CSE 576, slides 15-16, "Stereo: epipolar geometry"): the
# match of a left pixel lies on its epipolar line in the right image, the projection of the
# plane through the pixel's ray and the two camera centres. Rectification is "warping the
# input images (perspective transformation) so that epipolar lines are horizontal" (slide
# 16): it turns both cameras, in thought, until they look the same way, perpendicular to the
# baseline, and gives them one K (slide 17, "project each image onto same plane, which is
# parallel to the epipole"; the overview's "Image rectification"). Then a match has the
# same row, (x1, y1) and (x2, y1) (CSCI 455, slide "Epipolar geometry"), and labs 1-8
# apply.
#
# `rectify_pair(calib)` is `cv2.stereoRectify`: R1, R2 turn each camera's rays, P1, P2 are
# the new projections, Q triangulates. Write `rectify_points_by_hand(points, K, D, R, P)`:
# undistort the raw pixels to normalised coordinates (`cv2.undistortPoints(points, K, D,
# criteria=CRITERIA)` gives (x/z, y/z)), turn the rays (x, y, 1) by R, and project them with
# P's focal length P[0, 0] and principal point (P[0, 2], P[1, 2]). Then write
# `row_error(rect, left_px, right_px)`: y_l - y_r of corresponding raw pixels after
# rectifying them with `rect` (its K1, D1, R1, P1 for the left camera, K2, D2, R2, P2 for
# the right). The check feeds it true correspondences: points on a grid of left pixels at
# each depth, projected through the true cameras (what a perfect matcher would pair).

# %%
def true_correspondences(z):
    """(world (N, 3) m, raw left px (N, 2), raw right px (N, 2)) of the points on a 16 x 12
    grid of left pixels at camera-z depth ``z`` (m) that the right camera sees (the grid of
    ``experiments.calibration.pipeline.error_budget``)."""
    xs, ys = (a.ravel() for a in np.meshgrid(np.linspace(0.08 * (W - 1), 0.92 * (W - 1), 16),
                                             np.linspace(0.08 * (H - 1), 0.92 * (H - 1), 12)))
    world = rig.left.backproject(xs, ys, np.full(xs.shape, float(z)))
    ql, qr = rig.left.project(world), rig.right.project(world)
    seen = (np.isfinite(qr).all(1) & (qr[:, 0] >= 0) & (qr[:, 0] <= W - 1) & (qr[:, 1] >= 0)
            & (qr[:, 1] <= H - 1))
    return world[seen], ql[seen], qr[seen]


def rectify_points_by_hand(points, K, D, R, P):
    """(N, 2) rectified pixel positions of raw pixel positions (N, 2)."""
    # BEGIN SOLUTION
    pts = np.asarray(points, np.float64).reshape(-1, 1, 2)
    n = cv2.undistortPoints(pts, K, D, criteria=CRITERIA).reshape(-1, 2)
    rays = np.c_[n, np.ones(len(n))] @ np.asarray(R).T
    return np.stack([P[0, 0] * rays[:, 0] / rays[:, 2] + P[0, 2],
                     P[1, 1] * rays[:, 1] / rays[:, 2] + P[1, 2]], 1)
    # END SOLUTION


def row_error(rect, left_px, right_px):
    """(N,) y_l - y_r (rectified px) of corresponding raw pixels after rectification."""
    # BEGIN SOLUTION
    pl = rectify_points_by_hand(left_px, rect.K1, rect.D1, rect.R1, rect.P1)
    pr = rectify_points_by_hand(right_px, rect.K2, rect.D2, rect.R2, rect.P2)
    return pl[:, 1] - pr[:, 1]
    # END SOLUTION


# %%
rect = rectify_pair(calib)  # the estimate's rectification
rect_true = rectify_pair(rig)  # the truth's, for comparison


def rms(a):
    """Root mean square of ``a``."""
    return float(np.sqrt(np.mean(np.square(a))))


vs_opencv, rows = [], {"raw": [], "truth": [], "estimate": []}
for z in DEPTHS:
    world, ql, qr = true_correspondences(z)
    for view, q, k, d, r, p in (("left", ql, rect.K1, rect.D1, rect.R1, rect.P1),
                                ("right", qr, rect.K2, rect.D2, rect.R2, rect.P2)):
        vs_opencv.append(np.abs(rectify_points_by_hand(q, k, d, r, p)
                                - rect.rectify_points(q, view)).max())
    rows["raw"].append(rms(ql[:, 1] - qr[:, 1]))
    rows["truth"].append(np.abs(row_error(rect_true, ql, qr)).max())
    rows["estimate"].append(rms(row_error(rect, ql, qr)))
lab.check("rectify_points_by_hand agrees with cv2.undistortPoints(..., R=R1, P=P1)",
          max(vs_opencv) < 1e-6, f"largest difference {max(vs_opencv):.3g} px")
lab.check("before rectification, matching points lie on different rows",
          min(rows["raw"]) > 1.0, f"row difference rms {np.round(rows['raw'], 2)} px")
lab.check("the truth's rectification puts matching points on one row exactly",
          max(rows["truth"]) < 1e-6, f"largest |y_l - y_r| {max(rows['truth']):.3g} px")
lab.check("the calibrated rectification puts them on one row (rms below 0.1 px)",
          max(rows["estimate"]) < 0.1,
          f"rms y_l - y_r per depth {np.round(rows['estimate'], 3)} px")
print(f"row error rms, raw {np.round(rows['raw'], 2)} px, rectified with the estimate "
      f"{np.round(rows['estimate'], 3)} px (Z = {DEPTHS} m)")

# %% [markdown]
# The same on the images: `rect.rectify_images` resamples a raw image onto the rectified
# grid (`cv2.initUndistortRectifyMap` and `cv2.remap`); the corners found in the rectified
# board images share their rows.

# %%
image_rows = {}  # view index: y_l - y_r of the corners found in the rectified images
for i, (a, b) in enumerate(views):
    ra, rb = (detect_corners(rect.rectify_images(to_float(im), view), board)
              for im, view in ((a, "left"), (b, "right")))
    if ra is not None and rb is not None:
        image_rows[i] = ra[:, 1] - rb[:, 1]
lab.check("corners found in the rectified board images share their rows (rms < 0.25 px)",
          len(image_rows) >= 3 and rms(np.concatenate(list(image_rows.values()))) < 0.25,
          f"{len(image_rows)} views with the board found in both rectified images, rms "
          f"{rms(np.concatenate(list(image_rows.values()))) if image_rows else np.nan:.3f} px")

# of the views found in both rectified images, the one whose rows differ most before
k = max(image_rows, key=lambda i: np.abs(true_px[i][0][:, 1] - true_px[i][1][:, 1]).max())
fig = plt.figure(figsize=(13, 6.5))
grid = fig.add_gridspec(2, 2, width_ratios=(2, 1))
for row, name in enumerate(("raw", "rectified")):
    pair = [to_float(im) for im in views[k]]
    if name == "rectified":
        pair = [rect.rectify_images(im, view) for im, view in zip(pair, ("left", "right"),
                                                                  strict=True)]
    corners = [detect_corners(im, board) for im in pair]
    margin = round(12 * SCALE)
    y0 = max(0, int(min(c[:, 1].min() for c in corners)) - margin)
    y1 = min(H, int(max(c[:, 1].max() for c in corners)) + margin)
    ax = fig.add_subplot(grid[row, 0])
    offset = 0
    for image, got in zip(pair, corners, strict=True):
        x0, x1 = max(0, int(got[:, 0].min()) - margin), min(W, int(got[:, 0].max()) + margin)
        ax.imshow(image[y0:y1, x0:x1], cmap="gray", vmin=0, vmax=1,
                  extent=(offset - 0.5, offset + x1 - x0 - 0.5, y1 - 0.5, y0 - 0.5))
        ax.plot(got[::board.cols, 0] - x0 + offset, got[::board.cols, 1], "r+", ms=8)
        offset += x1 - x0 + 2
    for y in corners[0][::board.cols, 1]:  # the left image's first corner of each board row
        ax.axhline(y, color="yellow", lw=0.7)
    ax.set_xlim(-0.5, offset - 2.5)
    ax.set_ylim(y1 - 0.5, y0 - 0.5)
    ax.set_title(f"view {k}, {name}: left | right (yellow: the left corners' rows)",
                 fontsize=9)
    ax.set_axis_off()
ax = fig.add_subplot(grid[:, 1])
world, ql, qr = true_correspondences(DEPTHS[-1])
ax.plot(ql[:, 0], ql[:, 1] - qr[:, 1], ".", color="grey",
        label=f"raw (rms {rows['raw'][-1]:.2f} px)")
ax.plot(ql[:, 0], row_error(rect, ql, qr), "r.",
        label=f"rectified with the estimate (rms {rows['estimate'][-1]:.3f} px)")
ax.set_xlabel("raw left x (px)")
ax.set_ylabel("y_l - y_r of true matches (px)")
ax.set_title(f"true matches at Z = {DEPTHS[-1]:g} m", fontsize=9)
ax.grid(alpha=0.3)
ax.legend(fontsize=8)
fig.suptitle("Lab 9: rectification puts matching points on one row")
lab.save(fig, "lab09_rectified")

# %% [markdown]
# ## The scene: render, rectify, match
#
# The `slanted` scene (surfaces from 1.25 to 3 m) rendered through the same unrectified rig
# under three SNB patterns (lab 6), rectified with the estimate and matched with space-time
# SAD 5 x 3 x 3 (lab 7) over the disparities of the working range; rectified pixels that
# sample outside the raw image are dropped.

# %%
cap = render_capture(scenes.load_scene("slanted"), rig, projector_patterns(rig, "snb"),
                     n_frames=3, seed=(0, 1000), settings=RenderSettings(spp=4, optics=OPTICS))
left = rect.rectify_images(to_float(cap.left), "left")  # float32 (3, H, W)
right = rect.rectify_images(to_float(cap.right), "right")
f_r, b_r = rect.focal, rect.baseline  # of the rectified pair: px, m
max_disp = min(math.ceil(f_r * b_r / rig.working_range[0]) + 2, W // 2)
disp = spacetime_match(left, right, max_disp, window=(5, 3, 3))
disp = np.where(rect.valid_left, disp, np.nan).astype(np.float32)
print(f"rectified f = {f_r:.2f} px, B = {b_r * 1000:.2f} mm; disparities 0..{max_disp - 1}; "
      f"{np.isfinite(disp).mean():.1%} of the pixels estimated")

# %% [markdown]
# ## Exercise 4: triangulate from Q
#
# Triangulation turns a rectified pixel and its disparity into a point (CSCI 455 and
# Snavely, slide "Depth from disparity"; Lim 2009, Section I.A: "with a fully-calibrated
# stereo camera system, the depth for a pixel can be computed by simple triangulation if the
# location of the corresponding point in the other view is known"). `cv2.stereoRectify`'s
# Q is the whole of it in one 4 x 4 matrix: (X, Y, Z, W) = Q (x, y, d, 1), and the point is
# (X / W, Y / W, Z / W), in metres in the rectified left camera's frame; its last row makes
# W = d / B and its third Z = f, so Z / W = f B / d (lab 8). Write `triangulate_pixel(Q, x,
# y, d)` for arrays x, y, d. The check compares it with `cv2.reprojectImageTo3D` (the
# pipeline's `triangulate`) on the disparity map, and, with the truth's rectification, with
# the true points.

# %%
def triangulate_pixel(Q, x, y, d):
    """(..., 3) points (m, rectified left camera frame) of rectified pixels (x, y) (px) with
    disparities d (px)."""
    # BEGIN SOLUTION
    h = np.stack(np.broadcast_arrays(x, y, d, np.ones_like(d, dtype=np.float64)), -1) @ Q.T
    return h[..., :3] / h[..., 3:]
    # END SOLUTION


# %%
points = triangulate(disp, rect)  # cv2.reprojectImageTo3D, float32 (H, W, 3)
ys, xs = np.nonzero(np.isfinite(disp) & (disp > 0))
d = disp[ys, xs].astype(np.float64)
mine = triangulate_pixel(rect.Q, xs.astype(np.float64), ys.astype(np.float64), d)
gap = np.abs(mine - points[ys, xs]).max()
lab.check("triangulate_pixel agrees with cv2.reprojectImageTo3D", gap < 1e-4,
          f"largest difference {gap:.3g} m over {len(xs)} pixels")
lab.check("Z = f B / d (the rectified pair's f and B)",
          np.allclose(mine[:, 2], f_r * b_r / d, rtol=1e-9))
world, ql, qr = true_correspondences(2.0)
pl, pr = rect_true.rectify_points(ql, "left"), rect_true.rectify_points(qr, "right")
back = triangulate_pixel(rect_true.Q, pl[:, 0], pl[:, 1], pl[:, 0] - pr[:, 0])
exact = rig.left.world_to_camera(world) @ rect_true.R1.T  # the true points, rectified frame
lab.check("with the truth's rectification, true matches triangulate to the true points",
          np.abs(back - exact).max() < 1e-9, f"largest error {np.abs(back - exact).max():.3g} m")

# %% [markdown]
# ## The depth, against the truth
#
# `rectified_truth` gives, for every rectified left pixel, the true surface point it shows
# (from the exact ground truth of the raw left image), its true depth Z in the rectified
# frame and its true disparity d_true (the true point through the true cameras, rectified
# with the estimate: what a perfect matcher finds). `score_depth` compares, per 0.25 m band
# of depth, the measured depth error Z_est - Z with the one the disparity errors predict,
# Z^2 / (f B) (d_est - d_true) (lab 8), and with the calibration's own share,
# Z^2 / (f B) (f B / Z - d_true): the depth error that a perfect matcher would still make,
# because f B / Z is not where the estimated rectification puts the true match. The two add
# like independent errors: measured^2 = predicted^2 + calibration^2.

# %%
truth = rectified_truth(rig, rect, cap.gt_left[0])
scores = score_depth(disp, points, truth, rect)
bands = scores["bands"]
for b in bands:
    print(f"Z {b['band_m'][0]:.2f}-{b['band_m'][1]:.2f} m: disparity rms "
          f"{b['disparity_rms_px']:.3f} px, depth rms measured "
          f"{b['measured_depth_rms_m'] * 1e3:6.2f} mm, predicted "
          f"{b['predicted_depth_rms_m'] * 1e3:6.2f} mm, calibration "
          f"{b['calibration_rms_m'] * 1e3:5.2f} mm ({b['n']} px)")
combined = np.array([math.hypot(b["predicted_depth_rms_m"], b["calibration_rms_m"])
                     for b in bands])
measured = np.array([b["measured_depth_rms_m"] for b in bands])
lab.check("in every depth band, measured^2 = predicted^2 + calibration^2 (to 10 %)",
          len(bands) >= 3 and np.all(np.abs(measured / combined - 1) < 0.1),
          f"measured / sqrt(predicted^2 + calibration^2): {np.round(measured / combined, 3)}")
worst = max(b["ratio"] for b in bands)
lab.check(f"the calibration adds little: measured <= {TARGETS['depth_ratio']} x predicted "
          "in every band (the pipeline's target)", worst <= TARGETS["depth_ratio"],
          f"worst band measured / predicted {worst:.3f}")

# %%
z_est = np.where(truth["valid"], points[..., 2], np.nan)
limit = 0.02 * lab.pick(test=2, classroom=1)  # m
fig, axes = plt.subplots(2, 2, figsize=(11, 8))
axes[0, 0].imshow(left[0], cmap="gray")
axes[0, 0].set_title("rectified left, pattern frame 0")
axes[0, 1].imshow(colorize_disparity(disp, vmin=0, vmax=max_disp))
axes[0, 1].set_title("disparity (space-time 5x3x3)")
axes[1, 0].imshow(colorize_error(z_est, truth["depth"], limit=limit))
axes[1, 0].set_title(f"Z_est - Z, -{limit * 1e3:.0f}..+{limit * 1e3:.0f} mm "
                     "(grey: not scored)")
for ax in axes.flat[:3]:
    ax.set_axis_off()
zc = [0.5 * sum(b["band_m"]) for b in bands]
ax = axes[1, 1]
ax.plot(zc, 1e3 * measured, "o-", label="measured rms")
ax.plot(zc, [1e3 * b["predicted_depth_rms_m"] for b in bands], "s--",
        label="predicted, Z^2/(fB) (d_est - d_true)")
ax.plot(zc, [1e3 * b["calibration_rms_m"] for b in bands], "^:", label="calibration's share")
ax.set_xlabel("true depth Z (m)")
ax.set_ylabel("depth error (mm)")
ax.grid(alpha=0.3)
ax.legend(fontsize=8)
fig.suptitle("Lab 9: slanted through the calibrated, rectified pipeline")
lab.save(fig, "lab09_depth")

# %% [markdown]
# ## Exercise 5: what a calibration error costs
#
# Take the truth, change one parameter, and rectify and triangulate with it as if it were
# the calibration: true matches (a perfect matcher) then give wrong depths. Predict first:
#
# * a baseline B (1 + e) instead of B: the rectification's rotations do not change (they
#   depend on the direction of T only), so every disparity is the same and Z = f B / d is
#   scaled: the error is e Z, growing linearly with Z;
# * a principal point of the right camera cx + delta: every right ray turns by about
#   delta / f, so every right pixel lands delta f_rect / f further left after rectification
#   (f_rect = P1[0, 0], the rectified focal length): every disparity grows by
#   delta_d = delta f_rect / f and the depth becomes f B / (f B / Z + delta_d), about
#   -Z^2 / (f B) delta_d: a constant disparity error costs depth with the square of the
#   distance (lab 8).
#
# Write `baseline_depth_error(z, rel)` (rel = e) and `disparity_depth_error(z, f, baseline,
# delta_d)` (the exact form, not the first-order one). `measured_depth_errors` below measures
# both with your functions of exercises 3 and 4, and the check compares them with the
# pipeline's `error_budget`, which does the same for the real calibration one group of
# parameters at a time.

# %%
def baseline_depth_error(z, rel):
    """Depth error (m) at true depth z (m) when the calibrated baseline is (1 + rel) x the
    true one."""
    # BEGIN SOLUTION
    return rel * np.asarray(z, np.float64)
    # END SOLUTION


def disparity_depth_error(z, f, baseline, delta_d):
    """Depth error (m) at true depth z (m) when every disparity is delta_d px too large (f
    px, baseline m)."""
    # BEGIN SOLUTION
    z = np.asarray(z, np.float64)
    return f * baseline / (f * baseline / z + delta_d) - z
    # END SOLUTION


# %%
def measured_depth_errors(believed):
    """Per depth of DEPTHS: (N,) depth errors (m, left camera z) of the true matches,
    rectified and triangulated as if ``believed`` (a Rig or a StereoCalibration) were the
    calibration, with rectify_points_by_hand and triangulate_pixel."""
    r = rectify_pair(believed)
    out = []
    for z in DEPTHS:
        world, ql, qr = true_correspondences(z)
        pl = rectify_points_by_hand(ql, r.K1, r.D1, r.R1, r.P1)
        pr = rectify_points_by_hand(qr, r.K2, r.D2, r.R2, r.P2)
        p = triangulate_pixel(r.Q, pl[:, 0], pl[:, 1], pl[:, 0] - pr[:, 0])
        z_left = (p @ r.R1)[:, 2]  # back to the left camera's frame: R1^T p
        out.append(z_left - rig.left.world_to_camera(world)[:, 2])
    return out


def with_baseline(rel):
    """The true rig with its right camera moved along the baseline to (1 + rel) x B."""
    c = rig.left.center + (1 + rel) * (rig.right.center - rig.left.center)
    return dataclasses.replace(rig, right=dataclasses.replace(rig.right, t=-rig.right.R @ c))


def with_right_cx(delta):
    """The true rig with the right camera's principal point moved delta px along x."""
    k = rig.right.K.copy()
    k[0, 2] += delta
    return dataclasses.replace(rig, right=dataclasses.replace(rig.right, K=k))


lab.check("disparity_depth_error is -Z^2/(fB) delta_d for a small delta_d (lab 8)",
          abs(disparity_depth_error(2.0, 600.0, 0.1, 1e-4) / (-4.0 / 60.0 * 1e-4) - 1) < 1e-3)
z = np.array(DEPTHS)
curves = {}
for rel in (0.01, 0.02, 0.03):
    got = measured_depth_errors(with_baseline(rel))
    curves[("baseline", rel)] = np.array([g.mean() for g in got])
    worst = max(np.abs(g - baseline_depth_error(zz, rel)).max() for g, zz in zip(got, z,
                                                                                 strict=True))
    lab.check(f"a baseline {rel:.0%} too long makes every depth {rel:.0%} too far",
              worst < 1e-6, f"largest difference from your prediction {worst:.3g} m")
    whole = {row["group"]: row for row in error_budget(rig, with_baseline(rel))}["all"]
    same = max(abs(whole["depth_mean_m"][str(zz)] - c) for zz, c in
               zip(DEPTHS, curves[("baseline", rel)], strict=True))
    lab.check(f"your measurement (baseline +{rel:.0%}) is experiments.calibration.pipeline.error_budget's",
              same < 1e-9, f"largest difference {same:.3g} m")
for delta in (1.0, 2.0, 3.0):
    believed = with_right_cx(delta)
    r = rectify_pair(believed)
    predicted = disparity_depth_error(z, r.focal, r.baseline, delta * r.focal / rig.right.f)
    got = np.array([g.mean() for g in measured_depth_errors(believed)])
    curves[("cx", delta)] = got
    lab.check(f"a right principal point {delta:g} px off: the depth errors follow "
              "f B / (f B / Z + delta_d) - Z (to 10 %)",
              np.all(np.abs(got / predicted - 1) < 0.1),
              f"measured / predicted per depth {np.round(got / predicted, 3)}")

# %%
fig, axes = plt.subplots(1, 2, figsize=(12, 4))
for i, rel in enumerate((0.01, 0.02, 0.03)):
    axes[0].plot(z, 1e3 * baseline_depth_error(z, rel), "-", color=f"C{i}",
                 label=f"B +{rel:.0%}: e Z")
    axes[0].plot(z, 1e3 * curves[("baseline", rel)], "o", color=f"C{i}")
axes[0].set_title("baseline error: lines predicted, dots measured")
r1 = rectify_pair(with_right_cx(1.0))
for i, delta in enumerate((1.0, 2.0, 3.0)):
    dd = delta * r1.focal / rig.right.f
    axes[1].plot(z, 1e3 * disparity_depth_error(z, r1.focal, r1.baseline, dd), "-",
                 color=f"C{i}", label=f"cx +{delta:g} px: exact")
    axes[1].plot(z, -1e3 * z ** 2 / (r1.focal * r1.baseline) * dd, ":", color=f"C{i}",
                 label="-Z^2/(fB) delta_d")
    axes[1].plot(z, 1e3 * curves[("cx", delta)], "o", color=f"C{i}")
axes[1].set_title("right principal point error: lines predicted, dots measured")
for ax in axes:
    ax.set_xlabel("true depth Z (m)")
    ax.set_ylabel("mean depth error (mm)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
fig.suptitle(f"Lab 9: what a calibration error costs (perfect matching, {W}x{H})")
lab.save(fig, "lab09_budget")

# %% [markdown]
# **Question.** Which costs more, a baseline 1 % too long or the right camera's principal
# point 1 px off, at 1 m and at 3 m (at 640 x 480: f = 600 px, B = 0.1 m)?
#
# BEGIN SOLUTION
# *Answer.* The baseline error is a scale error: 1 % of Z, 10 mm at 1 m and 30 mm at 3 m.
# The principal point's is a constant disparity error of about 1.06 px (f_rect / f = 640 /
# 603: the rectified image is zoomed in), which costs about Z^2 / (f B) x 1.06 px = 17 mm
# at 1 m and, since the disparity at 3 m is only 21 px, f B / (21.3 + 1.06) - 3 = -0.14 m
# there (the lab measures -0.15 m). The two are alike near the rig, but far away a fraction
# of a pixel of principal point (or of rotation about the vertical axis, which shifts the
# disparities the same way) costs far more than a percent of baseline: that is why a
# calibration is judged by its reprojection error in pixels, and why the far end of the
# working range needs the most careful one.
# END SOLUTION

# %% [markdown]
# ## The real calibration's error budget
#
# `error_budget(rig, calib)` takes one group of the estimate at a time into the truth
# (focal lengths, principal points, distortion, |T|, the direction of T, R) and all of them
# together, and measures the depth error of the true matches as above.

# %%
budget = {row["group"]: row for row in error_budget(rig, calib)}
for group, row in budget.items():
    per_depth = ", ".join(f"{row['depth_rms_m'][str(zz)] * 1e3:6.2f}" for zz in DEPTHS)
    print(f"{group:22s} depth rms {per_depth} mm at Z = {DEPTHS} m; rows "
          f"{row['vertical_rms_px']:.3f} px")
rel_b = summary["baseline"] / 100
got = np.array([budget["baseline"]["depth_mean_m"][str(zz)] for zz in DEPTHS])
lab.check("the estimate's baseline error costs e Z", np.allclose(
    got, baseline_depth_error(z, rel_b), rtol=1e-6, atol=1e-9), f"{got} m")
dcx = {cam: errors[cam]["principal_point_px"]["error"][0] for cam in ("left", "right")}
dd = (dcx["right"] / rig.right.f - dcx["left"] / rig.left.f) * rect.focal
predicted = disparity_depth_error(z, rect.focal, rect.baseline, dd)
got = np.array([budget["principal_point"]["depth_mean_m"][str(zz)] for zz in DEPTHS])
lab.check("the estimate's principal points cost what their x errors predict "
          "(delta_d = (dcx_right - dcx_left) f_rect / f, to 10 %)",
          np.all(np.abs(got - predicted) <= 0.1 * np.abs(predicted) + 1e-4),
          f"measured {np.round(got * 1e3, 2)} mm, predicted {np.round(predicted * 1e3, 2)} mm")
far = str(DEPTHS[-1])
# what cancels is the bias, the mean depth error; the rms of the whole estimate also holds its
# focal-length and distortion errors, which vary across the image and cancel nothing
mean_at_far = {g: budget[g]["depth_mean_m"][far] for g in ("principal_point", "rotation", "all")}
lab.check("the principal points and the rotation pull the depth opposite ways, and the whole "
          "estimate's mean depth error at 3 m is smaller than either's alone",
          mean_at_far["principal_point"] * mean_at_far["rotation"] < 0
          and abs(mean_at_far["all"]) < min(abs(mean_at_far["principal_point"]),
                                            abs(mean_at_far["rotation"])),
          "mean depth error at 3 m: " + ", ".join(f"{g} {v * 1e3:+.2f} mm"
                                                   for g, v in mean_at_far.items()))
print("  depth rms at 3 m: " + ", ".join(f"{g} {budget[g]['depth_rms_m'][far] * 1e3:.2f} mm"
                                          for g in ("principal_point", "rotation", "all"))
      + " (the whole estimate's rms also holds its focal and distortion errors)")

# %% [markdown]
# **Question.** Why is the whole estimate's mean depth error smaller than that of its
# principal points alone, or of its rotation alone (while its rms need not be)?
#
# BEGIN SOLUTION
# *Answer.* The board's corners do not fix each parameter on its own, only what they do
# together to the rays. A principal point moved by delta px turns every ray of that camera by
# about delta / f; a rotation of the pair by the same angle about the vertical axis undoes
# it. The calibration can trade one for the other at little cost in reprojection error, so
# its principal-point and rotation errors come out tied together and opposite, and cancel in
# the depth's bias (and, for the rows, the cy errors and the rotation about the x axis do the
# same). The rms does not have to fall: the focal-length and distortion errors, which vary
# across the image, are in the whole estimate too and cancel nothing.
# Mixing parts from two calibrations, or fixing one part to a "known" value while
# re-estimating the other, breaks the cancellation: a calibration is one thing, not a list
# of independent numbers.
# END SOLUTION

# %%
lab.done()
