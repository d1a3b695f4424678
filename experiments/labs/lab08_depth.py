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
# # Lab 8: depth from disparity
#
# On a rectified pair with focal length f (px) and baseline B (m), similar triangles give
# Z = f B / d (CSCI 455 and Snavely CS5670, *Stereo*, slide "Depth from disparity"; the
# overview's "Detailed definition": d = k / z with k the baseline times the focal length;
# Szeliski CSE 576, slide 55). Middlebury's `calib.txt` adds `doffs`, the difference of the
# principal points: Z = f B / (d + doffs) (0 on our rig).
#
# A disparity error sigma_d becomes a depth error
#
# sigma_Z = |dZ/dd| sigma_d = Z^2 / (f B) sigma_d,
#
# growing with the square of the distance and shrinking with the baseline. Szeliski's slide
# 56 ("Choosing the baseline"): "too small: large depth error; too large: difficult search
# problem". The last step of the pipeline (CSCI 455, "Stereo reconstruction pipeline":
# calibrate, rectify, compute disparity, estimate depth; the overview's step 4) turns the
# disparity map into a point cloud.

# %%
import matplotlib.pyplot as plt
import numpy as np

import scenes
from experiments.evaluation.metrics import disparity_std_map
from experiments.evaluation.pointcloud import disparity_to_points, render_points
from experiments.labs.common import Lab, projector_patterns, score
from sim.geometry import Rig
from sim.io import write_ply
from sim.render import render_capture
from stereo import spacetime_match

lab = Lab("lab08_depth")
SCALE = lab.pick(test=0.25, classroom=1.0)
TRIALS = lab.pick(test=6, classroom=20)  # captures with independent sensor noise


def capture_and_match(scene, rig, trials=1):
    """(capture, (trials, H, W) disparity maps): SNB space-time SAD 5x3x3 on ``trials``
    noise draws of the same render."""
    cap = render_capture(scene, rig, projector_patterns(rig, "snb"), seed=0)
    maps = []
    for t in range(trials):
        c = cap if t == 0 else cap.redraw(seed=(0, t))
        maps.append(spacetime_match(c.left, c.right, rig.ndisp, window=(5, 3, 3)))
    return cap, np.stack(maps)


# %% [markdown]
# ## Exercise 1: Z = f B / (d + doffs)
#
# Write `depth_from_disparity(d, f, baseline, doffs)`: depth in metres, NaN where
# d + doffs <= 0 or d is not finite.

# %%
def depth_from_disparity(d, f, baseline, doffs=0.0):
    """Depth (m, float64 like d) of disparities d (px); NaN where there is none."""
    # BEGIN SOLUTION
    den = np.asarray(d, np.float64) + doffs
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.isfinite(den) & (den > 0), f * baseline / den, np.nan)
    # END SOLUTION


# %%
rig = Rig.default(SCALE)
slanted = scenes.load_scene("slanted")  # surfaces from 1.0 to 2.8 m
cap, maps = capture_and_match(slanted, rig, TRIALS)
gt = cap.gt_left[0]
z_mine = depth_from_disparity(gt.disparity, rig.focal, rig.baseline, rig.doffs)
ok = np.isfinite(gt.depth)
rel = np.nanmax(np.abs(z_mine[ok] - gt.depth[ok]) / gt.depth[ok])
lab.check("Z = fB/d turns the GT disparity into the rendered GT depth", rel < 1e-5,
          f"largest relative difference {rel:.2g}")
lab.check("no depth where there is no disparity",
          np.isnan(depth_from_disparity(np.array([np.nan, 0.0, -1.0]), 100.0, 0.1)).all())

# %% [markdown]
# ## Exercise 2: the depth error
#
# Write `depth_sigma(z, f, baseline, sigma_d)`: the first-order depth error Z^2 / (f B) *
# sigma_d (m).

# %%
def depth_sigma(z, f, baseline, sigma_d):
    """Standard deviation of depth (m) for a disparity standard deviation sigma_d (px)."""
    # BEGIN SOLUTION
    return np.asarray(z, np.float64) ** 2 / (f * baseline) * sigma_d
    # END SOLUTION


