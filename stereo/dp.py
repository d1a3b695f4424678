"""Scanline dynamic programming over the window costs (the lectures' 1-D optimisation).

Each row is solved exactly for E(d) = sum_x C(x, d_x) + sum_x V(d_x - d_{x-1}) with
V(delta) = lam * [delta != 0] ("potts") or lam * min(|delta|, trunc) ("l1", truncated
linear; trunc=None for plain L1). C is the window cost of :mod:`stereo.costs` (a (T, H, W)
stack sums over frames first). The right view's map comes from the same DP on the
re-indexed costs C_R(x_r, d) = C(x_r + d, d), for the L/R check. Sub-pixel refinement fits
the data cost around the chosen d where that d is a local minimum of it.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange
from numba import uint64 as u64

from .cost_catalog import default_penalties
from .costs import (
    BIG,
    cost_of_key,
    fill_col,
    prepare,
    row_cost,
    slide_col,
)
from .numba_policy import FASTMATH, kernel_running, load_aware_threads
from .sharing import take_rows
from .validation import check_choice, check_number, check_problem
from .winner import subpixel_mode, subpixel_offset

__all__ = ["scanline_dp", "SMOOTHNESS"]

SMOOTHNESS = ("potts", "l1")
_HALF_BIG = np.float32(1e29)
_WINDOWED = 16.0  # truncations up to this use the shifted-window form of the l1 step
_NEAR_PAD = 3  # truncations up to this + 1 (the default 4) take the one-pass l1 step


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _argmin_last(v, n):
    """(min of v[:n], the largest j with v[j] == it): what a scan keeping the last of equal
    minima finds, in two passes that vectorise (eight running minima, then an integer max)."""
    m0 = m1 = m2 = m3 = m4 = m5 = m6 = m7 = v[0]
    j = 0
    while j + 8 <= n:
        m0 = min(m0, v[j])
        m1 = min(m1, v[j + 1])
        m2 = min(m2, v[j + 2])
        m3 = min(m3, v[j + 3])
        m4 = min(m4, v[j + 4])
        m5 = min(m5, v[j + 5])
        m6 = min(m6, v[j + 6])
        m7 = min(m7, v[j + 7])
        j += 8
    while j < n:
        m0 = min(m0, v[j])
        j += 1
    m = min(min(min(m0, m1), min(m2, m3)), min(min(m4, m5), min(m6, m7)))
    last = 0
    for j in range(n):
        last = max(last, j if v[j] == m else 0)
    return m, last


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _near_candidate(a, fv, o, j):
    """(min, its j) of the running (fv, o) and candidate a from j: a strict < keeps the first
    of equals."""
    u = a < fv
    return (a if u else fv), (np.int32(j) if u else o)


@njit(cache=True, fastmath=FASTMATH)
def _dp_row(cost, x_lo, x_hi, model, lam, trunc, back, prev, cur, f, org, padded, result):
    """Minimise one scanline; cost (W, ndisp) float32 (BIG = inadmissible), j order.

    result[x] = chosen j for x_lo <= x < x_hi (-1 outside). back (W, ndisp) int32 scratch;
    padded (ndisp + 2 * _NEAR_PAD,) float32 scratch. Float32 arithmetic throughout.
    """
    nd = cost.shape[1]
    for x in range(result.shape[0]):
        result[x] = -1
    if x_hi <= x_lo:
        return
    # the one-pass l1 step's penalties per offset (infinite where the offset is unused)
    pen1 = np.float32(lam * 1) if trunc > 1 else np.float32(np.inf)
    pen2 = np.float32(lam * 2) if trunc > 2 else np.float32(np.inf)
    pen3 = np.float32(lam * 3) if trunc > 3 else np.float32(np.inf)
    for i in range(padded.shape[0]):
        padded[i] = np.inf
    for j in range(nd):
        prev[j] = cost[x_lo, j]
    for x in range(x_lo + 1, x_hi):
        mp, am = _argmin_last(prev, nd)
        if model == 0:
            jump = mp + lam
            for j in range(nd):
                stay = prev[j]
                if stay <= jump:
                    cur[j] = cost[x, j] + (stay - mp)
                    back[x, j] = j
                else:
                    cur[j] = cost[x, j] + lam
                    back[x, j] = am
        elif trunc <= _NEAR_PAD + 1:
            # one pass: for each j the candidates j' = j - 1, j + 1, j - 2, j + 2, j - 3,
            # j + 3 of prev[j'] + lam |j - j'| from the padded row, then the cap mp + lam trunc
            for j in range(nd):
                padded[u64(j + _NEAR_PAD)] = prev[j]
            cap = mp + lam * trunc
            for j in range(nd):
                i = u64(j + _NEAR_PAD)
                fv = padded[i]
                o = np.int32(j)
                fv, o = _near_candidate(padded[i - u64(1)] + pen1, fv, o, j - 1)
                fv, o = _near_candidate(padded[i + u64(1)] + pen1, fv, o, j + 1)
                fv, o = _near_candidate(padded[i - u64(2)] + pen2, fv, o, j - 2)
                fv, o = _near_candidate(padded[i + u64(2)] + pen2, fv, o, j + 2)
                fv, o = _near_candidate(padded[i - u64(3)] + pen3, fv, o, j - 3)
                fv, o = _near_candidate(padded[i + u64(3)] + pen3, fv, o, j + 3)
                u = cap < fv
                cur[j] = cost[x, j] + ((cap if u else fv) - mp)
                back[x, j] = np.int32(am) if u else o
        elif trunc <= _WINDOWED:
            # min over |j - j'| < trunc of prev[j'] + lam |j - j'| (shifted, vectorised),
            # then the cap mp + lam * trunc for every farther j'
            for j in range(nd):
                f[j] = prev[j]
                org[j] = np.int32(j)
            for dlt in range(1, int(np.ceil(trunc))):
                pen = np.float32(lam * dlt)
                for i in range(nd - dlt):  # j = i + dlt from j' = i
                    hi = u64(i + dlt)
                    a = prev[i] + pen
                    u = a < f[hi]
                    f[hi] = a if u else f[hi]
                    org[hi] = np.int32(i) if u else org[hi]
                for i in range(nd - dlt):  # j = i from j' = i + dlt
                    a = prev[u64(i + dlt)] + pen
                    u = a < f[i]
                    f[i] = a if u else f[i]
                    org[i] = np.int32(i + dlt) if u else org[i]
            cap = mp + lam * trunc
            for j in range(nd):
                u = cap < f[j]
                cur[j] = cost[x, j] + ((cap if u else f[j]) - mp)
                back[x, j] = am if u else org[j]
        else:
            # lower envelope of prev[j'] + lam |j - j'| (two passes), then the truncation
            for j in range(nd):
                f[j] = prev[j]
                org[j] = j
            for j in range(1, nd):
                if f[j - 1] + lam < f[j]:
                    f[j] = f[j - 1] + lam
                    org[j] = org[j - 1]
            for j in range(nd - 2, -1, -1):
                if f[j + 1] + lam < f[j]:
                    f[j] = f[j + 1] + lam
                    org[j] = org[j + 1]
            cap = mp + lam * trunc
            for j in range(nd):
                if cap < f[j]:
                    f[j] = cap
                    org[j] = am
                cur[j] = cost[x, j] + (f[j] - mp)
                back[x, j] = org[j]
        for j in range(nd):
            prev[j] = cur[j]
    _, bj = _argmin_last(prev, nd)
    for x in range(x_hi - 1, x_lo - 1, -1):
        result[x] = bj
        if x > x_lo:
            bj = back[x, bj]


@njit(parallel=True, cache=True, nogil=True)
def _dp_kernel(left, right_p, cl, crp, zsl, zil, zsr, zir, kind, nd, max_disp, rx, ry, ax, ay,
               n_inv, model, lam, trunc, sub_mode, lr, tol, nblocks, workers, out):
    _, h, w = left.shape
    rows = h - 2 * ry
    per = (rows + nblocks - 1) // nblocks
    taken = np.zeros(1, np.int64)
    for _ in prange(workers):  # each thread takes the next block (stereo.sharing)
        col = np.zeros((w, nd), np.float32)
        acc = np.empty(nd, np.float32)
        keys = np.empty((w, nd), np.int32)
        cost = np.empty((w, nd), np.float32)
        cost_r = np.empty((w, nd), np.float32)
        back = np.zeros((w, nd), np.int32)
        prev = np.empty(nd, np.float32)
        cur = np.empty(nd, np.float32)
        f = np.empty(nd, np.float32)
        org = np.empty(nd, np.int32)
        padded = np.empty(nd + 2 * _NEAR_PAD, np.float32)
        jl = np.empty(w, np.int64)
        jr = np.empty(w, np.int64)
        while True:
            y0, y1 = take_rows(taken, ry, h - ry, per)
            if y0 >= y1:
                break
            _dp_block(left, right_p, cl, crp, zsl, zil, zsr, zir, kind, max_disp, rx, ax, ay,
                      n_inv, model, lam, trunc, sub_mode, lr, tol, y0, y1, col, acc, keys, cost,
                      cost_r, back, prev, cur, f, org, padded, jl, jr, out)
    return out


@njit(cache=True, nogil=True)
def _dp_block(left, right_p, cl, crp, zsl, zil, zsr, zir, kind, max_disp, rx, ax, ay, n_inv,
              model, lam, trunc, sub_mode, lr, tol, y0, y1, col, acc, keys, cost, cost_r, back,
              prev, cur, f, org, padded, jl, jr, out):
    """The maps of rows y0..y1-1 (one block of :func:`_dp_kernel`; the arrays its scratch)."""
    w, nd = col.shape
    min_disp = max_disp - nd
    fill_col(col, kind, left, right_p, cl, crp, y0 - ay, y0 + ay + 1, 0, w)
    for y in range(y0, y1):
        if y > y0:
            slide_col(col, kind, left, right_p, cl, crp, y + ay, y - ay - 1, 0, w)
        row_cost(col, acc, keys, rx, w - rx, rx, ax, max_disp, kind, 0, zsl[y], zil[y],
                 zsr[y], zir[y], n_inv)
        for x in range(w):
            if rx <= x < w - rx:
                for j in range(nd):
                    cost[x, j] = cost_of_key(keys[x, j], 0)
            else:
                for j in range(nd):
                    cost[x, j] = BIG
        _dp_row(cost, rx + min_disp, w - rx, model, lam, trunc, back, prev, cur, f, org,
                padded, jl)
        if lr:
            # right view: C_R(x_r, d) = C(x_r + d, d)
            for xr in range(w):
                for j in range(nd):
                    x = xr + max_disp - 1 - j
                    cost_r[xr, j] = cost[x, j] if x < w - rx else BIG
            _dp_row(cost_r, rx, w - rx - min_disp, model, lam, trunc, back, prev, cur, f,
                    org, padded, jr)
        for x in range(rx, w - rx):
            j = jl[x]
            if j < 0:
                continue
            d = max_disp - 1 - j
            if lr:
                xr = x - d
                if jr[xr] < 0 or abs(d - (max_disp - 1 - jr[xr])) > tol:
                    continue
            off = 0.0
            if sub_mode > 0 and 1 <= j <= nd - 2 and cost[x, j - 1] < _HALF_BIG:
                c0 = cost[x, j]
                cm = cost[x, j + 1]  # d - 1
                cp = cost[x, j - 1]  # d + 1
                if c0 <= cm and c0 <= cp:
                    off = subpixel_offset(np.float64(cm), np.float64(c0), np.float64(cp),
                                          sub_mode)
            out[y, x] = np.float32(d + off)
    return out


def scanline_dp(left, right, max_disp, window=(5, 5), *, min_disp=0, cost="sad",
                smoothness="l1", lam=None, trunc=None, lr_check=True, lr_tolerance=1.0,
                subpixel=True):
    """Scanline dynamic programming stereo on a pair or a (T, H, W) stack.

    Parameters
    ----------
    left, right : ndarray, (H, W) or (T, H, W)
        float32 in [0, 1] (or uint8), same shape and dtype.
    max_disp : int
        One past the largest disparity (d = min_disp .. max_disp - 1).
    window : (wx, wy) or (wx, wy, wt)
        Window of the data cost (wt frames, default all).
    smoothness : {"potts", "l1"}
        V(delta) = lam [delta != 0], or lam * min(|delta|, trunc) (truncated linear).
    lam : float or None
        Weight in the cost's units (window sums). None: P2 of
        :func:`stereo.cost_catalog.default_penalties` for potts, P1 for l1.
    trunc : float or None
        Truncation of l1 in disparities; None: P2 / P1 (4) with the default lam, else no
        truncation.
    lr_check, lr_tolerance, subpixel
        As in :func:`stereo.block_match`.

    Returns
    -------
    ndarray, float32 (H, W)
        Left disparity, NaN where invalid (border rule of block matching).
    """
    engine = "scanline_dp"
    pb = check_problem(left, right, max_disp, window, min_disp=min_disp, cost=cost,
                       engine=engine)
    check_choice(smoothness, "smoothness", SMOOTHNESS, engine=engine)
    p1, p2 = default_penalties(cost, pb.wx, pb.wy, pb.wt)
    if lam is None:
        lam_v = p2 if smoothness == "potts" else p1
        trunc_v = p2 / p1 if trunc is None else check_number(trunc, "trunc", low=0.0,
                                                            engine=engine)
    else:
        lam_v = check_number(lam, "lam", low=0.0, engine=engine)
        trunc_v = np.inf if trunc is None else check_number(trunc, "trunc", low=0.0,
                                                           engine=engine)
    trunc_v = min(trunc_v, float(pb.ndisp))
    tol = check_number(lr_tolerance, "lr_tolerance", low=0.0, engine=engine)
    sub = subpixel_mode(subpixel, cost, engine)
    p = prepare(pb)
    h, w = pb.shape
    out = np.full((h, w), np.nan, np.float32)
    # blocks of 16 rows (fewer, larger ones on short images): a thread held up holds back
    # less. A block's column sums start afresh: non-integer grey levels round by the layout
    rows = h - 2 * p.ry
    nblocks = max(1, min(rows, max(4 * numba.get_num_threads(), rows // 16)))
    with load_aware_threads(follow_load=False) as workers, kernel_running():
        _dp_kernel(p.left, p.right_p, p.codes_l, p.codes_rp, p.zsl, p.zil, p.zsr, p.zir,
                   p.kind, p.ndisp, p.max_disp, p.rx, p.ry, p.ax, p.ay, p.n_inv,
                   0 if smoothness == "potts" else 1, np.float32(lam_v), np.float32(trunc_v),
                   sub, bool(lr_check), tol, nblocks, workers, out)
    return out

