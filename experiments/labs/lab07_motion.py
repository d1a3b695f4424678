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
# # Lab 7: motion, space-time windows and moving objects
#
# Space-time stereo matches windows over w_t frames, so it assumes that the scene holds
# still for w_t frames. The lectures list "large motions" among the causes of errors (CSCI
# 455 and Snavely CS5670, *Stereo*, slide "What will cause errors?"), and Lim 2009 makes it
# the argument for short windows: "active methods that use multiple video frames may have
# motion artifacts" (Sec. I.B), the penalty p_t^w_t of a longer temporal window (Sec. II.D),
# and Fig. 9 f-h with Table I's dynamic columns, where "the motion artifact grows as the
# temporal window gets larger".
#
# As in the paper's stop-motion experiment, a box on the table slides (2 cm and 2 degrees per
# frame here) while the SNB planes are projected one per frame. Every frame f is matched over
# its trailing window, frames f - w_t + 1 .. f (`stereo.spacetime_sequence`), and scored
# against its own ground truth, separately where the scene moves within the window and where
# it does not.

# %%
import matplotlib.pyplot as plt
import numpy as np

import scenes
from experiments.evaluation.visualize import colorize_disparity, colorize_error
from experiments.labs.common import Lab, projector_patterns
from sim.geometry import Rig
from sim.render import render_capture
from stereo import spacetime_sequence

lab = Lab("lab07_motion")
SCALE = lab.pick(test=0.25, classroom=1.0)
FRAMES = lab.pick(test=9, classroom=13)
MAX_WT = lab.pick(test=5, classroom=7)
rig = Rig.default(SCALE)
ND = rig.ndisp

spec = scenes.builtin_spec("table-moving")
spec["frames"] = FRAMES
for obj in spec["objects"]:
    if obj["name"] == "box-white":
        obj["motion"] = {"translate_per_frame": [0.02, 0.0, 0.0],
                         "rotate_per_frame_deg": [0.0, 2.0, 0.0]}
scene = scenes.scene_from_spec(spec, source="table with a box sliding 2 cm per frame")
capture = render_capture(scene, rig, projector_patterns(rig, "snb"), n_frames=FRAMES, seed=0)
gts = capture.gt_left  # one ground truth per frame
box_id = [o.name for o in scene.objects].index("box-white")
SCORED = range(MAX_WT - 1, FRAMES)  # frames whose longest window fits in the sequence
print(f"{FRAMES} frames, scored {SCORED.start}..{SCORED.stop - 1}, w_t = 1..{MAX_WT}")

