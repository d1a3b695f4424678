"""Stages 3-4 of the pipeline: winner-take-all, uniqueness, sub-pixel fit and the L/R check.

One row of costs C[x, j] (j = max_disp - 1 - d, see :mod:`stereo.costs`) gives both views'
winners: the left winner d_L(x) = argmin_d C(x, d), and the right view's winner
d_R(x_r) = argmin_d C_R(x_r, d) with C_R(x_r, d) = C(x_r + d, d) (the same costs re-indexed).
Ties go to the smallest disparity in both views. The L/R check keeps x where
|d_L(x) - d_R(x - d_L(x))| <= tolerance, on the integer winners (tolerance 0 is the paper's
exact equality).

Sub-pixel refinement fits the costs at d - 1, d, d + 1: a parabola, or an equiangular (V)
fit that suits L1-like costs (SAD, census). The offset is clamped to [-0.5, 0.5] and is 0 at
the ends of the search range. ``subpixel=True`` picks each cost's fit (equiangular for SAD and
census, parabola for SSD and ZNCC: :data:`stereo.cost_catalog.COSTS`).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba import uint64 as u64

from .cost_catalog import COSTS, ZNCC
from .costs import BIG_KEY, INT_MAX, cost_of_key, packed_row_keys, row_cost
from .numba_policy import FASTMATH

__all__ = ["SUBPIXEL_MODES", "subpixel_mode", "subpixel_offset", "wta_row", "packed_wta_row",
           "decode_right", "finish_row", "row_buffers", "both_winners", "winners_row",
           "row_disparities"]

SUBPIXEL_MODES = {"none": 0, "parabola": 1, "equiangular": 2}


def subpixel_mode(subpixel, cost: str, engine: str = "engine") -> int:
    """Kernel code of a ``subpixel`` option: False, True (the cost's fit,
    :attr:`stereo.cost_catalog.CostSpec.subpixel`) or a fit's name."""
    if subpixel is True:
        return SUBPIXEL_MODES[COSTS[cost].subpixel]
    if subpixel is False or subpixel is None:
        return 0
    if isinstance(subpixel, str) and subpixel in SUBPIXEL_MODES:
        return SUBPIXEL_MODES[subpixel]
    raise ValueError(f"{engine}: subpixel={subpixel!r}; pass True, False, 'parabola' or "
                     "'equiangular'")


@njit(cache=True, inline="always")
def subpixel_offset(cm, c0, cp, mode):
    """Offset of the minimum from d, given costs at d - 1 (cm), d (c0), d + 1 (cp)."""
    if mode == 1:
        den = cm - 2.0 * c0 + cp
    elif mode == 2:
        den = max(cm, cp) - c0  # the steeper side: (cm - c0) if cp < cm else (cp - c0)
    else:
        return 0.0
    if not den > 0.0:
        return 0.0
    return min(0.5, max(-0.5, 0.5 * (cm - cp) / den))


@njit(cache=True, fastmath=FASTMATH)
def wta_row(keys, x0, x1, rx, max_disp, pack_mask, sub_mode, uniq, dl, dsub, min_r, arg_r):
    """Left winners of one row for x0 <= x < x1, and the right view's running winners.

    keys: (W, ndisp) int32 order keys of the costs (see :func:`stereo.costs.row_cost`,
    pack_mask as given there). Writes dl[x] (integer disparity, -1 when the pixel has no
    admissible hypothesis or fails the uniqueness test) and dsub[x] (refined disparity).
    min_r / arg_r ((W + ndisp,), indexed x_r + max_disp - 1) hold the right view's best key
    and disparity so far (start at BIG_KEY / -1; with pack_mask, arg_r is filled by
    :func:`decode_right`). uniq < 0 disables the uniqueness test; else a pixel is rejected
    when some d with |d - d*| > 1 has C(d) <= C(d*) * (1 + uniq).
    """
    _wta(keys, x0, x1, rx, max_disp, pack_mask, sub_mode, uniq, dl, dsub, min_r, arg_r, False)


@njit(cache=True, fastmath=FASTMATH)
def packed_wta_row(keys, x0, x1, rx, max_disp, pack_mask, sub_mode, uniq, dl, dsub):
    """:func:`wta_row`'s left winners where the keys carry d (pack_mask != 0) and dl[x] holds
    each pixel's smallest key on entry (:func:`stereo.costs.packed_row_keys`, which takes the
    right view's minima too); writes dl and dsub as :func:`wta_row` does."""
    # min_r / arg_r are not read or written when the minima are given: dl stands in for them
    _wta(keys, x0, x1, rx, max_disp, pack_mask, sub_mode, uniq, dl, dsub, dl, dl, True)


