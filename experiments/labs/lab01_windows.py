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
# # Lab 1: pixel vs window matching
#
# The lectures' "basic stereo algorithm" (CSCI 455 and Snavely CS5670, *Stereo*, slide "Your
# basic stereo algorithm"): for each pixel of the left image, compare it with every pixel on
# the same epipolar line of the right image and keep the one with the lowest matching cost.
# On a rectified pair the epipolar line is the same row, and the pixel found at x - d gives
# the disparity d. The slide after it ("Improvement: match windows") compares small windows
# instead of single pixels, and "Window size" (also Szeliski CSE 576, slide 23,
# "Neighborhood size") shows the trade-off with W = 3 and W = 20: "smaller neighborhood: more
# details; larger neighborhood: fewer isolated mistakes".
#
# In this lab you write that algorithm for one pixel and for a window, check it against the
# project's engine (`stereo.block_match`), and measure the trade-off on a rendered scene with
# exact ground truth: a table with boxes, a sphere and cables in front of a wall, every
# surface carrying a noise texture (passive stereo needs texture; lab 5 is about surfaces
# without it).

# %%
import cv2
import matplotlib.pyplot as plt
import numpy as np

from experiments.evaluation.visualize import colorize_disparity, colorize_error
from experiments.labs.common import Lab, score, textured_scene, to_float
from sim.geometry import Rig
from sim.render import render_capture
from sim.sensor import SensorModel
from stereo import block_match

lab = Lab("lab01_windows")
SCALE = lab.pick(test=0.25, classroom=1.0)  # 160 x 120 or 640 x 480 cameras
rig = Rig.default(SCALE)
ND = rig.ndisp  # disparities 0 .. ND - 1 are searched

# the projector is off (patterns None); ambient light shows the texture
scene = textured_scene("table", cells=40 * SCALE)
capture = render_capture(scene, rig, None, sensor=SensorModel(ambient=150), seed=0)
left_u8, right_u8 = capture.left[0], capture.right[0]  # uint8 grey levels (DN)
left, right = to_float(left_u8), to_float(right_u8)  # float32 in [0, 1]
gt = capture.gt_left[0]  # exact ground truth of the left view
print(f"{rig.left.width} x {rig.left.height} px, disparities 0..{ND - 1}, GT "
      f"{np.nanmin(gt.disparity):.1f}..{np.nanmax(gt.disparity[np.isfinite(gt.disparity)]):.1f} px")

# %%
fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
axes[0].imshow(left, cmap="gray")
axes[0].set_title("left")
axes[1].imshow(right, cmap="gray")
axes[1].set_title("right")
axes[2].imshow(colorize_disparity(gt.disparity, vmin=0, vmax=ND))
axes[2].set_title("ground-truth disparity (blue far, red near)")
for ax in axes:
    ax.set_axis_off()
fig.suptitle(f"Lab 1: the textured table, passive, {rig.left.width}x{rig.left.height}")
lab.save(fig, "lab01_pair")

# %% [markdown]
# ## Exercise 1: match pixels, then windows
#
# Write `match_sad(left, right, ndisp, w)`: for every pixel (x, y) and every disparity
# d = 0 .. ndisp - 1, the cost is the sum of absolute differences (SAD) between the w x w
# window around (x, y) in the left image and the one around (x - d, y) in the right image,
# for the d whose right window lies inside the image (x - d - w // 2 >= 0); return the
# disparity of the lowest cost (on a tie, the smallest d) as a float array, NaN where the
# left window leaves the image (w // 2 pixels at each border). With w = 1 this is the basic
# pixel algorithm.
#
# Hints: build the cost volume C[d, y, x] one disparity at a time (shift the right image by
# d columns), sum each cost image over the window with `cv2.boxFilter(..., normalize=False)`
# or cumulative sums, then `np.argmin` over d. Use float64 so that sums are exact.

