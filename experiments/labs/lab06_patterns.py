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
# # Lab 6: pattern design, De Bruijn sequences and space-time stereo
#
# Structured light "simplifies the correspondence problem" (CSCI 455 and Snavely CS5670,
# *Stereo*, slide "Active stereo with structured light", with Li Zhang's one-shot stereo),
# but only if the projected code does not repeat: if every window on the epipolar line
# carries a unique code, matching is unambiguous (Lim 2009, Sec. I.B: "if every point in the
# epipolar search range is marked with a unique signature, one can easily match pixels").
# This lab follows Lim 2009, Sec. II:
#
# * a *De Bruijn sequence* B(n, k) (Definition 1) holds every length-n word over k symbols
#   exactly once, cyclically;
# * a camera cannot count equal neighbouring stripes (foreshortening changes their width),
#   so the paper removes repeats: a *non-recurring* De Bruijn sequence NB(n, k)
#   (Definition 3, Lemma 1) has no symbol equal to its neighbour and holds every such word
#   once;
# * binary diffractive optics are mirror symmetric, hence the *symmetric* SNB(2, k)
#   (Definition 4, Proposition 2), built for a prime k by "seq += mod(a * b, k)".
#
# Each stripe's symbol is then sent in bits, one bit plane per projected frame, and
# *space-time stereo* (Davis et al. and Zhang et al., the paper's refs [2], [3]) matches
# windows of w_x x w_y pixels by w_t frames. We compare SNB (3 planes), a Gray code (6
# planes) and random planes (7) with the paper's uniqueness analysis and on rendered data
# (Sec. III.A, Table I).

# %%
import itertools

import matplotlib.pyplot as plt
import numpy as np

import scenes
from experiments.evaluation.visualize import colorize_disparity
from experiments.labs.common import Lab, projector_patterns, score
from sim.geometry import Rig
from sim.patterns import codes, pattern_set
from sim.patterns.uniqueness import analyze_uniqueness, window_codewords
from sim.render import render_capture
from stereo import spacetime_match

lab = Lab("lab06_patterns")
SCALE = lab.pick(test=0.25, classroom=1.0)
rig = Rig.default(SCALE)
ND = rig.ndisp
FAMILIES = {"SNB": "snb", "GRAY": "gray", "RAND": "random"}

# %% [markdown]
# ## Exercise 1: recognise De Bruijn sequences
#
# Write `word_counts(seq, n)`: how often each cyclic length-n window occurs (a dict from
# tuples to counts), then `is_de_bruijn(seq, k, n)` (every word over 0..k-1 exactly once) and
# `is_non_recurring_de_bruijn(seq, k, n)` (no symbol equal to its cyclic neighbour, and every
# word without equal neighbours exactly once).

# %%
def word_counts(seq, n):
    """{word (tuple of n symbols): count} over the cyclic windows of ``seq``."""
    # BEGIN SOLUTION
    s = [int(v) for v in seq]
    counts = {}
    for i in range(len(s)):
        word = tuple(s[(i + j) % len(s)] for j in range(n))
        counts[word] = counts.get(word, 0) + 1
    return counts
    # END SOLUTION


def is_de_bruijn(seq, k, n):
    """True if every length-n word over 0..k-1 occurs exactly once, cyclically."""
    # BEGIN SOLUTION
    counts = word_counts(seq, n)
    words = set(itertools.product(range(k), repeat=n))
    return set(counts) == words and all(c == 1 for c in counts.values())
    # END SOLUTION


def is_non_recurring_de_bruijn(seq, k, n):
    """True if no symbol equals its cyclic neighbour and every non-recurring length-n word
    over 0..k-1 occurs exactly once."""
    # BEGIN SOLUTION
    s = np.asarray(seq)
    if np.any(s == np.roll(s, -1)):
        return False
    counts = word_counts(seq, n)
    words = {w for w in itertools.product(range(k), repeat=n)
             if all(a != b for a, b in zip(w[:-1], w[1:], strict=True))}
    return set(counts) == words and all(c == 1 for c in counts.values())
    # END SOLUTION


# %%
swapped = codes.de_bruijn(3, 3).copy()
swapped[[3, 4]] = swapped[[4, 3]]
lab.check("is_de_bruijn accepts B(3, 3) and B(2, 4) and refuses a swapped one",
          is_de_bruijn(codes.de_bruijn(3, 3), 3, 3) and is_de_bruijn(codes.de_bruijn(2, 4), 2, 4)
          and not is_de_bruijn(swapped, 3, 3))
