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
# # Lab 3: the disparity-space image and why ambiguity happens
#
# Stack the matching cost of every pixel of one scanline at every disparity and you get the
# *disparity-space image* C(x, y, d) of that row (CSCI 455 and Snavely CS5670, *Stereo*,
# slide "Stereo as energy minimization": "C(x, y, d); the disparity space image (DSI)" for the
# row y = 141). Window matching picks the minimum of each column of the DSI independently
# (next slide: "Greedy selection of best match"; Szeliski CSE 576, slide 30: "choose winning
# disparity at each pixel"). That works when each column has one clear valley. This lab
# looks at the valleys under three lights on the textureless `table` scene:
#
# * the projector off (ambient light only): nothing to match (Szeliski slide 31: window
#   stereo "fails in textureless areas");
# * a periodic pattern, black and white stripes: a valley every period, several as deep as
#   the true one (how deep each is depends on where whole-pixel d meets the stripes);
# * the single-shot SNB pattern (Lim 2009, Fig. 6c): a code that does not repeat within the
#   search range, so one valley (Lim 2009, Sec. II.A: "if all substrings encountered in the
#   scanning process are unique, the correspondence will be searched without any ambiguity").

# %%
import matplotlib.pyplot as plt
import numpy as np

import scenes
from experiments.labs.common import Lab, projector_patterns
from sim.geometry import Rig
from sim.render import render_capture
from sim.sensor import SensorModel
from stereo import block_match

lab = Lab("lab03_dsi")
SCALE = lab.pick(test=0.25, classroom=1.0)
rig = Rig.default(SCALE)
ND = rig.ndisp
W = 5  # 5 x 5 SAD windows, the paper's for block stereo
scene = scenes.load_scene("table")

