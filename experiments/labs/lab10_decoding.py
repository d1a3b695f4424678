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
# # Lab 10: structured-light decoding
#
# Stereo matches the two cameras' images. A structured-light scanner instead *decodes* the
# projected code: every camera pixel reads, frame by frame, which projector column lit it,
# and a camera ray meets the plane of that column in one point (the projector is a camera
# run backwards; CSCI 455 and Snavely CS5670, *Stereo*, slide "Active stereo with
# structured light"). Lim 2009 (Sec. I.B) puts the two side by side: a code that gives every point a
# unique signature makes matching easy, and the price is paid in frames.
#
# This lab decodes a Gray code with its inverse planes (OpenCV's ``GrayCodePattern``
# rules), triangulates the columns into depth, and compares, on the same rendered table,
# how many frames each method needs for how much accuracy: the Gray code, phase shifting
# and space-time stereo with the paper's 3-frame SNB code. The renderer knows the exact
# projector column of every pixel (``gt.proj_col``), so every step is checked against the
# truth, not against another decoder.

# %%
import matplotlib.pyplot as plt
import numpy as np

import scenes
from experiments.evaluation.visualize import colorize_disparity
from experiments.harness.decode import camera_rays, decode_source
from experiments.labs.common import Lab, projector_patterns, score
from sim.geometry import Rig
from sim.render import render_capture
from stereo import spacetime_match
from stereo.decoding import depth_from_columns, gray_bits, gray_lookup

lab = Lab("lab10_decoding")
SCALE = lab.pick(test=0.25, classroom=1.0)
rig = Rig.default(SCALE)
scene = scenes.load_scene("table")
gray = projector_patterns(rig, "gray-complementary")
layout = gray.params["decode"]
print(f"{gray.n_frames} frames: Gray planes at {layout['columns']['planes']}, their inverses "
      f"at {layout['columns']['inverses']}, black {layout['black']}, white {layout['white']}; "
      f"{layout['columns']['n_stripes']} stripes of {layout['columns']['stripe_px']} "
      "projector px")

# %% [markdown]
# ## Exercise 1: Gray code to stripe
#
# A binary-reflected Gray code changes one bit between neighbouring stripes, so a pixel on a
# stripe edge is at most one stripe off. Its bits g_0 (most significant) .. g_{n-1} give the
# binary number b by b_0 = g_0 and b_i = b_{i-1} XOR g_i. Write `gray_to_stripe(bits)`:
# ``bits`` is an integer array (n_bits, ...) of 0 and 1, most significant plane first; return
# the stripe index of every element.

# %%
def gray_to_stripe(bits):
    """int64 array (...): the stripe index of Gray-code bit planes ``bits`` (n_bits, ...),
    most significant first."""
    # BEGIN SOLUTION
    bits = np.asarray(bits, np.int64)
    binary = bits[0].copy()
    stripe = binary.copy()
    for plane in bits[1:]:
        binary ^= plane
        stripe = 2 * stripe + binary
    return stripe
    # END SOLUTION


# %%
for n in (8, 42, 64):
    lab.check(f"gray_to_stripe decodes every stripe of a {n}-stripe Gray code",
              np.array_equal(gray_to_stripe(gray_bits(n)), np.arange(n)),
              f"gray_to_stripe(gray_bits({n}))[:8] = {gray_to_stripe(gray_bits(n))[:8]}")
words = np.arange(64)
lab.check("it agrees with the decoder's table on every 6-bit word of a 42-stripe code",
          np.array_equal(np.where(gray_lookup(42) >= 0, gray_to_stripe(
              (words[None, :] >> np.arange(5, -1, -1)[:, None]) & 1), -1), gray_lookup(42)))

# %% [markdown]
# ## The frames
#
# Each Gray plane is followed by its inverse, so a bit is simply "plane brighter than its
# inverse", whatever the albedo; the all-black and all-white frames at the end tell lit
# pixels from shadows.

# %%
cap = render_capture(scene, rig, gray, seed=0)
frames = cap.left.astype(np.int64)  # the sensor's digital numbers (DN), 0 .. 255
gt = cap.gt_left[0]
shown = [layout["columns"]["planes"][-1], layout["columns"]["inverses"][-1], layout["black"],
         layout["white"]]
fig, axes = plt.subplots(1, 4, figsize=(14, 3))
for ax, f, title in zip(axes, shown, ("finest plane", "its inverse", "black", "white"),
                        strict=True):
    ax.imshow(frames[f], cmap="gray", vmin=0, vmax=cap.sensor.max_dn)
    ax.set_title(f"frame {f}: {title}")
    ax.set_axis_off()
fig.suptitle("Lab 10: a Gray code with inverse planes on the table (left camera)")
lab.save(fig, "lab10_frames")

# %% [markdown]
# ## Exercise 2: decode the columns
#
# Write `decode_columns(frames, layout, white_threshold, black_threshold)` with OpenCV's
# rules (frames and thresholds in DN): a bit is ``plane > inverse``; it is undecided where
# ``|plane - inverse|`` is below the white threshold; a pixel is in shadow where
# ``white - black`` is at most the black threshold. A pixel with every bit decided, not in
# shadow and a stripe below ``n_stripes`` gets the centre column of its stripe,
# ``(stripe + 0.5) * stripe_px - 0.5`` (projector pixel j covers columns [j - 0.5, j + 0.5));
# the others NaN.

