"""Local and space-time stereo against brute-force numpy references written here."""

import numpy as np
import pytest
from numpy.lib.stride_tricks import sliding_window_view

from stereo import COSTS, block_match, spacetime_match, spacetime_sequence

# ---------------------------------------------------------------------------------------------
# Test data and the brute-force reference
# ---------------------------------------------------------------------------------------------

def planar_pair(seed, h=48, w=64, frames=1):
    """8-bit random texture; left(x) = right(x - D(x, y)) for a piecewise-planar D.

    D: a slanted plane on the left part, a fronto-parallel block on the right, a tilted
    band at the bottom. Returns float32 stacks (frames, h, w) in [0, 1] (k / 255) and D.
    """
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    disp = np.where(x < w // 2, 3.0 + 0.06 * x, 11.0)
    disp = np.where(y > 0.75 * h, 6.0 + 0.04 * y, disp)
    big = rng.random((frames, h, w + 32)) * 255
    xs = x + 16 - disp
    x0 = np.floor(xs).astype(int)
    a = xs - x0
    left = np.empty((frames, h, w))
    for t in range(frames):
        rows = big[t][np.arange(h)[:, None], x0] * (1 - a)
        left[t] = rows + big[t][np.arange(h)[:, None], x0 + 1] * a
    right = big[:, :, 16:16 + w]
    q = lambda v: (np.rint(v) / 255).astype(np.float32)  # noqa: E731 - exact 8-bit levels
    return q(left), q(right), disp


def census_bits(img, wx, wy):
    """(H, W, wx*wy - 1) booleans: neighbour < centre (garbage where the window leaves)."""
    rx, ry = wx // 2, wy // 2
    pad = np.pad(img, ((ry, ry), (rx, rx)), mode="edge")
    win = sliding_window_view(pad, (wy, wx)).reshape(img.shape + (wx * wy,))
    centre = wx * wy // 2
    return np.delete(win, centre, axis=2) < img[..., None]


def reference_costs(left, right, min_disp, max_disp, wx, wy, cost):
    """C[y, x, k] for d = min_disp + k in grey levels (float64); inf where undefined.

    left, right: 8-bit images as floats k / 255 (the grey levels are the integers k).
    """
    if cost not in ("sad", "ssd", "zncc", "census"):
        raise NotImplementedError(f"no brute-force reference for cost {cost!r}: add one here")
    left = np.rint(left.astype(np.float64) * 255)
    right = np.rint(right.astype(np.float64) * 255)
    t_n, h, w = left.shape
    rx, ry = wx // 2, wy // 2
    n_d = max_disp - min_disp
    out = np.full((h, w, n_d), np.inf)
    if cost == "census":
        bl = [census_bits(left[t], wx, wy) for t in range(t_n)]
        br = [census_bits(right[t], wx, wy) for t in range(t_n)]
    for k, d in enumerate(range(min_disp, max_disp)):
        xs = np.arange(rx + d, w - rx)  # left columns whose windows both fit
        if xs.size == 0:
            continue
        if cost == "census":
            c = sum((bl[t][:, xs] != br[t][:, xs - d]).sum(axis=2) for t in range(t_n))
            out[ry:h - ry, xs, k] = c[ry:h - ry]
            continue
        shifted = np.zeros_like(right)
        shifted[:, :, d:] = right[:, :, :w - d]
        wl = sliding_window_view(left, (wy, wx), axis=(1, 2))  # (T, h', w', wy, wx)
        wr = sliding_window_view(shifted, (wy, wx), axis=(1, 2))
        if cost == "sad":
            c = np.abs(wl - wr).sum(axis=(0, 3, 4))
        elif cost == "ssd":
            c = ((wl - wr) ** 2).sum(axis=(0, 3, 4))
        else:
            n = t_n * wx * wy
            a = wl - wl.mean(axis=(0, 3, 4), keepdims=True)
            b = wr - wr.mean(axis=(0, 3, 4), keepdims=True)
            na = (a * a).sum(axis=(0, 3, 4))
            nb = (b * b).sum(axis=(0, 3, 4))
            flat = (na <= 1e-6 * n) | (nb <= 1e-6 * n)
            c = 1.0 - np.where(flat, 0.0, (a * b).sum(axis=(0, 3, 4))
                               / np.sqrt(np.where(flat, 1.0, na * nb)))
        out[ry:h - ry, xs, k] = c[:, xs - rx]
    return out


def reference_wta(costs, min_disp):
    """Left and right integer winners (ties: smallest d), -1 where no cost exists."""
    h, w, n_d = costs.shape
    ok = np.isfinite(costs).any(axis=2)
    left = np.where(ok, np.argmin(costs, axis=2) + min_disp, -1)
    right_costs = np.full_like(costs, np.inf)
    for k in range(n_d):  # C_R(x_r, d) = C(x_r + d, d)
        d = min_disp + k
        right_costs[:, :w - d, k] = costs[:, d:, k]
    okr = np.isfinite(right_costs).any(axis=2)
    right = np.where(okr, np.argmin(right_costs, axis=2) + min_disp, -1)
    return left, right


def reference_lr(dl, dr, tol):
    """Keep x where |d_L(x) - d_R(x - d_L(x))| <= tol."""
    h, w = dl.shape
    keep = np.zeros((h, w), bool)
    for y in range(h):
        for x in range(w):
            d = dl[y, x]
            if d >= 0 and dr[y, x - d] >= 0:
                keep[y, x] = abs(d - dr[y, x - d]) <= tol
    return keep


def as_map(dl, keep=None):
    keep = (dl >= 0) if keep is None else keep
    return np.where(keep, dl, np.nan).astype(np.float32)


# ---------------------------------------------------------------------------------------------
# Winner-take-all and the L/R check against brute force
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("cost", list(COSTS))
def test_wta_equals_brute_force(cost):
    left, right, gt = planar_pair(1)
    ref = reference_costs(left, right, 1, 17, 5, 3, cost)
    dl, _ = reference_wta(ref, 1)
    got = block_match(left[0], right[0], 17, (5, 3), min_disp=1, cost=cost, lr_check=False,
                      subpixel=False)
    np.testing.assert_array_equal(got, as_map(dl))
    # the reference is a real answer: most matches land within a pixel of the truth
    ok = np.isfinite(got)
    ok[:, :20] = False  # here part of the search range leaves the right image
    assert np.mean(np.abs(got[ok] - gt[ok]) <= 1) > 0.8


@pytest.mark.parametrize("cost", list(COSTS))
def test_lr_check_equals_brute_force(cost):
    left, right, _ = planar_pair(2)
    ref = reference_costs(left, right, 0, 16, 5, 5, cost)
    dl, dr = reference_wta(ref, 0)
    for tol in (0, 1):
        keep = reference_lr(dl, dr, tol)
        got = block_match(left[0], right[0], 16, (5, 5), cost=cost, lr_tolerance=tol,
                          subpixel=False)
        np.testing.assert_array_equal(got, as_map(dl, keep))
        assert 0.3 < keep.mean() < np.mean(dl >= 0)  # the check removes some, not all


@pytest.mark.parametrize("cost", list(COSTS))
def test_spacetime_equals_brute_force(cost):
    left, right, _ = planar_pair(3, frames=3)
    ref = reference_costs(left[:2], right[:2], 0, 16, 3, 3, cost)
    dl, dr = reference_wta(ref, 0)
    got = spacetime_match(left, right, 16, (3, 3, 2), cost=cost, lr_tolerance=0,
                          subpixel=False)  # the first 2 of 3 frames
    np.testing.assert_array_equal(got, as_map(dl, reference_lr(dl, dr, 0)))


def test_block_match_is_spacetime_with_one_frame():
    left, right, _ = planar_pair(4)
    a = block_match(left[0], right[0], 16, (5, 5))
    b = spacetime_match(left[:1], right[:1], 16, (5, 5, 1))
    np.testing.assert_array_equal(a, b)


def test_uint8_and_float_inputs_agree():
    left, right, _ = planar_pair(5)
    a = block_match(left[0], right[0], 16, (5, 5))
    b = block_match(np.rint(left[0] * 255).astype(np.uint8),
                    np.rint(right[0] * 255).astype(np.uint8), 16, (5, 5))
    np.testing.assert_array_equal(a, b)


def test_uniqueness_ratio_equals_brute_force():
    left, right, _ = planar_pair(6)
    ref = reference_costs(left, right, 0, 16, 5, 5, "sad")
    dl, _ = reference_wta(ref, 0)
    ratio = 0.3
    h, w, n_d = ref.shape
    keep = dl >= 0
    for y, x in zip(*np.nonzero(keep), strict=True):
        c = ref[y, x]
        far = np.abs(np.arange(n_d) - dl[y, x]) > 1
        if np.any(far & (c <= c[dl[y, x]] * (1 + ratio))):
            keep[y, x] = False
    got = block_match(left[0], right[0], 16, (5, 5), lr_check=False, subpixel=False,
                      uniqueness_ratio=ratio)
    np.testing.assert_array_equal(got, as_map(dl, keep))
    assert 0 < keep.sum() < np.sum(dl >= 0)


# ---------------------------------------------------------------------------------------------
# Sub-pixel refinement
# ---------------------------------------------------------------------------------------------

def smooth_texture(x, y, seed):
    rng = np.random.default_rng(seed)
    out = np.zeros_like(x, dtype=np.float64)
    for _ in range(12):
        fx, fy = rng.uniform(0.15, 0.6), rng.uniform(0.1, 0.5)
        out += np.sin(fx * x + rng.uniform(0, 2 * np.pi)) * np.sin(fy * y + rng.uniform(0, 6))
    return 0.5 + 0.08 * out


@pytest.mark.parametrize("cost,fit", [("sad", True), ("ssd", True), ("ssd", "parabola"),
                                      ("sad", "parabola")])
def test_subpixel_rms_below_a_tenth(cost, fit):
    h, w = 48, 80
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    shift = 4.0 + (y // 8) * 0.37 % 1 + (y // 8)  # one fractional shift per band of rows
    left = smooth_texture(x, y, 7).astype(np.float32)
    right = smooth_texture(x + shift, y, 7).astype(np.float32)  # left(x) = right(x - shift)
    got = block_match(left, right, 16, (7, 7), cost=cost, subpixel=fit)
    interior = np.isfinite(got)
    interior[:, :24] = False
    band_edge = (y % 8 < 3) | (y % 8 > 4)  # windows straddling two shifts
    mask = interior & ~band_edge
    assert mask.sum() > 500
    rms = np.sqrt(np.mean((got[mask] - shift[mask]) ** 2))
    assert rms < 0.1, rms
    integer = block_match(left, right, 16, (7, 7), cost=cost, subpixel=False)
    assert np.sqrt(np.mean((integer[mask] - shift[mask]) ** 2)) > 2 * rms


# ---------------------------------------------------------------------------------------------
# Space-time stereo and the sliding window
# ---------------------------------------------------------------------------------------------

def projected_stack(frames, h=32, w=64, d=9, seed=8):
    """A textureless pair lit by random binary column patterns (one per frame)."""
    rng = np.random.default_rng(seed)
    pattern = rng.integers(0, 2, (frames, w + d)).astype(np.float64)
    noise = rng.normal(0, 0.01, (2, frames, h, w))
    left = 0.3 + 0.4 * pattern[:, None, :w] + noise[0]
    right = 0.3 + 0.4 * pattern[:, None, d:d + w] + noise[1]
    return left.astype(np.float32), right.astype(np.float32), d


def test_spacetime_recovers_where_one_frame_fails():
    left, right, d = projected_stack(8)
    spatial = block_match(left[0], right[0], 24, (3, 3), lr_check=False)
    st = spacetime_match(left, right, 24, (3, 3, 8), lr_check=False)
    cols = np.s_[1:-1, 26:-1]  # every pixel here has its true match in the search range
    bad_spatial = np.mean(~(np.abs(spatial[cols] - d) <= 0.5))
    bad_st = np.mean(~(np.abs(st[cols] - d) <= 0.5))
    assert bad_spatial > 0.3
    assert bad_st < 0.02


@pytest.mark.parametrize("cost", ["sad", "zncc", "census"])
@pytest.mark.parametrize("wt", [1, 3])
def test_sequence_equals_trailing_windows(cost, wt):
    left, right, _ = planar_pair(9, h=30, w=48, frames=6)
    seq = spacetime_sequence(left, right, 12, (5, 3, wt), cost=cost)
    assert seq.shape == (6, 30, 48) and seq.dtype == np.float32
    for f in range(6):
        s = max(0, f - wt + 1)
        ref = spacetime_match(left[s:s + wt], right[s:s + wt], 12, (5, 3, wt), cost=cost)
        np.testing.assert_array_equal(seq[f], ref)


def test_border_rule():
    left, right, _ = planar_pair(10)
    got = block_match(left[0], right[0], 16, (5, 3), min_disp=2, lr_check=False)
    # rows/columns whose window leaves the image, and columns with no admissible d
    assert np.isnan(got[:1]).all() and np.isnan(got[-1:]).all()
    assert np.isnan(got[:, -2:]).all() and np.isnan(got[:, :2 + 2]).all()
    assert np.isfinite(got[1:-1, 4:-2]).all()
    # at column x only d <= x - rx is searched
    x = np.arange(64)[None, :]
    ok = np.isfinite(got)
    assert (got[ok] <= np.broadcast_to(x - 2, got.shape)[ok]).all()