@njit(cache=True, fastmath=FASTMATH)
def _wta(keys, x0, x1, rx, max_disp, pack_mask, sub_mode, uniq, dl, dsub, min_r, arg_r,
         minima_given):
    """:func:`wta_row` (``minima_given`` False) or :func:`packed_wta_row` (True: dl holds the
    pixels' smallest keys and the right view's minima are taken)."""
    nd = keys.shape[1]
    for i in range(x1 - x0):
        x = x0 + i
        xi = u64(x)
        jlo = max_disp - 1 - (x - rx)
        if jlo > nd - 1:
            dl[x] = -1
            dsub[x] = np.nan
            continue
        if minima_given:
            best = dl[x]
            bj = nd - 1 - (best & pack_mask)
        else:
            best = INT_MAX
            for j in range(nd):
                best = min(best, keys[xi, j])
            if pack_mask:
                bj = nd - 1 - (best & pack_mask)
                for j in range(nd):
                    idx = u64(x + j)
                    min_r[idx] = min(min_r[idx], keys[xi, j])
            else:
                bj = -1
                for j in range(nd):
                    bj = max(bj, j if keys[xi, j] == best else -1)
                for j in range(nd):
                    k = keys[xi, j]
                    idx = u64(x + j)
                    if k < min_r[idx]:
                        min_r[idx] = k
                        arg_r[idx] = max_disp - 1 - j
        c0 = cost_of_key(best, pack_mask)
        d = max_disp - 1 - bj
        if uniq >= 0.0:
            second = INT_MAX
            for j in range(nd):
                far = (j < bj - 1) or (j > bj + 1)
                second = min(second, keys[xi, j] if far else INT_MAX)
            if second < BIG_KEY and cost_of_key(second, pack_mask) <= c0 * (1.0 + uniq):
                dl[x] = -1
                dsub[x] = np.nan
                continue
        off = 0.0
        if sub_mode > 0 and bj >= 1 and bj - 1 >= jlo and bj + 1 <= nd - 1:
            off = subpixel_offset(np.float64(cost_of_key(keys[xi, bj + 1], pack_mask)),
                                  np.float64(c0),
                                  np.float64(cost_of_key(keys[xi, bj - 1], pack_mask)), sub_mode)
        dl[x] = d
        dsub[x] = np.float32(d + off)


@njit(cache=True)
def decode_right(min_r, arg_r, max_disp, nd, pack_mask):
    """Fill arg_r from packed right-view keys (d = min_disp + low bits; -1 where none)."""
    if pack_mask:
        min_disp = max_disp - nd
        for i in range(min_r.shape[0]):
            k = min_r[i]
            arg_r[i] = min_disp + (k & pack_mask) if k < BIG_KEY else -1


@njit(cache=True)
def row_buffers(w, nd):
    """Scratch of one row's winners: (min_r, arg_r) (W + ndisp,) int32 for the right view,
    (dl, dsub) (W,) for the left view's winners and sub-pixel disparities."""
    return (np.empty(w + nd, np.int32), np.empty(w + nd, np.int32), np.empty(w, np.int32),
            np.empty(w, np.float32))


@njit(cache=True)
def both_winners(keys, x0, x1, rx, max_disp, nd, pack_mask, sub_mode, uniq, dl, dsub, min_r,
                 arg_r):
    """The left view's winners of pixels x0..x1-1 (:func:`wta_row`, from fresh right-view
    buffers) and the right view's disparities (:func:`decode_right`)."""
    min_r[:] = BIG_KEY
    arg_r[:] = -1
    wta_row(keys, x0, x1, rx, max_disp, pack_mask, sub_mode, uniq, dl, dsub, min_r, arg_r)
    decode_right(min_r, arg_r, max_disp, nd, pack_mask)


@njit(cache=True)
def winners_row(keys, x0, x1, rx, max_disp, nd, pack_mask, sub_mode, uniq, lr, tol, dl, dsub,
                min_r, arg_r, out_row):
    """One row's disparities from its cost keys into out_row (NaN where none):
    :func:`both_winners`, then :func:`finish_row` (the L/R check)."""
    both_winners(keys, x0, x1, rx, max_disp, nd, pack_mask, sub_mode, uniq, dl, dsub, min_r,
                 arg_r)
    finish_row(dl, dsub, arg_r, x0, x1, max_disp, lr, tol, out_row)


@njit(cache=True)
def finish_row(dl, dsub, arg_r, x0, x1, max_disp, lr, tol, out_row):
    """out_row[x] = dsub[x] where the winner exists (and passes the L/R check), else NaN."""
    for x in range(x0, x1):
        d = dl[x]
        if d < 0:
            out_row[x] = np.nan
            continue
        if lr:
            dr = arg_r[x - d + max_disp - 1]
            if dr < 0 or abs(d - dr) > tol:
                out_row[x] = np.nan
                continue
        out_row[x] = dsub[x]


@njit(cache=True)
def row_disparities(col, acc, keys, x0, x1, rx, ax, max_disp, kind, pack_mask, sl, il, sr, ir,
                    n_inv, sub_mode, uniq, lr, tol, dl, dsub, min_r, arg_r, out_row):
    """One row's disparities from its column sums into out_row (NaN where none): the window
    costs (:func:`stereo.costs.row_cost`), then :func:`winners_row`. Where the keys carry d,
    the costs' pass also takes both views' minima (:func:`stereo.costs.packed_row_keys`):
    the same winners, with one pass over the keys less. Arguments as those functions take
    them."""
    if pack_mask and kind != ZNCC:  # zncc's costs are never exact integers: no pack mask
        min_r[:] = BIG_KEY
        packed_row_keys(col, acc, keys, x0, x1, rx, ax, max_disp, pack_mask, dl, min_r)
        packed_wta_row(keys, x0, x1, rx, max_disp, pack_mask, sub_mode, uniq, dl, dsub)
        decode_right(min_r, arg_r, max_disp, keys.shape[1], pack_mask)
        finish_row(dl, dsub, arg_r, x0, x1, max_disp, lr, tol, out_row)
    else:
        row_cost(col, acc, keys, x0, x1, rx, ax, max_disp, kind, pack_mask, sl, il, sr, ir,
                 n_inv)
        winners_row(keys, x0, x1, rx, max_disp, keys.shape[1], pack_mask, sub_mode, uniq, lr,
                    tol, dl, dsub, min_r, arg_r, out_row)
