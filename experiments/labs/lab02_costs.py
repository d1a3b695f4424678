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
# # Lab 2: matching costs under a gain and offset change
#
# Window matching assumes *brightness constancy* (CSCI 455 and Snavely CS5670, *Stereo*,
# slide "Your basic stereo matching algorithm": "assume brightness constancy"): a surface
# point has the same grey level in both cameras. Real cameras differ in exposure, gain and
# black level, and the lectures list costs that do not need equal brightness: Szeliski
# CSE 576, slide 20 ("Matching criteria": raw pixel values, ..., rank statistics [Zabih and
# Woodfill 94]) and the overview's "Information measure" section (SSD from a Gaussian noise
# model, SAD, normalised cross-correlation).
#
# The four costs of the project's engines (`stereo.COSTS`):
#
# | cost | per window | unchanged when the right image becomes a I + b? |
# |---|---|---|
# | SAD | sum of abs(L - R) | no |
# | SSD | sum of (L - R)^2 | no |
# | ZNCC | 1 - zero-mean normalised cross-correlation | yes, for a > 0 |
# | census | Hamming distance of "neighbour darker than centre" bits | yes, any increasing map |
#
# You write ZNCC and census for one pair of patches, check their invariance, then let the
# engine match a rendered pair whose right camera has another gain and black level.

# %%
import matplotlib.pyplot as plt
import numpy as np

from experiments.evaluation.visualize import colorize_disparity
from experiments.labs.common import Lab, score, textured_scene
from sim.geometry import Rig
from sim.render import render_capture
from sim.sensor import SensorModel
from stereo import block_match

lab = Lab("lab02_costs")
SCALE = lab.pick(test=0.25, classroom=1.0)
rig = Rig.default(SCALE)
ND = rig.ndisp
W = 7  # 7 x 7 windows: 48 census bits, within the engine's 64
COSTS = ("sad", "ssd", "zncc", "census")

scene = textured_scene("table", cells=160 * SCALE)
capture = render_capture(scene, rig, None, sensor=SensorModel(ambient=150), seed=0)
left, right = capture.left[0], capture.right[0]  # uint8 DN
gt = capture.gt_left[0]

# the right camera with 0.6 x the gain and a black level 40 DN higher, quantised again
GAIN, OFFSET = 0.6, 40.0
right_changed = np.clip(np.round(GAIN * right.astype(np.float64) + OFFSET), 0, 255)
right_changed = right_changed.astype(np.uint8)

# %%
fig, axes = plt.subplots(1, 4, figsize=(14, 3.2))
for ax, img, title in ((axes[0], left, "left"), (axes[1], right, "right, same camera"),
                       (axes[2], right_changed, f"right, gain x{GAIN}, +{OFFSET:g} DN")):
    ax.imshow(img, cmap="gray", vmin=0, vmax=255)
    ax.set_title(title)
    ax.set_axis_off()
axes[3].hist([left.ravel(), right_changed.ravel()], bins=64, range=(0, 255),
             label=["left", "right changed"])
axes[3].set_xlabel("grey level (DN)")
axes[3].legend()
fig.suptitle("Lab 2: the same scene, the right camera with another gain and offset")
lab.save(fig, "lab02_gain_offset")

# %% [markdown]
# ## Exercise 1: ZNCC of two patches
#
# Write `zncc_cost(p, q)`: for two patches of the same shape, subtract each patch's mean,
# divide by its norm, and return 1 minus the sum of the products (0 for a perfect match, 2
# for a perfect negative). A flat patch has no direction; return 1 for it.

# %%
def zncc_cost(p, q):
    """1 - zero-mean normalised cross-correlation of two patches, in [0, 2]."""
    # BEGIN SOLUTION
    a = np.asarray(p, np.float64).ravel()
    b = np.asarray(q, np.float64).ravel()
    a = a - a.mean()
    b = b - b.mean()
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0:
        return 1.0
    return float(1.0 - a @ b / (na * nb))
    # END SOLUTION


# %%
rng = np.random.default_rng(2)
patches = rng.uniform(0, 255, size=(20, W, W))
worst = max(abs(zncc_cost(p, q) - (1 - np.corrcoef(p.ravel(), q.ravel())[0, 1]))
            for p, q in zip(patches[:10], patches[10:], strict=True))
lab.check("zncc_cost is 1 - numpy's correlation coefficient", worst < 1e-9,
          f"largest difference {worst:.3g} on random patches")
p = patches[0]
lab.check("zncc_cost ignores a gain and an offset", abs(zncc_cost(p, 0.6 * p + 40)) < 1e-9
          and abs(zncc_cost(p, -p) - 2) < 1e-9,
          f"zncc_cost(p, 0.6p + 40) = {zncc_cost(p, 0.6 * p + 40):.3g} (want 0), "
          f"zncc_cost(p, -p) = {zncc_cost(p, -p):.3g} (want 2)")

# %% [markdown]
# ## Exercise 2: census bits and their Hamming distance
#
# Write `census_bits(patch)`: a boolean vector with one bit per pixel of the patch except the
# centre, True where that pixel is darker than the centre (row by row, skipping the centre).
# Then `hamming(p, q)`: the number of census bits that differ between two patches.