# %%
def match_sad(left, right, ndisp, w):
    """Winner-take-all SAD disparity (px, float64 (H, W), NaN = none) with a w x w window."""
    # BEGIN SOLUTION
    a = np.asarray(left, np.float64)
    b = np.asarray(right, np.float64)
    h, width = a.shape
    r = w // 2
    cost = np.full((ndisp, h, width), np.inf)
    for d in range(ndisp):
        diff = np.full((h, width), np.inf)
        diff[:, d:] = np.abs(a[:, d:] - b[:, :width - d])
        diff[~np.isfinite(diff)] = 1e9  # outside the right image: never the winner
        summed = cv2.boxFilter(diff, -1, (w, w), normalize=False,
                               borderType=cv2.BORDER_CONSTANT)
        summed[:, :d + r] = np.inf  # the right window would leave the image
        cost[d] = summed
    disp = np.argmin(cost, axis=0).astype(np.float64)
    disp[~np.isfinite(cost.min(axis=0))] = np.nan
    disp[:r, :] = np.nan
    disp[h - r:, :] = np.nan
    disp[:, :r] = np.nan
    disp[:, width - r:] = np.nan
    return disp
    # END SOLUTION


# %%
# The check: the project's engine without its extras (no L/R check, no sub-pixel fit) is
# the same algorithm; both get the uint8 images, so every SAD is an exact integer.
for w in (1, 5):
    mine = match_sad(left_u8, right_u8, ND, w)
    ref = block_match(left_u8, right_u8, ND, window=(w, w), lr_check=False, subpixel=False)
    both = np.isfinite(ref) & np.isfinite(mine)
    agree = float(np.mean(mine[both] == ref[both])) if both.any() else 0.0
    lab.check(f"match_sad with w = {w} agrees with stereo.block_match", agree > 0.995
              and both.sum() > 0.9 * np.isfinite(ref).sum(),
              f"{agree:.1%} of {both.sum()} pixels agree; {np.isfinite(ref).sum()} pixels have "
              "an engine estimate. Check the borders, the tie rule (smallest d) and the shift "
              "direction (left x matches right x - d)")

# %% [markdown]
# ## Window 3 against window 21
#
# The slides show W = 3 and W = 20; windows here are odd so that they have a centre, so we
# use 21. From now on the engine does the matching, with its L/R check (a pixel is kept when
# the right view's match points back to it, to within 1 px) and a sub-pixel fit.

# %%
def edge_band(disparity, radius):
    """True within ``radius`` px of a depth edge (a GT disparity jump above 1 px)."""
    g = np.where(np.isfinite(disparity), disparity, 0).astype(np.float32)
    k = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
    return (cv2.dilate(g, k) - cv2.erode(g, k)) > 1.0


evaluated = gt.evaluated  # surface seen by both cameras (the projector is off: all "lit")
near_edge = edge_band(gt.disparity, 3) & evaluated
away = evaluated & ~near_edge

WINDOWS = (1, 3, 5, 7, 9, 11, 15, 21)
maps, rows = {}, []
for w in WINDOWS:
    d = block_match(left, right, ND, window=(w, w))
    maps[w] = d
    s = score(d, gt, rig)
    wrong = ~(np.abs(d - gt.disparity) <= 1.0)  # holes count as wrong
    rows.append({"window": w, "coverage": s["coverage"], "correct": s["correct"],
                 "bad_1_0": s["bad_1_0"], "wrong_near_edges": float(wrong[near_edge].mean()),
                 "wrong_away": float(wrong[away].mean())})
    print(f"{w:2d}x{w:<2d} coverage {s['coverage']:6.1%}  correct {s['correct']:6.1%}  "
          f"bad-1 {s['bad_1_0']:6.1%}  wrong near edges {rows[-1]['wrong_near_edges']:6.1%}  "
          f"away from edges {rows[-1]['wrong_away']:6.1%}")