p = rig.projector
stripes = ((np.arange(p.width) // 4) % 2).astype(np.float32)  # 4 px white, 4 px black
periodic = np.broadcast_to(stripes, (1, p.height, p.width)).copy()
PERIOD_PX = rig.stripe_width_camera_px(8)  # one black and one white stripe, camera px
lights = {
    "projector off": (None, SensorModel(ambient=120)),
    "periodic stripes": (periodic, SensorModel()),
    "single-shot SNB": (projector_patterns(rig, "single-shot"), SensorModel()),
}
images = {}
for name, (patterns, sensor) in lights.items():
    cap = render_capture(scene, rig, patterns, sensor=sensor, seed=0)
    images[name] = (cap.left[0], cap.right[0])
gt = cap.gt_left[0]
print(f"periodic pattern: {PERIOD_PX:g} camera px per period; search range 0..{ND - 1} px")

# %%
fig, axes = plt.subplots(1, 3, figsize=(13, 3.3))
for ax, (name, (lft, _)) in zip(axes, images.items(), strict=True):
    ax.imshow(lft, cmap="gray", vmin=0, vmax=255)
    ax.set_title(f"left, {name}")
    ax.set_axis_off()
fig.suptitle("Lab 3: the table scene under three lights")
lab.save(fig, "lab03_illuminations")

# %% [markdown]
# ## The DSI of one row
#
# `dsi_row` computes the SAD of the W x W windows centred on row y for every x and d
# (infinite where the right window would leave the image). Its winner-take-all is exactly
# the engine's block matching without the L/R check and the sub-pixel fit, which the cell
# after it checks.

# %%
def dsi_row(left, right, y, ndisp, w):
    """SAD window costs C[d, x] (float64 (ndisp, W), inf = not admissible) of row y."""
    r = w // 2
    a = np.asarray(left[y - r:y + r + 1], np.float64)
    b = np.asarray(right[y - r:y + r + 1], np.float64)
    width = a.shape[1]
    cost = np.full((ndisp, width), np.inf)
    for d in range(ndisp):
        diff = np.abs(a[:, d:] - b[:, :width - d]).sum(axis=0)  # column sums, x = d..W-1
        box = np.convolve(diff, np.ones(w), mode="valid")  # window centres x = d+r..W-1-r
        cost[d, d + r:width - r] = box
    return cost


# the row through the middle of the white box, and three pixels on it
ids = [o.name for o in scene.objects]
box = gt.object_id == ids.index("box-white")
ys, xs = np.nonzero(box & gt.evaluated)
Y = int(np.median(ys))
on_box = np.nonzero(box[Y] & gt.evaluated[Y])[0]
X_BOX = int(on_box[len(on_box) // 2])
print(f"row {Y}; pixel on the white box x = {X_BOX}, GT d = {gt.disparity[Y, X_BOX]:.2f} px")

dsis = {name: dsi_row(lft, rgt, Y, ND, W) for name, (lft, rgt) in images.items()}
lft, rgt = images["single-shot SNB"]
engine = block_match(lft, rgt, ND, window=(W, W), lr_check=False, subpixel=False)[Y]
mine = np.argmin(dsis["single-shot SNB"], axis=0).astype(float)
ok = np.isfinite(engine)
lab.check("the DSI's winner-take-all is the engine's block matching",
          np.mean(mine[ok] == engine[ok]) > 0.995,
          f"{np.mean(mine[ok] == engine[ok]):.1%} of the row agrees")

# %%
fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
xg = np.arange(gt.disparity.shape[1])
for ax, (name, c) in zip(axes, dsis.items(), strict=True):
    finite = c[np.isfinite(c)]
    ax.imshow(np.where(np.isfinite(c), c, np.nan), aspect="auto", cmap="viridis",
              vmin=finite.min(), vmax=np.percentile(finite, 95), origin="lower",
              interpolation="nearest")
    ax.plot(xg, gt.disparity[Y], "r.", ms=2, label="ground truth")
    ax.axvline(X_BOX, color="w", lw=0.8)
    ax.set_ylabel("d (px)")
    ax.set_title(f"DSI of row {Y}, {name} (dark = low cost)", fontsize=9)
axes[0].legend(loc="upper right", fontsize=8)
axes[-1].set_xlabel("x (px)")
fig.suptitle("Lab 3: disparity-space images, SAD 5x5")
lab.save(fig, "lab03_dsi")

# %% [markdown]
# ## Exercise 1: find the valleys of a cost curve
#
# Write `local_minima(curve)`: the indices d where the cost is lower than at d - 1 and not
# higher than at d + 1 (at the two ends, compare with the one neighbour); infinite costs are
# never minima. Then `ambiguous_minima(curve, tol)`: the local minima whose cost is within
# `tol` x (largest - smallest finite cost) of the smallest.

# %%
def local_minima(curve):
    """Indices (int array, ascending) of the local minima of a 1-D cost curve."""
    # BEGIN SOLUTION
    c = np.asarray(curve, np.float64)
    left_ok = np.r_[True, c[1:] < c[:-1]]
    right_ok = np.r_[c[:-1] <= c[1:], True]
    return np.nonzero(left_ok & right_ok & np.isfinite(c))[0]
    # END SOLUTION


def ambiguous_minima(curve, tol):
    """The local minima within tol x (cost range) of the best one."""
    # BEGIN SOLUTION
    c = np.asarray(curve, np.float64)
    finite = c[np.isfinite(c)]
    idx = local_minima(c)
    return idx[c[idx] <= finite.min() + tol * (finite.max() - finite.min())]
    # END SOLUTION


# %%
def ints(a):
    return [int(i) for i in a]


test_curve = (np.arange(16) % 5 - 2.0) ** 2 + 2.0 * (np.arange(16) >= 10)  # valleys 2, 7, 12
lab.check("local_minima finds every valley", ints(local_minima(test_curve)) == [2, 7, 12],
          f"got {ints(local_minima(test_curve))}, want [2, 7, 12]")
lab.check("ambiguous_minima keeps the deep ones (the third is 2 higher, a third of the range)",
          ints(ambiguous_minima(test_curve, 0.25)) == [2, 7],
          f"got {ints(ambiguous_minima(test_curve, 0.25))}, want [2, 7]")
lab.check("infinite costs are no minima",
          ints(local_minima(np.r_[np.inf, np.inf, test_curve[2:]])) == [2, 7, 12],
          f"got {ints(local_minima(np.r_[np.inf, np.inf, test_curve[2:]]))}")

# %% [markdown]
# ## Cost curves at the white box
#
# The curves C(X_BOX, d) of the three lights, with the valleys `ambiguous_minima` finds at
# tol = 0.15.

# %%
TOL = 0.15
curves = {name: c[:, X_BOX] for name, c in dsis.items()}
valleys = {name: ambiguous_minima(c, TOL) for name, c in curves.items()}
d_true = float(gt.disparity[Y, X_BOX])
fig, axes = plt.subplots(1, 3, figsize=(13, 3.4), sharey=True)
for ax, (name, c) in zip(axes, curves.items(), strict=True):
    ax.plot(np.arange(ND), c, "o-", ms=3)
    ax.plot(valleys[name], c[valleys[name]], "rv", label=f"{len(valleys[name])} valley(s)")
    ax.axvline(d_true, color="k", ls=":", label=f"GT {d_true:.1f} px")
    ax.set_xlabel("d (px)")
    ax.set_title(name)
    ax.legend(fontsize=8)
axes[0].set_ylabel("SAD cost (DN)")
fig.suptitle(f"Lab 3: cost curves at x = {X_BOX}, row {Y} (the white box)")
lab.save(fig, "lab03_cost_curves")

for name in curves:
    print(f"{name:18s} valleys at d = {ints(valleys[name])}, cost range "
          f"{np.ptp(curves[name][np.isfinite(curves[name])]):.0f} DN")

# %%
per = ints(valleys["periodic stripes"])
inner = [v for v in ints(local_minima(curves["periodic stripes"])) if 0 < v < ND - 1]
gaps = np.diff(inner)
lab.check("periodic stripes: a valley every stripe period, several of them as deep as the "
          "true one", len(inner) >= 2 and bool(np.all(np.abs(gaps - PERIOD_PX) <= 1.0))
          and len(per) >= 2, f"valleys {inner} (deep: {per}), period {PERIOD_PX:g} px")
# Not every valley is as deep: d takes whole pixels, and each period meets the stripes at
# another sub-pixel phase, so a valley whose best match falls between two d is shallower.
print(f"  every valley: {inner}; within {TOL:g} of the best: {per}")

snb = valleys["single-shot SNB"]
lab.check("single-shot SNB: one valley, at the true disparity",
          len(snb) == 1 and abs(snb[0] - d_true) <= 1.0, f"valleys {ints(snb)}, GT {d_true:.2f}")
flat = np.ptp(curves["projector off"][np.isfinite(curves["projector off"])])
sharp = np.ptp(curves["single-shot SNB"][np.isfinite(curves["single-shot SNB"])])
lab.check("projector off: the curve is nearly flat (nothing to match)", flat < 0.25 * sharp,
          f"cost range {flat:.0f} DN against {sharp:.0f} DN with the SNB pattern")

# %% [markdown]
# ## The whole row
#
# Winner-take-all on each DSI: the share of the row's evaluated pixels within 1 px.

# %%
row_ok = gt.evaluated[Y] & np.isfinite(gt.disparity[Y])
row_correct = {}
for name, c in dsis.items():
    wta = np.argmin(c, axis=0).astype(float)
    wta[~np.isfinite(c.min(axis=0))] = np.nan
    row_correct[name] = float(np.mean(np.abs(wta - gt.disparity[Y])[row_ok] <= 1.0))
    print(f"{name:18s} {row_correct[name]:6.1%} of row {Y} within 1 px")
lab.check("the non-repeating code wins the row",
          row_correct["single-shot SNB"] > max(row_correct["periodic stripes"],
                                               row_correct["projector off"]) + 0.2,
          f"{row_correct}")

# %% [markdown]
# **Question.** Where does ambiguity come from, and what are the two ways out that the
# lectures and the paper offer?
#
# BEGIN SOLUTION
# *Answer.* A window is ambiguous when another window within the search range looks the
# same: on a textureless surface every window looks the same (a flat curve, the minimum is
# decided by noise), and on a repeating texture every window one period away does (equal
# valleys). One way out is to change the cost the decision is made on: add a smoothness term
# and minimise an energy over the whole row or image (the slides' "Stereo as energy
# minimization", lab 4). The other is to change the scene: project a pattern whose windows
# never repeat within the search range (Lim 2009, Sec. II: a non-recurring De Bruijn code
# whose period, 105 camera px here, is longer than the 64-px search range; lab 6).
# END SOLUTION

# %%
lab.done()