lab.check("B(2, 3) is not non-recurring; NB(2, 4), NB(3, 4) and SNB(2, 7) are",
          not is_non_recurring_de_bruijn(codes.de_bruijn(3, 2), 3, 2)
          and is_non_recurring_de_bruijn(codes.non_recurring_de_bruijn(4, 2), 4, 2)
          and is_non_recurring_de_bruijn(codes.non_recurring_de_bruijn(4, 3), 4, 3)
          and is_non_recurring_de_bruijn(codes.snb(7), 7, 2))
lab.check("NB(n, k) is k (k - 1)^(n - 1) long, B(n, k) k^n (the counts of their words)",
          len(codes.non_recurring_de_bruijn(4, 3)) == 4 * 3 ** 2
          and len(codes.de_bruijn(3, 3)) == 3 ** 3)

# %% [markdown]
# ## Exercise 2: the paper's SNB algorithm
#
# Write `snb_paper(k)` from Proposition 2's pseudo-code: for a = 1 .. k - 1, for
# b = 0 .. k - 1, append (a * b) mod k.

# %%
def snb_paper(k):
    """SNB(2, k) (int array, k (k - 1) symbols) by Lim 2009, Proposition 2."""
    # BEGIN SOLUTION
    return np.array([(a * b) % k for a in range(1, k) for b in range(k)], dtype=np.int64)
    # END SOLUTION


