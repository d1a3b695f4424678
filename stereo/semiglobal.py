"""Semi-global matching (Hirschmueller 2008) over the same spatio-temporal window costs.

For each path direction r the aggregated cost is
``L_r(p, d) = C(p, d) + min(L_r(p-r, d), L_r(p-r, d +- 1) + P1, min_k L_r(p-r, k) + P2)
- min_k L_r(p-r, k)``, and the winner minimises S(p, d) = sum_r L_r(p, d). C is the window
cost of :mod:`stereo.costs` (so a (T, H, W) stack gives space-time SGM: costs summed over
the window's frames first). Paths: 4 (left, right, top, bottom), 5 (left, right and the
three from the row above: OpenCV's MODE_SGBM set, one top-down pass, no volume) or 8 (all).
Rows are swept top-down, each row's costs and vertical path computed by two threads on
the two halves; then one thread runs the left-to-right path interleaved with the diagonal
from x + 1, the other the right-to-left path with the diagonal from x - 1 (the chains of
dependent minima along a row hide behind the independent diagonal work; each diagonal's row
is updated in place, as its sweep reads pixel x + step before writing it). Each step returns
its minimum over d, so no pass over a path's row is spent on it. 4 and 8 paths
keep the top-down sums in one float32 (H, W, ndisp) volume and add the bottom-up paths in a
second sweep. The winner, uniqueness test, sub-pixel fit and L/R check are those of
:mod:`stereo.winner`, applied to the sum of the paths.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numba import uint64 as u64

from .cost_catalog import default_penalties, worst_window_cost
from .costs import (
    BIG,
    BIG_KEY,
    INT_MAX,
    bits_float,
    fill_col,
    float_bits,
    pack_mask_for,
    prepare,
    row_cost,
    slide_col,
)
from .numba_policy import FASTMATH, kernel_running, load_aware_threads
from .validation import check_number, check_problem
from .winner import both_winners, finish_row, subpixel_mode

__all__ = ["sgm", "default_penalties", "release_workspace", "PATHS"]

PATHS = (4, 5, 8)
# vertical path bits of the top-down and bottom-up passes: 4 from x - 1 of the previous row,
# 8 from x, 16 from x + 1 (left-to-right and right-to-left paths are always on)
_MASKS = {4: (8, 8), 5: (4 | 8 | 16, 0), 8: (4 | 8 | 16, 4 | 8 | 16)}
_HALF_BIG = np.float32(1e29)


_WORKSPACE: dict = {}


def _workspace(shape) -> np.ndarray:
    """The (H, W, ndisp) float32 buffer of the 4- and 8-path passes, kept between calls of
    the same size (like OpenCV's StereoSGBM object keeps its buffer): a fresh 78-157 MB
    array costs more in page faults than the paths themselves."""
    buf = _WORKSPACE.get("volume")
    if buf is None or buf.shape != shape:
        _WORKSPACE.clear()
        buf = _WORKSPACE["volume"] = np.empty(shape, np.float32)
    return buf


def _pack_mask(pb, p1: float, p2: float, paths: int) -> int:
    """Key bits free to carry d (see :func:`stereo.costs.row_cost`) in the path sums: only
    when every sum is an exact integer (8-bit data, integer-valued cost and penalties)."""
    if not (p1.is_integer() and p2.is_integer()):
        return 0
    cost_mask = pack_mask_for(pb)
    if not cost_mask:
        return 0
    worst = paths * (worst_window_cost(pb) + int(p2))  # a path value is at most C + P2
    bits = (pb.ndisp - 1).bit_length()
    return (1 << bits) - 1 if worst.bit_length() - 1 <= 23 - bits else 0


def release_workspace() -> None:
    """Free the buffer that 4- and 8-path :func:`sgm` keeps between calls."""
    _WORKSPACE.clear()


# the path sums give the same bytes whether compiled fresh or loaded from numba's cache because
# FASTMATH has no reassoc (see stereo.numba_policy)
@njit(cache=True, fastmath=FASTMATH, inline="always")
def _cost(k):
    """Cost of an (unpacked) order key, negative costs (zncc rounding) clamped to 0."""
    return bits_float(k) if k > 0 else np.float32(0.0)


@njit(cache=True, fastmath=FASTMATH)
def _step(ckeys, xi, prev, xp, mp, out, xo, p1, p2):
    """out[xo, 1:nd+1] = path costs at pixel xi from prev[xp] (padded rows, BIG at ends);
    returns their minimum (the next step's ``mp``)."""
    nd = ckeys.shape[1]
    cap = mp + p2
    best = INT_MAX
    for j in range(nd):
        c = _cost(ckeys[xi, j])
        a = prev[xp, j + 1]
        b0 = prev[xp, j]
        b2 = prev[xp, j + 2]
        b = (b0 if b0 < b2 else b2) + p1
        m = a if a < b else b
        m = m if m < cap else cap
        v = c + (m - mp)
        out[xo, j + 1] = v
        best = min(best, float_bits(v))
    return bits_float(best)


@njit(cache=True, fastmath=FASTMATH)
def _start(ckeys, xi, out, xo):
    """A path starts at pixel xi: out[xo, 1:nd+1] = its costs; returns their minimum."""
    best = INT_MAX
    for j in range(ckeys.shape[1]):
        v = _cost(ckeys[xi, j])
        out[xo, j + 1] = v
        best = min(best, float_bits(v))
    return bits_float(best)


@njit(cache=True)
def _vertical(ckeys, x0, x1, x_lo, x_hi, prev, mprev, cur, mcur, dx, first, p1, p2):
    """One vertical/diagonal path, x0 <= x < x1, from pixel x + dx of the previous row (prev,
    its minima mprev) into cur / mcur."""
    for x in range(x0, x1):
        xs = x + dx
        xi = u64(x)
        start = first or xs < x_lo or xs >= x_hi
        mp = np.float32(0.0)
        if not start:
            mp = mprev[xs]
            start = not mp < _HALF_BIG
        if start:
            mcur[x] = _start(ckeys, xi, cur, xi)
        else:
            mcur[x] = _step(ckeys, xi, prev, u64(xs), mp, cur, xi, p1, p2)


@njit(cache=True, fastmath=FASTMATH)
def _sweep(ckeys, x_lo, x_hi, step, horizontal, hrow, vertical, vbuf, vmins, first, p1, p2):
    """One thread's share of a row, x_lo <= x < x_hi in the direction ``step`` (+-1).

    horizontal: the path along the row (left-to-right for step 1) into hrow (padded rows,
    BIG at both ends), each pixel from the one before it; its chain of dependent minima is
    interleaved with, if ``vertical``, the diagonal path from pixel x + step of the previous
    row, whose pixels are independent of each other: vbuf holds that row and is overwritten
    in place (x + step is read before it is written), vmins its minima.
    """
    mp = _HALF_BIG
    for i in range(x_hi - x_lo):
        x = x_lo + i if step > 0 else x_hi - 1 - i
        xi = u64(x)
        if horizontal:
            if mp < _HALF_BIG:
                mp = _step(ckeys, xi, hrow, u64(x - step), mp, hrow, xi, p1, p2)
            else:
                mp = _start(ckeys, xi, hrow, xi)
        if vertical:
            # in place: pixel x + step of the row before is overwritten after x reads it
            xs = x + step
            vm = np.float32(0.0)
            start = first or xs < x_lo or xs >= x_hi
            if not start:
                vm = vmins[xs]
                start = not vm < _HALF_BIG
            if start:
                vmins[x] = _start(ckeys, xi, vbuf, xi)
            else:
                vmins[x] = _step(ckeys, xi, vbuf, u64(xs), vm, vbuf, xi, p1, p2)


@njit(cache=True, fastmath=FASTMATH)
def _sum_keys(keys, x0, x1, v0, v1, v2, mask, h0, h1, horizontal, vol_row, add_vol, store,
              rx, max_disp, pack_mask):
    """Sum of the enabled path rows (+ vol_row[x] if add_vol) for x0 <= x < x1: stored in
    vol_row (store) or turned into order keys (BIG_KEY where d > x - rx)."""
    nd = keys.shape[1]
    a0 = (mask & 4) != 0
    a1 = (mask & 8) != 0
    a2 = (mask & 16) != 0
    for x in range(x0, x1):
        xi = u64(x)
        jlo = max_disp - 1 - (x - rx)
        for j in range(nd):
            s = vol_row[xi, j] if add_vol else np.float32(0.0)
            if a0:
                s += v0[xi, j + 1]
            if a1:
                s += v1[xi, j + 1]
            if a2:
                s += v2[xi, j + 1]
            if horizontal:
                s += h0[xi, j + 1] + h1[xi, j + 1]
            if store:
                vol_row[xi, j] = s
            else:
                k = float_bits(s) | ((nd - 1 - j) & pack_mask)
                keys[xi, j] = k if j >= jlo else BIG_KEY


@njit(cache=True)
def _merge_right(min_r, arg_r):
    """Merge the two halves' right-view winners into min_r[0] / arg_r[0] (ties: smaller d)."""
    for i in range(min_r.shape[1]):
        a = min_r[0, i]
        b = min_r[1, i]
        if b < a or (b == a and b < BIG_KEY and arg_r[1, i] < arg_r[0, i]):
            min_r[0, i] = b
            arg_r[0, i] = arg_r[1, i]


@njit(parallel=True, cache=True, nogil=True)
def _sgm_kernel(left, right_p, cl, crp, zsl, zil, zsr, zir, kind, nd, max_disp, rx, ry, ax, ay,
                n_inv, p1, p2, down_mask, up_mask, pack, sub_mode, uniq, lr, tol, vol, out):
    """Top-down pass (left-to-right, right-to-left and the down_mask vertical paths), then,
    if up_mask, a bottom-up pass adding its vertical paths to the stored sums (vol).
    Vertical bits: 4 from x - 1 of the row before, 8 from x, 16 from x + 1."""
    _, h, w = left.shape
    xm = (rx + w - rx) // 2
    bounds = np.array([[rx, xm], [xm, w - rx]], np.int64)
    cols = np.zeros((2, w, nd), np.float32)
    acc = np.zeros((2, nd + 16), np.float32)
    keys = np.full((w, nd), BIG_KEY, np.int32)  # the row's cost keys, then its sums' keys
    # the vertical paths' rows: [0] from x - 1 and [2] from x + 1, updated in place; from x,
    # [1] and [3] by turns (its d - 1 and d + 1 neighbours are read after d is written)
    vbufs = np.full((4, w, nd + 2), BIG, np.float32)
    vmins = np.full((4, w + 16), BIG, np.float32)
    hbuf = np.full((2, w, nd + 2), BIG, np.float32)
    min_r = np.empty((2, w + nd + 32), np.int32)
    arg_r = np.empty((2, w + nd + 32), np.int32)
    dl = np.empty(w, np.int32)
    dsub = np.empty(w, np.float32)
    n_rows = h - 2 * ry
    for pss in range(2):
        mask = down_mask if pss == 0 else up_mask
        if pss == 1 and up_mask == 0:
            break
        down = pss == 0
        last = pss == 1 or up_mask == 0
        for step in range(n_rows):
            y = ry + step if down else h - ry - 1 - step
            v_cur = 1 + 2 * (step % 2)
            v_prev = 4 - v_cur
            for hh in prange(2):
                x0 = bounds[hh, 0]
                x1 = bounds[hh, 1]
                c = cols[hh]
                lo = max(0, x0 - ax)
                hi = min(w, x1 + ax)
                if step == 0:
                    fill_col(c, kind, left, right_p, cl, crp, y - ay, y + ay + 1, lo, hi)
                elif down:
                    slide_col(c, kind, left, right_p, cl, crp, y + ay, y - ay - 1, lo, hi)
                else:
                    slide_col(c, kind, left, right_p, cl, crp, y - ay, y + ay + 1, lo, hi)
                row_cost(c, acc[hh], keys, x0, x1, rx, ax, max_disp, kind, 0, zsl[y], zil[y],
                         zsr[y], zir[y], n_inv)
                if mask & 8:
                    _vertical(keys, x0, x1, rx, w - rx, vbufs[v_prev], vmins[v_prev],
                              vbufs[v_cur], vmins[v_cur], 0, step == 0, p1, p2)
            if down or mask & 20:
                # thread 0: left-to-right + the path from x + 1 of the row before;
                # thread 1: right-to-left + the path from x - 1
                for hh in prange(2):
                    p = 2 - 2 * hh
                    _sweep(keys, rx, w - rx, 1 - 2 * hh, down, hbuf[hh],
                           (mask & (4 << p)) != 0, vbufs[p], vmins[p], step == 0, p1, p2)
            for hh in prange(2):
                x0 = bounds[hh, 0]
                x1 = bounds[hh, 1]
                _sum_keys(keys, x0, x1, vbufs[0], vbufs[v_cur], vbufs[2], mask,
                          hbuf[0], hbuf[1], down, vol[y], not down, not last, rx, max_disp,
                          pack)
                if last:
                    both_winners(keys, x0, x1, rx, max_disp, nd, pack, sub_mode, uniq, dl, dsub,
                                 min_r[hh], arg_r[hh])
            if last:
                _merge_right(min_r, arg_r)
                finish_row(dl, dsub, arg_r[0], rx, w - rx, max_disp, lr, tol, out[y])
    return out


def sgm(left, right, max_disp, window=(5, 5), *, min_disp=0, cost="sad", paths=8, P1=None,
        P2=None, lr_check=True, lr_tolerance=1.0, subpixel=True, uniqueness_ratio=None):
    """Semi-global matching on a pair or, for (T, H, W) stacks, space-time SGM.

    Parameters
    ----------
    left, right : ndarray, (H, W) or (T, H, W)
        float32 in [0, 1] (or uint8), same shape and dtype.
    max_disp : int
        One past the largest disparity (d = min_disp .. max_disp - 1).
    window : (wx, wy) or (wx, wy, wt)
        Matching window of the data cost; wt frames (the first wt; default all T).
    cost : {"sad", "ssd", "zncc", "census"}
    paths : {4, 5, 8}
        Path directions (5 = OpenCV's MODE_SGBM set, 8 = MODE_HH's).
    P1, P2 : float or None
        Penalties for a disparity change of 1 and of more than 1, in the cost's units
        (window sums); None: :func:`default_penalties`. Need 0 <= P1 <= P2.
    lr_check, lr_tolerance, subpixel, uniqueness_ratio
        As in :func:`stereo.block_match`, on the aggregated cost.

    Returns
    -------
    ndarray, float32 (H, W)
        Left disparity, NaN where invalid (same border rule as block matching).

    Notes
    -----
    4 and 8 paths keep one (H, W, ndisp) float32 buffer between calls of the same size
    (free it with :func:`release_workspace`); 5 paths need no volume.
    """
    engine = "sgm"
    pb = check_problem(left, right, max_disp, window, min_disp=min_disp, cost=cost,
                       engine=engine)
    if paths not in PATHS:
        raise ValueError(f"{engine}: paths={paths!r}; pass 4, 5 or 8")
    d1, d2 = default_penalties(cost, pb.wx, pb.wy, pb.wt)
    p1 = d1 if P1 is None else check_number(P1, "P1", low=0.0, engine=engine)
    p2 = max(d2, p1) if P2 is None else check_number(P2, "P2", low=0.0, engine=engine)
    if p2 < p1:
        raise ValueError(f"{engine}: P2={p2} is smaller than P1={p1}; pass P2 >= P1")
    tol = check_number(lr_tolerance, "lr_tolerance", low=0.0, engine=engine)
    uniq = check_number(uniqueness_ratio, "uniqueness_ratio", low=0.0, engine=engine,
                        allow_none=True)
    p = prepare(pb)
    h, w = pb.shape
    down_mask, up_mask = _MASKS[paths]
    # sums of the top-down paths, kept for the bottom-up pass (4 and 8 paths only)
    vol = _workspace((h, w, p.ndisp)) if up_mask else np.empty((h, 1, 1), np.float32)
    out = np.full((h, w), np.nan, np.float32)
    # two threads meet three times a row: on the cores free now, statically split (a dynamic
    # schedule of the two halves cost 60 %)
    with load_aware_threads(follow_load=True), kernel_running():
        _sgm_kernel(p.left, p.right_p, p.codes_l, p.codes_rp, p.zsl, p.zil, p.zsr, p.zir,
                    p.kind, p.ndisp, p.max_disp, p.rx, p.ry, p.ax, p.ay, p.n_inv,
                    np.float32(p1), np.float32(p2), down_mask, up_mask,
                    _pack_mask(pb, p1, p2, paths), subpixel_mode(subpixel, cost, engine),
                    -1.0 if uniq is None else uniq, bool(lr_check), tol, vol, out)
    return out