# %%
fig, axes = plt.subplots(1, 3, figsize=(13, 3.3))
for ax, f in zip(axes, (0, FRAMES // 2, FRAMES - 1), strict=True):
    ax.imshow(capture.left[f], cmap="gray", vmin=0, vmax=255)
    ax.set_title(f"frame {f} (SNB plane {f % 3})")
    ax.set_axis_off()
fig.suptitle("Lab 7: the moving box, one pattern per frame")
lab.save(fig, "lab07_frames")

# %% [markdown]
# ## Exercise 1: where the window sees motion
#
# Write `moving_region(gts, f, span)`: the evaluated pixels of frame f (`gts[f].evaluated`)
# whose ground-truth disparity (`gts[g].disparity`, inf where no surface) differs by more
# than 0.5 px from frame f's in any frame g of the `span` frames ending at f, or where a
# surface appears or disappears (finite in one frame, not in the other).

# %%
def moving_region(gts, f, span):
    """Bool (H, W): evaluated pixels of frame f that change within frames f - span + 1 .. f."""
    # BEGIN SOLUTION
    ref = gts[f].disparity
    changed = np.zeros(ref.shape, dtype=bool)
    for g in range(max(0, f - span + 1), f):
        other = gts[g].disparity
        both = np.isfinite(ref) & np.isfinite(other)
        changed |= np.isfinite(ref) != np.isfinite(other)
        changed[both] |= np.abs(ref[both] - other[both]) > 0.5
    return changed & gts[f].evaluated
    # END SOLUTION


# %%
moving = {f: moving_region(gts, f, MAX_WT) for f in SCORED}
box_seen = {f: np.any([gts[g].object_id == box_id for g in range(f - MAX_WT + 1, f + 1)],
                      axis=0) for f in SCORED}
lab.check("only the box moves: the moving region lies where the box is in one of the frames",
          all(np.all(~moving[f] | box_seen[f]) for f in SCORED))
lab.check("a window of one frame sees no motion; the longest one does",
          not moving_region(gts, SCORED.start, 1).any()
          and all(moving[f].sum() > 0 for f in SCORED))
share = np.mean([moving[f].sum() / gts[f].evaluated.sum() for f in SCORED])
print(f"the moving region is {share:.1%} of the evaluated pixels")

# %%
static = {f: gts[f].evaluated & ~moving[f] for f in SCORED}
correct = {"moving": [], "static": []}
sequences = {}
for wt in range(1, MAX_WT + 1):
    maps = spacetime_sequence(capture.left, capture.right, ND, window=(5, 3, wt))
    sequences[wt] = maps
    for region, masks in (("moving", moving), ("static", static)):
        ok = [np.abs(maps[f] - gts[f].disparity)[masks[f]] <= 1.0 for f in SCORED]
        correct[region].append(float(np.concatenate(ok).mean()))
    print(f"w_t = {wt}: correct in the moving region {correct['moving'][-1]:6.1%}, elsewhere "
          f"{correct['static'][-1]:6.1%}")

# %%
F = SCORED.stop - 1
show = [1, 3, MAX_WT]
fig, axes = plt.subplots(2, len(show) + 1, figsize=(4 * (len(show) + 1), 5.8))
axes[0, 0].imshow(colorize_disparity(gts[F].disparity, vmin=0, vmax=ND))
axes[0, 0].set_title(f"ground truth, frame {F}")
axes[1, 0].imshow(moving[F], cmap="gray")
axes[1, 0].set_title(f"moving within {MAX_WT} frames")
for j, wt in enumerate(show, start=1):
    axes[0, j].imshow(colorize_disparity(sequences[wt][F], vmin=0, vmax=ND))
    axes[0, j].set_title(f"w_t = {wt}")
    axes[1, j].imshow(colorize_error(sequences[wt][F], gts[F].disparity, limit=2.0))
    axes[1, j].set_title(f"w_t = {wt}: error -2..+2 px")
for ax in axes.flat:
    ax.set_axis_off()
fig.suptitle(f"Lab 7: frame {F} matched over its last w_t frames (space-time SAD 5x3xw_t)")
lab.save(fig, "lab07_maps")

fig, ax = plt.subplots(figsize=(8, 3.6))
wts = range(1, MAX_WT + 1)
ax.plot(wts, [100 * c for c in correct["moving"]], "o-", label="moving region")
ax.plot(wts, [100 * c for c in correct["static"]], "s-", label="elsewhere")
ax.set_xlabel("temporal window w_t (frames)")
ax.set_ylabel("correct (% of the region's pixels)")
ax.grid(alpha=0.3)
ax.legend()
ax.set_title(f"Lab 7: SNB, frames {SCORED.start}..{SCORED.stop - 1} pooled")
lab.save(fig, "lab07_moving_vs_static")

# %%
mv, st = correct["moving"], correct["static"]
lab.check("where nothing moves, windows longer than SNB's 3 frames change nothing",
          abs(st[-1] - st[2]) < 0.01, f"elsewhere: w_t = 3 {st[2]:.1%}, w_t = {MAX_WT} "
          f"{st[-1]:.1%}")
lab.check("where the box moves, every frame beyond 3 costs correct pixels",
          all(b < a + 0.01 for a, b in zip(mv[2:], mv[3:], strict=False))
          and mv[-1] < mv[2] - 0.05, f"moving region, w_t = 1..{MAX_WT}: {mv}")
lab.check("the best window for the moving region is at most 3 frames",
          int(np.argmax(mv)) + 1 <= 3, f"moving region: {mv}")

# %% [markdown]
# **Question.** The static part of the image needs w_t >= 3, the moving part prefers short
# windows. What does that say about the pattern a moving scene needs?
#
# BEGIN SOLUTION
# *Answer.* A window is right only if the scene holds still for its w_t frames, so the
# artefact grows with w_t (Fig. 9 f-h); but a window shorter than the pattern's code is
# ambiguous (w_t = 1, 2 fail everywhere, lab 6). The best pattern is the one whose windows
# become unique with the fewest frames: SNB's 3 planes against GRAY's 6, which is the
# penalty argument of Sec. II.D, p_s^w_x p_t^w_t with the smallest w_t. At the limit a
# single-shot pattern (w_t = 1, Fig. 6c) has no motion artefact at all but puts the code in
# space (a taller window, sensitive to the projector position, Sec. III).
# END SOLUTION

# %%
lab.done()