# %%
def decode_columns(frames, layout, white_threshold=5, black_threshold=10):
    """float (H, W) projector column of each pixel of ``frames`` (T, H, W, DN), NaN where
    undecoded (thresholds in DN: OpenCV's white threshold, and a black one for this
    sensor's shadows, as ``activestereo decode`` uses)."""
    # BEGIN SOLUTION
    code = layout["columns"]
    planes, inverses = frames[code["planes"]], frames[code["inverses"]]
    decided = np.all(np.abs(planes - inverses) >= white_threshold, axis=0)
    lit = frames[layout["white"]] - frames[layout["black"]] > black_threshold
    stripe = gray_to_stripe((planes > inverses).astype(np.int64))
    ok = decided & lit & (stripe < code["n_stripes"])
    return np.where(ok, (stripe + 0.5) * code["stripe_px"] - 0.5, np.nan)
    # END SOLUTION


# %%
column = decode_columns(frames, layout)
ours = decode_source(cap).column[0]
same = (np.isnan(column) & np.isnan(ours)) | (column == ours)
lab.check("decode_columns gives the project's decoder's columns (stereo.decoding) at every "
          "pixel", same.all(), f"the same on {same.mean():.2%}")

stripe_px = layout["columns"]["stripe_px"]
evaluated = gt.evaluated & np.isfinite(gt.proj_col)  # lit, unoccluded, with a true column
true_stripe = np.floor((gt.proj_col + 0.5) / stripe_px)
exact = np.isfinite(column) & (np.floor((column + 0.5) / stripe_px) == true_stripe)
share = exact[evaluated].mean()
lab.check("at least 90 % of the lit, unoccluded pixels read their stripe exactly",
          share >= 0.90, f"{share:.1%} exact")
err = column - gt.proj_col
fig, axes = plt.subplots(1, 3, figsize=(14, 3.4))
axes[0].imshow(gt.proj_col, cmap="viridis")
axes[0].set_title("true projector column (renderer)")
axes[1].imshow(column, cmap="viridis")
axes[1].set_title("decoded column")
im = axes[2].imshow(err, cmap="coolwarm", vmin=-stripe_px, vmax=stripe_px)
axes[2].set_title(f"decoded - true (projector px): {share:.0%} exact stripes")
fig.colorbar(im, ax=axes[2], fraction=0.04)
for ax in axes:
    ax.set_axis_off()
lab.save(fig, "lab10_columns")

# %% [markdown]
# ## Exercise 3: triangulate
#
# Camera pixel rays r (camera frame, z = 1) and the projector pose (X_p = R X_c + t) are
# known from calibration; the projector column u is the plane x_p / z_p = (u - c_x) / f of
# the projector. Write `depth_from_column(u, rays, R, t, f, cx)`: the camera z of the point
# z r whose projector coordinates satisfy that equation (NaN where u is NaN).

