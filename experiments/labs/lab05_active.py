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
# # Lab 5: active vs passive stereo on textureless surfaces
#
# Window matching "fails in textureless areas" (Szeliski CSE 576, slide 31) and among the
# causes of errors the slides list "low-contrast image regions" (CSCI 455 and Snavely
# CS5670, *Stereo*, slide "What will cause errors?"). *Active* stereo projects light to make
# the texture (same slides, "Active stereo with structured light": "simplifies the
# correspondence problem"); the overview's "Active stereo vision" section calls the case we
# simulate *conventional active stereo*: the projector only adds texture, and the matching
# is still camera to camera. Lim 2009 opens with it (Sec. I, Fig. 1): the same block stereo
# on an untextured scene, without and with the single-shot SNB pattern.
#
# The `table` scene has no texture at all: uniform albedos. We render it lit by the room
# only (passive) and by the single-shot SNB pattern (active), match both with 5 x 5 SAD
# block stereo and the L/R check, and relate each pixel's success to the contrast in its
# window.

# %%
import cv2
import matplotlib.pyplot as plt
import numpy as np

import scenes
from experiments.evaluation.visualize import colorize_disparity, colorize_error
from experiments.labs.common import Lab, projector_patterns, score
from sim.geometry import Rig
from sim.render import render_capture
from sim.sensor import SensorModel
from stereo import block_match

lab = Lab("lab05_active")
SCALE = lab.pick(test=0.25, classroom=1.0)
rig = Rig.default(SCALE)
ND = rig.ndisp
W = 5
scene = scenes.load_scene("table")
captures = {
    "passive": render_capture(scene, rig, None, sensor=SensorModel(ambient=120), seed=0),
    "active": render_capture(scene, rig, projector_patterns(rig, "single-shot"), seed=0),
}
gt = captures["active"].gt_left[0]
evaluated = gt.evaluated  # surface, seen by both cameras and lit by the projector

# %%
fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
for ax, (name, cap) in zip(axes, captures.items(), strict=True):
    ax.imshow(cap.left[0], cmap="gray", vmin=0, vmax=255)
    ax.set_title(f"left, {name}")
    ax.set_axis_off()
fig.suptitle("Lab 5: the textureless table, room light only (passive) and the single-shot "
             "SNB pattern (active)")
lab.save(fig, "lab05_images")

# %% [markdown]
# ## Exercise 1: contrast in a window
#
# Write `window_std(image, w)`: for every pixel, the standard deviation (population, in DN)
# of the grey levels in the w x w window around it. Use box sums of the image and of its
# square: var = mean(I^2) - mean(I)^2. Border pixels may hold anything.

# %%
def window_std(image, w):
    """Standard deviation (float64 (H, W), DN) of each pixel's w x w window."""
    # BEGIN SOLUTION
    f = np.asarray(image, np.float64)
    mean = cv2.boxFilter(f, -1, (w, w))
    mean_sq = cv2.boxFilter(f * f, -1, (w, w))
    return np.sqrt(np.maximum(mean_sq - mean * mean, 0.0))
    # END SOLUTION


# %%
img = captures["passive"].left[0]
contrast = {name: window_std(cap.left[0], W) for name, cap in captures.items()}
rng = np.random.default_rng(5)
h, w = img.shape
r = W // 2
pick = [(int(y), int(x)) for y, x in zip(rng.integers(r, h - r, 50), rng.integers(r, w - r, 50),
                                         strict=True)]
worst = max(abs(contrast["passive"][y, x] - np.std(img[y - r:y + r + 1, x - r:x + r + 1]))
            for y, x in pick)
lab.check("window_std is numpy's std of the window at 50 random pixels", worst < 1e-6,
          f"largest difference {worst:.3g} DN")

# %% [markdown]
# ## Exercise 2: the share of correct pixels
#
# Write `correct_share(disparity, gt_disparity, evaluated)`: the share of the evaluated
# pixels whose estimate is within 1 px of the ground truth; a missing estimate (NaN) counts
# as wrong.

# %%
def correct_share(disparity, gt_disparity, evaluated):
    """Share (0..1) of evaluated pixels with |d - gt| <= 1 px (holes are wrong)."""
    # BEGIN SOLUTION
    err = np.abs(np.asarray(disparity, np.float64) - gt_disparity)
    with np.errstate(invalid="ignore"):
        return float(np.mean(err[evaluated] <= 1.0))
    # END SOLUTION