# %%
# the check: draw noisy disparities and measure the spread of their depths
rng = np.random.default_rng(8)
for z0 in (1.0, 2.0, 3.0):
    d0 = rig.focal * rig.baseline / z0
    zs = depth_from_disparity(d0 + rng.normal(0, 0.05, 200_000), rig.focal, rig.baseline)
    predicted = depth_sigma(z0, rig.focal, rig.baseline, 0.05)
    lab.check(f"depth_sigma predicts the spread of noisy depths at Z = {z0:g} m",
              abs(np.std(zs) / predicted - 1) < 0.03,
              f"measured {np.std(zs) * 1000:.2f} mm, predicted {predicted * 1000:.2f} mm")

# %% [markdown]
# ## The measured depth error against Z
#
# The same render with TRIALS independent noise draws: the spread of each pixel's disparity
# over the trials (sigma_d) and of its depth (sigma_Z), for the pixels estimated within 1 px
# in every trial, by depth bins.

# %%
def binned(rig, cap, maps):
    """Per depth bin: (bin centres m, median sigma_Z measured m, median predicted m,
    pixels)."""
    gt = cap.gt_left[0]
    good = np.all(np.abs(maps - gt.disparity) <= 1.0, axis=0) & gt.evaluated
    sd = disparity_std_map(maps)
    zs = depth_from_disparity(maps, rig.focal, rig.baseline)
    sz = np.std(zs, axis=0)
    edges = np.arange(1.0, 3.01, 0.25)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = good & (gt.depth >= lo) & (gt.depth < hi)
        if sel.sum() >= 30:
            pred = depth_sigma(gt.depth[sel], rig.focal, rig.baseline, sd[sel])
            out.append((0.5 * (lo + hi), float(np.median(sz[sel])), float(np.median(pred)),
                        int(sel.sum())))
    return np.array(out)


narrow = binned(rig, cap, maps)
for zc, meas, pred, n in narrow:
    print(f"Z {zc:.2f} m: sigma_Z measured {meas * 1000:6.2f} mm, Z^2/(fB) sigma_d "
          f"{pred * 1000:6.2f} mm ({int(n)} px)")
ratio = narrow[:, 1] / narrow[:, 2]
lab.check("the measured depth spread follows Z^2/(fB) sigma_d in every depth bin",
          len(narrow) >= 3 and np.all((ratio > 0.8) & (ratio < 1.25)), f"ratios {ratio}")
lab.check("the depth error grows with the distance", narrow[-2, 1] > 2 * narrow[0, 1],
          f"sigma_Z {narrow[0, 1] * 1000:.2f} mm at {narrow[0, 0]:.2f} m, "
          f"{narrow[-2, 1] * 1000:.2f} mm at {narrow[-2, 0]:.2f} m")

fig, ax = plt.subplots(figsize=(8, 3.8))
ax.plot(narrow[:, 0], 1000 * narrow[:, 1], "o", label="measured (median per bin)")
ax.plot(narrow[:, 0], 1000 * narrow[:, 2], "-", label="Z^2/(fB) sigma_d")
ax.set_xlabel("depth Z (m)")
ax.set_ylabel("sigma_Z (mm)")
ax.grid(alpha=0.3)
ax.legend()
ax.set_title(f"Lab 8: depth noise on `slanted`, SNB space-time 5x3x3, {TRIALS} noise draws")
lab.save(fig, "lab08_depth_error")

# %% [markdown]
# ## Twice the baseline
#
# The same scene with B = 0.2 m: every disparity doubles, so the search range must double
# too, and a surface point must be seen from two cameras further apart.

# %%
wide = Rig.default(SCALE, baseline=0.2, ndisp=2 * rig.ndisp)
cap_w, maps_w = capture_and_match(slanted, wide, TRIALS)
gt_w = cap_w.gt_left[0]
binned_w = binned(wide, cap_w, maps_w)
common = [z for z in narrow[:, 0] if z in set(binned_w[:, 0])]
gain = np.array([binned_w[binned_w[:, 0] == z, 1][0] / narrow[narrow[:, 0] == z, 1][0]
                 for z in common])
hidden = {name: 1 - float(g.nonoccluded[g.valid].mean()) for name, g in
          (("B = 0.1 m", gt), ("B = 0.2 m", gt_w))}
print(f"sigma_Z(B = 0.2) / sigma_Z(B = 0.1) per bin: {np.round(gain, 2)}; hidden from the "
      f"right camera: {hidden}")
