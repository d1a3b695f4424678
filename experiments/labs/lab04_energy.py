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
# # Lab 4: energy minimisation, winner-take-all, scanline DP and SGM
#
# Winner-take-all takes each pixel's cheapest disparity on its own. The lectures' better
# objective (CSCI 455 and Snavely CS5670, *Stereo*, slides "Stereo as energy minimization"
# and "Smoothness cost") adds a smoothness term over neighbouring pixels:
#
# E(d) = sum over x of C(x, d_x)  +  sum over neighbours p, q of V(d_p - d_q)
#
# with V the *Potts model* (lam when d_p != d_q, else 0) or the *L1 distance*
# (lam |d_p - d_q|, here truncated). Along one scanline this is solved exactly by dynamic
# programming ("Dynamic programming": D(x, i) = C(x, i) + min_j (D(x - 1, j) + V(i - j)),
# Szeliski CSE 576, slides 39-41), but each row is solved alone, and the rows disagree:
# "note horizontal streaks" (Szeliski slide 42, after Intille and Bobick). In 2-D the problem
# is NP-hard (CSCI 455: "Stereo as a minimization problem"); semi-global matching (SGM,
# Hirschmuller) sums such 1-D minimisations along several directions, which removes most of
# the streaks.
#
# The scene is the table with a faint texture (contrast 0.3), so that winner-take-all has
# little to go on.

# %%
import itertools

import matplotlib.pyplot as plt
import numpy as np

from experiments.evaluation.visualize import colorize_disparity, colorize_error
from experiments.labs.common import Lab, score, textured_scene
from sim.geometry import Rig
from sim.render import render_capture
from sim.sensor import SensorModel
from stereo import block_match, scanline_dp, sgm
from stereo.cost_catalog import default_penalties

lab = Lab("lab04_energy")
SCALE = lab.pick(test=0.25, classroom=1.0)
rig = Rig.default(SCALE)
ND = rig.ndisp
W = 5
R = W // 2
LAM = default_penalties("sad", W, W, 1)[1]  # the engine's default Potts weight, DN
scene = textured_scene("table", cells=40 * SCALE, contrast=0.3)
capture = render_capture(scene, rig, None, sensor=SensorModel(ambient=150), seed=0)
left, right = capture.left[0], capture.right[0]  # uint8: the SAD costs are exact integers
gt = capture.gt_left[0]
print(f"Potts weight lam = {LAM:g} DN (SAD of a 5 x 5 window)")

# %% [markdown]
# ## Exercise 1: one scanline by dynamic programming (Potts)
#
# `row_costs` gives the SAD costs C[x, d] of the windows of one row (the columns whose window
# fits in the image; infinite where d is not possible). Write `potts_dp(cost, lam)`: the
# labels d_0 .. d_{n-1} that minimise sum C[x, d_x] + lam * (number of x with
# d_x != d_{x-1}). Keep D(x, i) and, for the backtracking, the j that gave each minimum.
# Treat infinite costs as very large numbers. On ties, prefer staying at the same d, and
# among equal jumps the smallest d (what the engine does).

# %%
def row_costs(left, right, y, ndisp, w):
    """SAD costs (float64 (W - 2r, ndisp), inf = not possible) of row y's windows."""
    r = w // 2
    a = np.asarray(left[y - r:y + r + 1], np.float64)
    b = np.asarray(right[y - r:y + r + 1], np.float64)
    width = a.shape[1]
    cost = np.full((width, ndisp), np.inf)
    for d in range(ndisp):
        diff = np.abs(a[:, d:] - b[:, :width - d]).sum(axis=0)
        cost[d + r:width - r, d] = np.convolve(diff, np.ones(w), mode="valid")
    return cost[r:width - r]


def energy(cost, labels, lam):
    """E = sum of the data costs + lam per label change along the row."""
    c = np.where(np.isfinite(cost), cost, 1e15)
    labels = np.asarray(labels)
    return float(c[np.arange(len(labels)), labels].sum() + lam * np.count_nonzero(
        np.diff(labels)))


def potts_dp(cost, lam):
    """Labels (int (n,)) minimising the Potts energy of one row's costs (n, ndisp)."""
    # BEGIN SOLUTION
    c = np.where(np.isfinite(cost), cost, 1e15)
    n, nd = c.shape
    acc = c[0].copy()
    back = np.zeros((n, nd), dtype=np.int64)
    for x in range(1, n):
        best = int(np.argmin(acc))
        jump = acc[best] + lam
        stay = acc <= jump
        back[x] = np.where(stay, np.arange(nd), best)
        acc = c[x] + np.where(stay, acc, jump)
    labels = np.empty(n, dtype=np.int64)
    labels[-1] = int(np.argmin(acc))
    for x in range(n - 1, 0, -1):
        labels[x - 1] = back[x, labels[x]]
    return labels
    # END SOLUTION


# %%
# the check: every labelling of small random problems, tried one by one
rng = np.random.default_rng(4)
gaps = []
for _ in range(20):
    tiny = rng.integers(0, 20, size=(6, 3)).astype(float)
    brute = min(energy(tiny, labels, 7.0) for labels in itertools.product(range(3), repeat=6))
    gaps.append(energy(tiny, potts_dp(tiny, 7.0), 7.0) - brute)