# %%
for k in (3, 5, 7, 11):
    s = snb_paper(k)
    n_sym = len(s)
    mirrored = all(s[(n_sym // 2 + j) % n_sym] == s[(n_sym // 2 - j) % n_sym]
                   for j in range(n_sym))
    lab.check(f"SNB(2, {k}): the project's sequence, non-recurring De Bruijn, mirror symmetric",
              np.array_equal(s, codes.snb(k)) and is_non_recurring_de_bruijn(s, k, 2)
              and mirrored, f"snb_paper({k}) = {list(s)[:12]}...")

# %% [markdown]
# ## The three pattern sets
#
# Stripes of 4 projector px (2.5 camera px). SNB(2, 7) has 42 stripes per period, each symbol
# 0..6 sent in 3 bits (frames); GRAY is a Gray code of the 42 stripes in 6 bits; RAND gives
# every stripe 7 random bits.

# %%
sets = {name: projector_patterns(rig, fam, seed=0) for name, fam in FAMILIES.items()}
fig, axes = plt.subplots(3, 1, figsize=(10, 4.5))
for ax, (name, ps) in zip(axes, sets.items(), strict=True):
    ax.imshow(ps.images[:, 0, :160], cmap="gray", aspect="auto", interpolation="nearest")
    ax.set_ylabel(f"{name}\nframe", fontsize=8)
    ax.set_yticks(range(ps.n_frames))
axes[-1].set_xlabel("projector column (px), first 160")
fig.suptitle("Lab 6: one row of each bit plane (white = lit)")
lab.save(fig, "lab06_patterns")

# %% [markdown]
# ## Exercise 3: count repeated windows
#
# The uniqueness analysis of the paper's Sec. II.A: take the code of every window position
# along a row (here `window_codewords`: 5 projector px by w_t frames), and count the
# positions x whose code also occurs at some x + s, s = 1 .. R (within the search range).
# Write `count_repeats(codewords, search_range)`.

# %%
def count_repeats(codewords, search_range):
    """Number of positions x (rows of ``codewords``) whose code equals that of some x + s,
    1 <= s <= search_range."""
    # BEGIN SOLUTION
    c = np.asarray(codewords)
    repeat = np.zeros(len(c), dtype=bool)
    for s in range(1, min(search_range, len(c) - 1) + 1):
        repeat[:-s] |= np.all(c[:-s] == c[s:], axis=1)
    return int(repeat.sum())
    # END SOLUTION


# %%
RANGE = 64  # projector px, the paper's search range at full size
full = {name: pattern_set(fam, seed=0) for name, fam in FAMILIES.items()}  # 1024 px wide
for name, ps in full.items():
    cw = window_codewords(ps, window_x=5, w_t=3, start_frame=0, unit="px")
    rep = analyze_uniqueness(ps, window_x=5, w_t=3, search_range=RANGE, unit="px")
    lab.check(f"count_repeats agrees with sim.patterns.uniqueness for {name} (5 px x 3 frames)",
              count_repeats(cw, RANGE) == rep.repeating_per_phase[0],
              f"yours {count_repeats(cw, RANGE)}, "
              f"sim.patterns.uniqueness {rep.repeating_per_phase[0]}")

repeats = {name: [analyze_uniqueness(ps, window_x=5, w_t=wt, search_range=RANGE,
                                     unit="px").n_repeating for wt in range(1, 8)]
           for name, ps in full.items()}
for name, r in repeats.items():
    print(f"{name:5s} repeating windows (worst start frame) for w_t = 1..7: {r}")
fig, ax = plt.subplots(figsize=(8, 3.6))
for i, (name, r) in enumerate(repeats.items()):
    ax.bar(np.arange(1, 8) + 0.27 * (i - 1), r, 0.27, label=name)
ax.set_xlabel("temporal window w_t (frames)")
ax.set_ylabel("windows repeated within 64 px")
ax.set_title("Lab 6: uniqueness of 5 px x w_t windows (0 = every window unique)")
ax.legend()
lab.save(fig, "lab06_uniqueness")
lab.check("SNB's windows are unique from w_t = 3, GRAY's only from w_t = 6, RAND's repeat "
          "at w_t = 3", repeats["SNB"][2] == 0 and repeats["GRAY"][2] > 0
          and repeats["GRAY"][5] == 0 and repeats["RAND"][2] > 0, f"{repeats}")

# %% [markdown]
# ## Space-time stereo on the rendered table
#
# Seven frames of each set on the `table` scene, matched with the paper's space-time SAD
# (5 x 3 x w_t, L/R check, sub-pixel) over the first w_t frames.

# %%
scene = scenes.load_scene("table")
correct, maps3 = {}, {}
for name, ps in sets.items():
    cap = render_capture(scene, rig, ps, n_frames=7, seed=0)
    gt = cap.gt_left[0]
    correct[name] = []
    for wt in range(1, 8):
        d = spacetime_match(cap.left[:wt], cap.right[:wt], ND, window=(5, 3, wt))
        correct[name].append(score(d, gt, rig)["correct"])
        if wt == 3:
            maps3[name] = d
    print(f"{name:5s} correct for w_t = 1..7: {[f'{c:.1%}' for c in correct[name]]}")

fig, axes = plt.subplots(1, 4, figsize=(15, 3.2))
axes[0].imshow(colorize_disparity(gt.disparity, vmin=0, vmax=ND))
axes[0].set_title("ground truth")
for ax, name in zip(axes[1:], sets, strict=True):
    ax.imshow(colorize_disparity(maps3[name], vmin=0, vmax=ND))
    ax.set_title(f"{name}, w_t = 3: {correct[name][2]:.0%} correct")
for ax in axes:
    ax.set_axis_off()
fig.suptitle("Lab 6: space-time stereo at w_t = 3 (paper Fig. 9 b-d)")
lab.save(fig, "lab06_spacetime_maps")

fig, ax = plt.subplots(figsize=(8, 3.6))
for name, c in correct.items():
    ax.plot(range(1, 8), [100 * v for v in c], "o-", label=name)
ax.set_xlabel("temporal window w_t (frames)")
ax.set_ylabel("correct (% of evaluated pixels)")
ax.grid(alpha=0.3)
ax.legend()
ax.set_title("Lab 6: space-time SAD 5x3xw_t on the static table")
lab.save(fig, "lab06_spacetime_sweep")

# %%
snb3, rand3, gray3 = correct["SNB"][2], correct["RAND"][2], correct["GRAY"][2]
lab.check("at w_t = 3 SNB beats RAND, and GRAY fails (under 50 % correct)",
          snb3 > rand3 and gray3 < 0.5 and snb3 > gray3 + 0.3,
          f"SNB {snb3:.1%}, RAND {rand3:.1%}, GRAY {gray3:.1%}")
lab.check("GRAY is clean at w_t = 6 (at least 90 % of SNB at w_t = 3)",
          correct["GRAY"][5] >= 0.9 * snb3, f"GRAY at 6: {correct['GRAY'][5]:.1%}")
lab.check("SNB needs no more than its 3 frames", snb3 >= max(correct["SNB"]) - 0.01,
          f"SNB {correct['SNB']}")

# %% [markdown]
# **Question.** Why is GRAY worse than RAND at w_t = 3 although both repeat, and why is SNB
# unique with 3 frames?
#
# BEGIN SOLUTION
# *Answer.* A Gray code spends its bits on position: with 3 of its 6 planes (the coarsest
# first) only 8 codes exist, each a wide band of equal stripes, so a 5-px window sees the same
# code at many shifts within the range (839 repeating windows). Random bits repeat only by
# chance (346). SNB also sends 3 bits, but its symbols are ordered so that each pair of
# neighbouring stripes, which a 5-px window (two stripes of 2.5 px) always sees, occurs once
# per 42-stripe period: the window's code is a non-recurring De Bruijn word, unique over the
# period of 105 camera px, longer than the search range. That is the paper's point: two
# stripes are enough for a unique signature (Sec. III), so w_x = 2 stripes and w_t = 3.
# END SOLUTION

# %%
lab.done()