fig, axes = plt.subplots(1, 2, figsize=(12, 3.8))
axes[0].plot(narrow[:, 0], 1000 * narrow[:, 1], "o-", label="B = 0.1 m")
axes[0].plot(binned_w[:, 0], 1000 * binned_w[:, 1], "s-", label="B = 0.2 m")
axes[0].set_xlabel("depth Z (m)")
axes[0].set_ylabel("sigma_Z (mm)")
axes[0].legend()
axes[0].grid(alpha=0.3)
axes[1].bar(list(hidden), [100 * v for v in hidden.values()])
axes[1].set_ylabel("surface hidden from the right camera (%)")
fig.suptitle("Lab 8: a wider baseline, less depth noise, more occlusion, twice the search")
lab.save(fig, "lab08_baseline")
lab.check("twice the baseline halves the depth error (for the same disparity noise)",
          len(gain) >= 3 and 0.3 < np.median(gain) < 0.7, f"ratios per bin {gain}")
lab.check("twice the baseline hides more of the scene from the right camera",
          hidden["B = 0.2 m"] > hidden["B = 0.1 m"], f"{hidden}")

# %% [markdown]
# ## Exercise 3: a point cloud and a plane
#
# `experiments.evaluation.pointcloud.disparity_to_points` back-projects a disparity map: X = (x - cx)
# Z / f, Y = (y - cy) Z / f. On the `wall` scene (a plane exactly 1.5 m in front of the
# camera) the points should lie on the plane z = 1.5. Write `fit_plane(points)`: the unit
# normal n and the offset c of the least-squares plane n . p = c (hint: the normal is the
# right singular vector of the centred points with the smallest singular value); make
# c >= 0.

# %%
def fit_plane(points):
    """(n (3,) unit normal, c metres) of the least-squares plane n . p = c, c >= 0."""
    # BEGIN SOLUTION
    p = np.asarray(points, np.float64)
    centre = p.mean(axis=0)
    normal = np.linalg.svd(p - centre, full_matrices=False)[2][-1]
    offset = float(normal @ centre)
    if offset < 0:
        normal, offset = -normal, -offset
    return normal, offset
    # END SOLUTION


# %%
wall_cap, wall_maps = capture_and_match(scenes.load_scene("wall"), rig)
points, _ = disparity_to_points(wall_maps[0], rig.calib())
n, c = fit_plane(points)
tilt = np.degrees(np.arccos(min(1.0, abs(n[2]))))
lab.check("the wall's points lie on z = 1.5 m", tilt < 0.5 and abs(c - 1.5) < 0.005,
          f"normal {np.round(n, 4)} ({tilt:.2f} degrees from the optical axis), "
          f"offset {c:.4f} m")
residual = np.abs(points @ n - c)
print(f"{len(points)} points, residual RMS {np.sqrt(np.mean(residual ** 2)) * 1000:.2f} mm")

# %%
table_cap, table_maps = capture_and_match(scenes.load_scene("table"), rig)
print(f"table, SNB w_t = 3: {score(table_maps[0], table_cap.gt_left[0], rig)['correct']:.1%} "
      "correct")
pts, cols = disparity_to_points(table_maps[0], rig.calib(), image=table_cap.left[0],
                                max_depth=3.0)
write_ply(lab.out / "lab08_table.ply", pts, cols)
fig, ax = plt.subplots(figsize=(8, 6))
ax.imshow(render_points(pts, size=(640, 480)))
ax.set_axis_off()
ax.set_title("Lab 8: the table's point cloud (SNB, w_t = 3), coloured by depth; "
             "lab08_table.ply opens in MeshLab", fontsize=9)
lab.save(fig, "lab08_points")

# %% [markdown]
# **Question.** Which baseline would you choose for a sensor that must work from 1 to 3 m,
# and what limits it on each side?
#
# BEGIN SOLUTION
# *Answer.* sigma_Z = Z^2 sigma_d / (f B): at the far end (3 m) the error is 9 times that
# at 1 m, so the baseline is chosen for the far end's accuracy. A longer baseline lowers the
# error in proportion, but the disparity range f B (1/Z_near - 1/Z_far) grows with it (a
# longer search: more time, more chances of a wrong match; the projected code must stay
# unique over the longer range, lab 6), and more of the scene is seen by one camera only
# (occlusion). Szeliski's slide 56: too small, large depth error; too large, a difficult
# search.
# END SOLUTION

# %%
lab.done()