# %%
def depth_from_column(u, rays, R, t, f, cx):
    """float (H, W) camera-z depth (m) where each ray meets the plane of its column ``u``."""
    # BEGIN SOLUTION
    a = (np.asarray(u, np.float64) - cx) / f
    m0 = rays @ R[0]  # x_p = z m0 + t0, z_p = z m2 + t2: solve x_p = a z_p for z
    m2 = rays @ R[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return (a * t[2] - t[0]) / (m0 - a * m2)
    # END SOLUTION


# %%
rays = camera_rays(rig.left)
rot, trans = rig.projector_pose()
proj = rig.projector
args = (rays, rot, trans, proj.focal, (proj.width - 1) / 2)
depth = depth_from_column(column, *args)
want = depth_from_columns(column, *args)
lab.check("depth_from_column agrees with stereo.decoding.depth_from_columns to 1e-5",
          np.allclose(depth[np.isfinite(want)], want[np.isfinite(want)], rtol=1e-5),
          "compare your formula with x_p = a z_p")
exact_depth = depth_from_column(gt.proj_col, *args)
lit = np.isfinite(gt.proj_col) & np.isfinite(gt.depth)
worst = float(np.max(np.abs(exact_depth[lit] - gt.depth[lit])))
lab.check("the true columns triangulate to the true depth (within 0.1 mm): the correspondence "
          "is all a scanner needs", worst < 1e-4, f"largest error {worst:.2e} m")

# %% [markdown]
# ## Frames against accuracy
#
# The same table, four ways: the Gray code just decoded, a 4-step phase shift (sinusoids
# with a Gray-coded period; the phase gives the column inside the period), and space-time
# stereo (SAD 5 x 3 x 3, L/R check, sub-pixel) on the paper's SNB code and on the Gray code's
# first 3 planes. The decoders' depth is turned into disparity, so all are scored alike:
# correct = within 1 px of the true disparity.

# %%
phase = projector_patterns(rig, "phase-shift")
cap_phase = render_capture(scene, rig, phase, seed=0)
decoded_phase = decode_source(cap_phase)
decoded_gray = decode_source(cap)
snb = projector_patterns(rig, "snb")
cap_snb = render_capture(scene, rig, snb, seed=0)
plain_gray = projector_patterns(rig, "gray")
cap_plain = render_capture(scene, rig, plain_gray, seed=0)
methods = {
    f"Gray + inverses, decoded ({gray.n_frames} frames)":
        (gray.n_frames, decoded_gray.disparity_projector, decoded_gray.column[0]),
    f"phase shift, decoded ({phase.n_frames} frames)":
        (phase.n_frames, decoded_phase.disparity_projector, decoded_phase.column[0]),
    "SNB, space-time stereo (3 frames)":
        (3, spacetime_match(cap_snb.left[:3], cap_snb.right[:3], rig.ndisp, window=(5, 3, 3)),
         None),
    "Gray's first 3 planes, space-time stereo (3 frames)":
        (3, spacetime_match(cap_plain.left[:3], cap_plain.right[:3], rig.ndisp,
                            window=(5, 3, 3)), None),
}
rows = {}
for name, (n_frames, disparity, col) in methods.items():
    s = score(disparity, gt, rig)
    median = None
    if col is not None:  # undecoded pixels left out; a wrong period or stripe is far off
        median = float(np.median(np.abs(col - gt.proj_col)[evaluated & np.isfinite(col)]))
    rows[name] = {"frames": n_frames, "correct": s["correct"], "median_column": median,
                  "disparity": disparity}
    print(f"{name:52s} correct {s['correct']:6.1%}"
          + (f", column error median {median:.2f} projector px" if median is not None
             else ""))

fig, axes = plt.subplots(1, 5, figsize=(18, 3.3), gridspec_kw={"width_ratios": [1.4, 1, 1, 1, 1]})
names = list(rows)
axes[0].barh(range(len(names)), [100 * rows[n]["correct"] for n in names])
axes[0].set_yticks(range(len(names)))
axes[0].set_yticklabels([n.replace(", ", "\n") for n in names], fontsize=7)
axes[0].set_xlabel("correct (% within 1 px)")
axes[0].invert_yaxis()
for ax, name in zip(axes[1:], names, strict=True):
    ax.imshow(colorize_disparity(rows[name]["disparity"], vmin=0, vmax=rig.ndisp))
    ax.set_title(f"{name.split(' (')[0]}\n{rows[name]['correct']:.0%} correct", fontsize=8)
    ax.set_axis_off()
fig.suptitle("Lab 10: frames against accuracy on the table")
lab.save(fig, "lab10_frames_accuracy")

# %%
g_name, p_name, s_name, g3_name = names
quantum = stripe_px / np.sqrt(12)  # the RMS of an error uniform over one stripe
rms_exact = float(np.sqrt(np.mean(err[exact & evaluated] ** 2)))
lab.check("the Gray code reports stripe centres: where its stripe is right, the column error "
          "is uniform over the stripe (RMS stripe_px / sqrt(12))",
          abs(rms_exact / quantum - 1) < 0.15,
          f"RMS {rms_exact:.3f} px, stripe_px / sqrt(12) = {quantum:.3f} px")
lab.check("phase shifting resolves the column inside the stripe: median error under half the "
          "Gray code's", rows[p_name]["median_column"] < 0.5 * rows[g_name]["median_column"],
          f"phase {rows[p_name]['median_column']:.2f} px, Gray "
          f"{rows[g_name]['median_column']:.2f} px")
lab.check("space-time SNB with 3 frames is more often within 1 px than the decoded Gray code "
          "with all its frames (a stripe is wider than a pixel)",
          rows[s_name]["correct"] > rows[g_name]["correct"] + 0.2,
          f"SNB {rows[s_name]['correct']:.1%}, Gray decoded {rows[g_name]['correct']:.1%}")
lab.check("with the same 3 frames, SNB's unique windows beat Gray's first planes",
          rows[s_name]["correct"] > rows[g3_name]["correct"] + 0.3,
          f"SNB {rows[s_name]['correct']:.1%}, Gray 3 planes {rows[g3_name]['correct']:.1%}")

# %% [markdown]
# **Question.** The Gray code reads its stripe exactly at most pixels, yet under half of its
# disparities are within 1 px, while space-time SNB with 3 frames gets nearly all. Why, and
# what would make the decoded code as accurate?
#
# BEGIN SOLUTION
# *Answer.* A decoded stripe names a band of 4 projector px, 2.5 camera px wide at this rig:
# the stripe's centre is up to 2 projector px from the true column (RMS 4 / sqrt(12) = 1.15
# px, median 1 px), so the disparity from it is quantised in steps larger than the 1-px
# threshold. The code *identifies* the stripe; it does not *locate* the point inside it.
# Space-time stereo locates by matching image windows with sub-pixel interpolation, using
# SNB only to make the windows unique. To locate with a decoder, add frames that vary
# continuously inside a stripe (phase shifting: the median error drops several times), or
# make the finest stripes as narrow as the projector allows (1 px), which the camera's and
# projector's blur limit.
# END SOLUTION

# %%
lab.done()