# %%
fig, axes = plt.subplots(2, 3, figsize=(12, 6.4))
axes[0, 0].imshow(colorize_disparity(gt.disparity, vmin=0, vmax=ND))
axes[0, 0].set_title("ground truth")
axes[1, 0].imshow(near_edge, cmap="gray")
axes[1, 0].set_title("within 3 px of a depth edge")
for col, w in ((1, 3), (2, 21)):
    axes[0, col].imshow(colorize_disparity(maps[w], vmin=0, vmax=ND))
    axes[0, col].set_title(f"window {w}x{w}: disparity")
    axes[1, col].imshow(colorize_error(maps[w], gt.disparity, limit=2.0))
    axes[1, col].set_title(f"{w}x{w}: error, -2..+2 px (black: hole)")
for ax in axes.flat:
    ax.set_axis_off()
fig.suptitle("Lab 1: window 3 vs 21 (block SAD, L/R check, sub-pixel)")
lab.save(fig, "lab01_window_3_vs_21")

# %%
ws = [r["window"] for r in rows]
fig, axes = plt.subplots(1, 2, figsize=(12, 4))
axes[0].plot(ws, [100 * r["correct"] for r in rows], "o-", label="correct (within 1 px)")
axes[0].plot(ws, [100 * r["coverage"] for r in rows], "s--", label="coverage")
axes[0].plot(ws, [100 * r["bad_1_0"] for r in rows], "^:", label="bad-1 (of estimates)")
axes[0].set_ylabel("% of evaluated pixels")
axes[1].plot(ws, [100 * r["wrong_near_edges"] for r in rows], "o-", label="near depth edges")
axes[1].plot(ws, [100 * r["wrong_away"] for r in rows], "s-", label="away from edges")
axes[1].set_ylabel("% wrong or missing")
for ax in axes:
    ax.set_xlabel("window (px)")
    ax.grid(alpha=0.3)
    ax.legend()
fig.suptitle("Lab 1: error and coverage against the window")
lab.save(fig, "lab01_window_sweep")

# %% [markdown]
# ## Exercise 2: read the curves
#
# Set `best_window` to the window with the most correct pixels, from `rows`.

# %%
# BEGIN SOLUTION
best_window = max(rows, key=lambda r: r["correct"])["window"]
# END SOLUTION

# %%
by = {r["window"]: r for r in rows}
lab.check("best_window is the window with the most correct pixels",
          by[best_window]["correct"] == max(r["correct"] for r in rows),
          f"window {best_window} has {by[best_window]['correct']:.1%} correct")
lab.check("one pixel is not enough: 1x1 gets less than half the best window's correct pixels",
          by[1]["correct"] < 0.5 * by[best_window]["correct"],
          f"1x1 {by[1]['correct']:.1%}, best {by[best_window]['correct']:.1%}")
lab.check("the best window lies strictly between 3 and 21 (the trade-off of the slides)",
          3 < best_window < 21, f"best window {best_window}")
ratio = {w: by[w]["wrong_near_edges"] / by[w]["wrong_away"] for w in (3, 21)}
lab.check("window 21's mistakes gather at depth edges, window 3's do not",
          ratio[21] > 1.3 and ratio[21] > ratio[3] + 0.3,
          f"wrong near edges / wrong away: 3x3 {ratio[3]:.2f}, 21x21 {ratio[21]:.2f}")

# %% [markdown]
# **Question.** Why does the 21 x 21 window go wrong at depth edges, and why does the 3 x 3
# window go wrong everywhere?
#
# BEGIN SOLUTION
# *Answer.* A 21-pixel window near an edge holds pixels of both surfaces; the surface with
# more texture in the window wins, so the disparity of the nearer object spreads over the
# background ("foreground fattening"): the window assumes one disparity for all its pixels.
# A 3 x 3 window holds only 9 grey levels, so with sensor noise many wrong disparities fit
# about as well as the right one (isolated mistakes), and the L/R check rejects many pixels
# (holes). Between the two, the best window is large enough to average the noise and small
# enough to fit the surfaces: Szeliski's slide 23 and the adaptive windows of Kanade and
# Okutomi cited in the CSCI 455 slides.
# END SOLUTION

# %%
lab.done()