# %%
maps, scores, mine = {}, {}, {}
for name, cap in captures.items():
    maps[name] = block_match(cap.left[0], cap.right[0], ND, window=(W, W))
    scores[name] = score(maps[name], gt, rig)
    mine[name] = correct_share(maps[name], gt.disparity, evaluated)
    print(f"{name:8s} coverage {scores[name]['coverage']:6.1%}  correct "
          f"{scores[name]['correct']:6.1%}  bad-1 of the estimates {scores[name]['bad_1_0']:6.1%}"
          f"  window contrast median {np.median(contrast[name][evaluated]):.1f} DN")
lab.check("correct_share is 1 - totbad_1_0 of experiments.evaluation.metrics",
          all(abs(mine[n] - scores[n]["correct"]) < 1e-9 for n in captures),
          f"yours {mine}, metrics {({n: scores[n]['correct'] for n in captures})}")

# %%
fig, axes = plt.subplots(2, 3, figsize=(13, 6))
axes[0, 0].imshow(colorize_disparity(gt.disparity, vmin=0, vmax=ND))
axes[0, 0].set_title("ground truth")
axes[1, 0].imshow(evaluated, cmap="gray")
axes[1, 0].set_title("evaluated (lit by the projector, seen twice)")
for j, name in enumerate(captures, start=1):
    axes[0, j].imshow(colorize_disparity(maps[name], vmin=0, vmax=ND))
    axes[0, j].set_title(f"{name}: coverage {scores[name]['coverage']:.0%}, correct "
                         f"{scores[name]['correct']:.0%}", fontsize=9)
    axes[1, j].imshow(colorize_error(maps[name], gt.disparity, limit=2.0))
    axes[1, j].set_title(f"{name}: error -2..+2 px (black: hole)", fontsize=9)
for ax in axes.flat:
    ax.set_axis_off()
fig.suptitle("Lab 5: block SAD 5x5 with L/R check, passive and active (paper Fig. 1)")
lab.save(fig, "lab05_maps")

# %%
bins = np.array([0, 2, 4, 8, 16, 32, 256])
fig, ax = plt.subplots(figsize=(8, 3.8))
for name in captures:
    ok = np.abs(maps[name] - gt.disparity) <= 1.0
    c = contrast[name][evaluated]
    idx = np.digitize(c, bins) - 1
    rates = [ok[evaluated][idx == i].mean() if np.sum(idx == i) >= 20 else np.nan
             for i in range(len(bins) - 1)]
    ax.semilogx(0.5 * (bins[:-1] + bins[1:]) + 0.5, 100 * np.array(rates), "o-", label=name)
ax.set_xlabel("contrast in the 5x5 window: std of the grey levels (DN)")
ax.set_ylabel("correct (% of the pixels)")
ax.grid(alpha=0.3)
ax.legend()
ax.set_title("Lab 5: a window needs contrast above the noise")
lab.save(fig, "lab05_contrast")

# %%
ok_passive = np.abs(maps["passive"] - gt.disparity) <= 1.0
high = evaluated & (contrast["passive"] > 4.0)
low = evaluated & (contrast["passive"] <= 4.0)
lab.check("passive: pixels with contrast (> 4 DN) are matched far more often than the rest",
          ok_passive[high].mean() > 2 * ok_passive[low].mean(),
          f"correct {ok_passive[high].mean():.1%} above 4 DN ({high.sum()} px), "
          f"{ok_passive[low].mean():.1%} below ({low.sum()} px)")
lab.check("passive: most estimates that survive the L/R check are wrong",
          scores["passive"]["bad_1_0"] > 0.5, f"bad-1 {scores['passive']['bad_1_0']:.1%}")
lab.check("the pattern multiplies coverage by more than 1.5 and correct pixels by more than 5",
          scores["active"]["coverage"] > 1.5 * scores["passive"]["coverage"]
          and scores["active"]["correct"] > 5 * scores["passive"]["correct"],
          f"coverage {scores['passive']['coverage']:.1%} -> {scores['active']['coverage']:.1%},"
          f" correct {scores['passive']['correct']:.1%} -> {scores['active']['correct']:.1%}")

# %% [markdown]
# **Question.** The passive map is not empty: a third or more of the pixels have an estimate.
# Where do they come from, and why does the L/R check not remove them?
#
# BEGIN SOLUTION
# *Answer.* On a uniform surface every window differs from every other only by sensor noise
# (about 2 DN here), so the cost curve is flat and its minimum falls on a random disparity.
# The L/R check keeps a pixel when the right view's winner points back to it; with flat
# curves that happens by chance often enough (a few disparities out of the search range),
# so noise survives the check as confident-looking wrong estimates. The correct ones sit
# where the scene itself has contrast: object outlines and shading edges. The projected
# pattern puts 18-20 DN of contrast in every lit window, and the same algorithm becomes a
# dense depth sensor (Lim 2009, Sec. I: "a typical stereo unit turns to a high-quality dense
# depth sensor").
# END SOLUTION

# %%
lab.done()