# %%
def census_bits(patch):
    """Bits (bool, w*w - 1) "neighbour < centre" of a w x w patch, row-major, no centre."""
    # BEGIN SOLUTION
    a = np.asarray(patch, np.float64)
    centre = a[a.shape[0] // 2, a.shape[1] // 2]
    bits = (a < centre).ravel()
    return np.delete(bits, a.size // 2)
    # END SOLUTION


def hamming(p, q):
    """Number of census bits that differ between patches p and q."""
    # BEGIN SOLUTION
    return int(np.count_nonzero(census_bits(p) != census_bits(q)))
    # END SOLUTION


# %%
bits = census_bits(p)
lab.check("census_bits has one bit per neighbour", np.shape(bits) == (W * W - 1,),
          f"shape {np.shape(bits)}, want ({W * W - 1},)")
small = np.array([[1, 5, 2], [7, 4, 9], [3, 4, 0]])  # centre 4; the 4 below it is not darker
lab.check("census_bits of a 3 x 3 patch worked out by hand",
          [bool(b) for b in census_bits(small)] == [True, False, True, False, False, True,
                                                    False, True],
          f"got {[int(b) for b in census_bits(small)]}, want [1, 0, 1, 0, 0, 1, 0, 1]")
lab.check("census ignores any increasing change of the grey levels",
          hamming(p, 0.6 * p + 40) == 0 and hamming(p, np.sqrt(p)) == 0
          and hamming(p, -p) == W * W - 1,
          f"hamming(p, 0.6p + 40) = {hamming(p, 0.6 * p + 40)}, hamming(p, sqrt(p)) = "
          f"{hamming(p, np.sqrt(p))} (want 0), hamming(p, -p) = {hamming(p, -p)} "
          f"(want {W * W - 1})")

# %% [markdown]
# ## The four costs on the whole image
#
# The engine matches with each cost (7 x 7 windows, L/R check, sub-pixel) against the
# unchanged right image and against the changed one. "Correct" is the share of evaluated
# pixels with an estimate within 1 px of the ground truth.

# %%
maps, correct = {}, {}
for cost in COSTS:
    for case, rgt in (("same", right), ("changed", right_changed)):
        d = block_match(left, rgt, ND, window=(W, W), cost=cost)
        maps[cost, case] = d
        correct[cost, case] = score(d, gt, rig)["correct"]
    print(f"{cost:7s} correct: same cameras {correct[cost, 'same']:6.1%}, gain and offset "
          f"{correct[cost, 'changed']:6.1%}")

# %%
fig, axes = plt.subplots(2, 4, figsize=(14, 5.6))
for j, cost in enumerate(COSTS):
    for i, case in enumerate(("same", "changed")):
        ax = axes[i, j]
        ax.imshow(colorize_disparity(maps[cost, case], vmin=0, vmax=ND))
        ax.set_title(f"{cost}, {case}: {correct[cost, case]:.0%} correct", fontsize=9)
        ax.set_axis_off()
fig.suptitle(f"Lab 2: {W}x{W} block matching; top: same cameras, bottom: right gain x{GAIN}, "
             f"+{OFFSET:g} DN")
lab.save(fig, "lab02_cost_maps")

fig, ax = plt.subplots(figsize=(7, 3.6))
x = np.arange(len(COSTS))
ax.bar(x - 0.2, [100 * correct[c, "same"] for c in COSTS], 0.4, label="same cameras")
ax.bar(x + 0.2, [100 * correct[c, "changed"] for c in COSTS], 0.4, label="gain and offset")
ax.set_xticks(x, COSTS)
ax.set_ylabel("correct (% of evaluated pixels)")
ax.legend()
ax.set_title(f"Lab 2: costs under a gain x{GAIN} and +{OFFSET:g} DN change")
lab.save(fig, "lab02_cost_scores")

# %%
for cost in ("zncc", "census"):
    change = abs(correct[cost, "changed"] - correct[cost, "same"])
    lab.check(f"{cost} does not care about the gain and offset", change < 0.02,
              f"{cost}: {correct[cost, 'same']:.1%} -> {correct[cost, 'changed']:.1%}")
for cost in ("sad", "ssd"):
    lab.check(f"{cost} breaks under the gain and offset",
              correct[cost, "changed"] < correct[cost, "same"] - 0.5,
              f"{cost}: {correct[cost, 'same']:.1%} -> {correct[cost, 'changed']:.1%}")

# %% [markdown]
# **Question.** SAD wins when both cameras are equal, ZNCC when they are not. Why does SAD
# fail, and what does census give up to be invariant to *any* increasing change?
#
# BEGIN SOLUTION
# *Answer.* SAD compares grey levels directly: after the change every right pixel differs by
# (1 - a) I - b from its left pixel, so the right disparity no longer has the lowest cost
# and a wrong one that happens to be closer in brightness wins. ZNCC subtracts each window's
# mean (the offset) and divides by its norm (the gain), so it only compares the window's
# shape. Census keeps only the order of each neighbour against the centre: it throws away
# the size of the differences, so in smooth texture, where differences are as small as the
# sensor noise, its bits are noisy; that is why it scores below SAD and ZNCC here even with
# equal cameras.
# END SOLUTION

# %%
lab.done()