lab.check("potts_dp finds the lowest energy of every small problem (brute force)",
          max(gaps) < 1e-9, f"largest excess energy {max(gaps):g}")

ROWS = range(R, left.shape[0] - R)
engine = scanline_dp(left, right, ND, window=(W, W), smoothness="potts", lam=LAM,
                     lr_check=False, subpixel=False)
wta = block_match(left, right, ND, window=(W, W), lr_check=False, subpixel=False)
agree, total, e_dp, e_wta = 0, 0, [], []
for y in ROWS:
    cost = row_costs(left, right, y, ND, W)
    mine = potts_dp(cost, LAM)
    ref = engine[y, R:left.shape[1] - R]
    ok = np.isfinite(ref)
    agree += int(np.sum(mine[ok] == ref[ok]))
    total += int(ok.sum())
    e_dp.append(energy(cost, mine, LAM))
    e_wta.append(energy(cost, wta[y, R:left.shape[1] - R].astype(int), LAM))
lab.check("potts_dp gives the engine's scanline DP on every row", agree > 0.995 * total,
          f"{agree} of {total} pixels agree")
lab.check("the DP's energy is never above winner-take-all's",
          all(a <= b + 1e-6 for a, b in zip(e_dp, e_wta, strict=True)))

fig, ax = plt.subplots(figsize=(8, 3.4))
ax.plot(list(ROWS), e_wta, label="winner-take-all")
ax.plot(list(ROWS), e_dp, label="scanline DP (Potts)")
ax.set_xlabel("row y")
ax.set_ylabel("energy of the row (DN)")
ax.set_title(f"Lab 4: Potts energy per row, lam = {LAM:g}")
ax.legend()
lab.save(fig, "lab04_energy")

# %% [markdown]
# ## Four optimisers on the whole image
#
# All with the L/R check and the sub-pixel fit: winner-take-all (block matching), scanline DP
# with the Potts and the truncated L1 smoothness, and SGM with 8 paths.

# %%
methods = {
    "winner-take-all": lambda: block_match(left, right, ND, window=(W, W)),
    "DP Potts": lambda: scanline_dp(left, right, ND, window=(W, W), smoothness="potts"),
    "DP L1": lambda: scanline_dp(left, right, ND, window=(W, W), smoothness="l1"),
    "SGM 8 paths": lambda: sgm(left, right, ND, window=(W, W), paths=8),
}
maps, scores = {}, {}
for name, run in methods.items():
    maps[name] = run()
    scores[name] = score(maps[name], gt, rig)


def jump_rate(d, axis):
    """Share of neighbour pairs along ``axis`` (0 vertical, 1 horizontal) whose disparities
    differ by more than 1 px, among pairs with both estimated."""
    diff = np.abs(np.diff(d, axis=axis))
    ok = np.isfinite(diff)
    return float(np.mean(diff[ok] > 1.0))


streak = {}
for name, d in maps.items():
    streak[name] = jump_rate(d, 0) / max(jump_rate(d, 1), 1e-4)
    print(f"{name:16s} correct {scores[name]['correct']:6.1%}  coverage "
          f"{scores[name]['coverage']:6.1%}  vertical / horizontal jumps {streak[name]:7.1f}")

# %%
fig, axes = plt.subplots(2, 4, figsize=(15, 5.6))
for j, (name, d) in enumerate(maps.items()):
    axes[0, j].imshow(colorize_disparity(d, vmin=0, vmax=ND))
    axes[0, j].set_title(f"{name}: {scores[name]['correct']:.0%} correct", fontsize=9)
    axes[1, j].imshow(colorize_error(d, gt.disparity, limit=2.0))
    axes[1, j].set_title("error -2..+2 px (black: hole)", fontsize=9)
for ax in axes.flat:
    ax.set_axis_off()
fig.suptitle("Lab 4: winner-take-all, scanline DP and SGM (SAD 5x5, L/R check)")
lab.save(fig, "lab04_maps")

# %%
best_global = max(scores[n]["correct"] for n in ("DP Potts", "DP L1", "SGM 8 paths"))
lab.check("a smoothness term helps where the texture is faint",
          best_global > scores["winner-take-all"]["correct"] + 0.2,
          f"winner-take-all {scores['winner-take-all']['correct']:.1%}, best with smoothness "
          f"{best_global:.1%}")
lab.check("scanline DP streaks: its disparities jump far more often between rows than along "
          "them, SGM's do not",
          min(streak["DP Potts"], streak["DP L1"]) > 5 * streak["SGM 8 paths"],
          f"vertical / horizontal jump ratios: {streak}")

# %% [markdown]
# **Question.** Why does scanline DP streak, and why does SGM not?
#
# BEGIN SOLUTION
# *Answer.* The DP minimises each row's energy exactly but alone: nothing ties row y to row
# y + 1 (Szeliski slide 43: d(x, y-1) and d(x-1, y) may depend on different values of
# d(x-1, y-1), so the trick does not extend to 2-D). Where the data is weak, one wrong jump
# is cheap, and a row that takes it keeps the wrong disparity along the row (the smoothness
# term pays only at the jumps), so the error is a horizontal streak that its neighbours above
# and below do not share. SGM adds the 1-D minimisations of 8 directions, vertical and
# diagonal ones included, so a pixel's cost includes the smoothness towards its neighbours
# above and below and a lone wrong row is outvoted.
# END SOLUTION

# %%
lab.done()
