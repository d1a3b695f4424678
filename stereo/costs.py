"""Stages 1-2 of the pipeline: matching costs and their box aggregation, row by row (the
numba kernels; what each cost is, its kernel code and defaults: :mod:`stereo.cost_catalog`).

All kernels work on float32 stacks in 8-bit grey levels (see :mod:`stereo.validation`).

Border rule (every engine): a cost C(x, y, d) exists only where both windows lie inside the
images: rx <= x < W - rx, ry <= y < H - ry and x - d - rx >= 0 (rx = wx // 2, ry = wy // 2).

Layout used by the kernels: disparities are indexed by j = max_disp - 1 - d, and the right
image is padded on the left by max_disp - 1 columns, so the right pixel x - d of left pixel x
is column x + j of the padded right image (contiguous in j).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from llvmlite import ir
from numba import njit, prange, types
from numba import uint64 as u64
from numba.extending import intrinsic

from .cost_catalog import CENSUS, COSTS, SAD, SSD, ZNCC, worst_window_cost
from .numba_policy import FASTMATH

__all__ = [
    "float_bits",
    "bits_float",
    "Prepared",
    "prepare",
    "BIG",
    "BIG_KEY",
    "INT_MAX",
    "cost_of_key",
    "pack_mask_for",
    "pad_right",
    "census_codes",
    "zncc_stats",
    "stats_rows",
    "accumulate",
    "add_rows",
    "row_cost",
    "packed_row_keys",
    "fill_col",
    "slide_col",
]

INT_MAX = np.int32(2147483647)
BIG = np.float32(1e30)  # cost of a hypothesis outside the image (finite: sums stay finite)
BIG_KEY = np.int32(BIG.view(np.int32))
FLAT = 1e-6


@intrinsic
def float_bits(typingctx, x):
    """The IEEE bits of a float32 as int32 (a bit cast)."""
    sig = types.int32(types.float32)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(32))

    return sig, codegen


@intrinsic
def bits_float(typingctx, x):
    """The float32 whose IEEE bits are the int32 ``x`` (inverse of :func:`float_bits`)."""
    sig = types.float32(types.int32)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.FloatType())

    return sig, codegen


@intrinsic
def _popcount(typingctx, x):
    sig = types.uint64(types.uint64)

    def codegen(context, builder, signature, args):
        return builder.ctpop(args[0])

    return sig, codegen


def pad_right(right: np.ndarray, max_disp: int) -> np.ndarray:
    """Pad the last axis on the left by ``max_disp - 1`` zeros (the kernels' layout)."""
    pad = max_disp - 1
    out = np.empty(right.shape[:-1] + (right.shape[-1] + pad,), right.dtype)
    out[..., :pad] = 0
    out[..., pad:] = right
    return out


@njit(parallel=True, cache=True)
def _census_kernel(img, rx, ry, out):
    t_n, h, w = img.shape
    for t in range(t_n):
        for y in prange(ry, h - ry):
            for x in range(rx, w - rx):
                c = img[t, y, x]
                code = np.uint64(0)
                for dy in range(-ry, ry + 1):
                    for dx in range(-rx, rx + 1):
                        if dx == 0 and dy == 0:
                            continue
                        code = code << np.uint64(1)
                        if img[t, y + dy, x + dx] < c:
                            code = code | np.uint64(1)
                out[t, y, x] = code
    return out


def census_codes(stack: np.ndarray, wx: int, wy: int) -> np.ndarray:
    """Census codes (uint64, (T, H, W)) of a float32 stack; 0 where the window leaves."""
    out = np.zeros(stack.shape, np.uint64)
    return _census_kernel(np.ascontiguousarray(stack, np.float32), wx // 2, wy // 2, out)


@njit(cache=True)
def stats_rows(img, t0, t1, rx, ry, y0, y1, out_sum, out_inv, row_off):
    """zncc window statistics of rows y0..y1-1 (clipped to the valid rows), frames t0..t1-1.

    out_sum[y - row_off, x] = window sum, out_inv[y - row_off, x] = 1 / sqrt(sum (I - mean)^2)
    or 0 for a flat window; columns whose window leaves the image are left untouched.
    """
    _, h, w = img.shape
    n = (t1 - t0) * (2 * rx + 1) * (2 * ry + 1)
    for y in range(max(y0, ry), min(y1, h - ry)):
        for x in range(rx, w - rx):
            s = 0.0
            s2 = 0.0
            for t in range(t0, t1):
                for yy in range(y - ry, y + ry + 1):
                    for xx in range(x - rx, x + rx + 1):
                        v = np.float64(img[t, yy, xx])
                        s += v
                        s2 += v * v
            var = s2 - s * s / n
            out_sum[y - row_off, x] = s
            out_inv[y - row_off, x] = 1.0 / np.sqrt(var) if var > FLAT * n else 0.0


@njit(parallel=True, cache=True)
def _stats_kernel(img, t0, t1, rx, ry, out_sum, out_inv):
    h = img.shape[1]
    chunk = 8
    for c in prange((h + chunk - 1) // chunk):
        stats_rows(img, t0, t1, rx, ry, c * chunk, min(h, c * chunk + chunk), out_sum, out_inv,
                   0)


def zncc_stats(stack: np.ndarray, wx: int, wy: int):
    """zncc window sums and inverse norms 1/sqrt(sum (I - mean)^2) (0 for flat windows).

    Windows cover (wx, wy) and every frame of ``stack``; returns two float32 (H, W) arrays
    (0 where the window leaves the image). A padded right image gives padded statistics.
    """
    _, h, w = stack.shape
    s = np.zeros((h, w), np.float32)
    inv = np.zeros((h, w), np.float32)
    _stats_kernel(stack, 0, stack.shape[0], wx // 2, wy // 2, s, inv)
    return s, inv


# ---------------------------------------------------------------------------------------------
# Pixel costs accumulated into a (W, ndisp) row buffer
# ---------------------------------------------------------------------------------------------

@njit(cache=True, fastmath=FASTMATH)
def _acc_sad(dst, la, ra, lb, rb, sub, x0, x1):
    nd = dst.shape[1]
    if sub:
        for i in range(x1 - x0):
            x = u64(x0 + i)
            a = la[x]
            b = lb[x]
            for j in range(nd):
                dst[x, j] += abs(a - ra[x + u64(j)]) - abs(b - rb[x + u64(j)])
    else:
        for i in range(x1 - x0):
            x = u64(x0 + i)
            a = la[x]
            for j in range(nd):
                dst[x, j] += abs(a - ra[x + u64(j)])


@njit(cache=True, fastmath=FASTMATH)
def _acc_ssd(dst, la, ra, lb, rb, sub, x0, x1):
    nd = dst.shape[1]
    if sub:
        for i in range(x1 - x0):
            x = u64(x0 + i)
            a = la[x]
            b = lb[x]
            for j in range(nd):
                p = a - ra[x + u64(j)]
                q = b - rb[x + u64(j)]
                dst[x, j] += p * p - q * q
    else:
        for i in range(x1 - x0):
            x = u64(x0 + i)
            a = la[x]
            for j in range(nd):
                p = a - ra[x + u64(j)]
                dst[x, j] += p * p


@njit(cache=True, fastmath=FASTMATH)
def _acc_prod(dst, la, ra, lb, rb, sub, x0, x1):
    nd = dst.shape[1]
    if sub:
        for i in range(x1 - x0):
            x = u64(x0 + i)
            a = la[x]
            b = lb[x]
            for j in range(nd):
                dst[x, j] += a * ra[x + u64(j)] - b * rb[x + u64(j)]
    else:
        for i in range(x1 - x0):
            x = u64(x0 + i)
            a = la[x]
            for j in range(nd):
                dst[x, j] += a * ra[x + u64(j)]


@njit(cache=True, fastmath=FASTMATH)
def _acc_census(dst, la, ra, lb, rb, sub, x0, x1):
    nd = dst.shape[1]
    if sub:
        for i in range(x1 - x0):
            x = u64(x0 + i)
            a = la[x]
            b = lb[x]
            for j in range(nd):
                dst[x, j] += (np.float32(_popcount(a ^ ra[x + u64(j)]))
                              - np.float32(_popcount(b ^ rb[x + u64(j)])))
    else:
        for i in range(x1 - x0):
            x = u64(x0 + i)
            a = la[x]
            for j in range(nd):
                dst[x, j] += np.float32(_popcount(a ^ ra[x + u64(j)]))


@njit(cache=True)
def accumulate(dst, kind, la, ra, lb, rb, ca, cra, cb, crb, sub, x0, x1):
    """dst[x, j] += e(a-rows)[x, j] (- e(b-rows)[x, j] if sub) for x0 <= x < x1.

    la/ra, lb/rb: left rows and padded right rows (float32) of the pixel costs added and
    removed; ca/cra, cb/crb: the same rows as census codes (used for census only).
    """
    if kind == SAD:
        _acc_sad(dst, la, ra, lb, rb, sub, x0, x1)
    elif kind == SSD:
        _acc_ssd(dst, la, ra, lb, rb, sub, x0, x1)
    elif kind == ZNCC:
        _acc_prod(dst, la, ra, lb, rb, sub, x0, x1)
    elif kind == CENSUS:
        _acc_census(dst, ca, cra, cb, crb, sub, x0, x1)
    # a kind without a branch adds nothing: every hypothesis ties, which the registry's
    # brute-force test (tests/test_stereo_registry.py) catches


@njit(cache=True, fastmath=FASTMATH)
def add_rows(dst, a, b, sub, x0, x1):
    """dst[x] += a[x] (- b[x] if sub) for x0 <= x < x1 on (W, ndisp) buffers."""
    nd = dst.shape[1]
    for i in range(x1 - x0):
        x = u64(x0 + i)
        if sub:
            for j in range(nd):
                dst[x, j] += a[x, j] - b[x, j]
        else:
            for j in range(nd):
                dst[x, j] += a[x, j]


@njit(cache=True, inline="always")
def cost_of_key(k, pack_mask):
    """The float32 cost of an order key (inverse of the keys of :func:`row_cost`)."""
    k = k & ~pack_mask
    return bits_float(k if k >= 0 else k ^ 0x7FFFFFFF)


@njit(cache=True, fastmath=FASTMATH)
def _start_window_sums(col, acc, x0, ax):
    """acc[j] = the sum of col[x0 - ax .. x0 + ax - 1, j]: the running window sums of a row
    before its first pixel x0 (which adds col[x0 + ax] and drops col[x0 - ax])."""
    for j in range(col.shape[1]):
        acc[j] = 0.0
    for i in range(2 * ax):
        xs = u64(x0 - ax + i)
        for j in range(col.shape[1]):
            acc[j] += col[xs, j]


@njit(cache=True, inline="always")
def _window_key(s, j, jlo, nd, pack_mask):
    """The order key of window cost s at column j (BIG_KEY where j < jlo: d > x - rx), with
    d's low bits where pack_mask is set (see :func:`row_cost`)."""
    k = float_bits(s)
    k = k if k >= 0 else k ^ 0x7FFFFFFF
    k = k | ((nd - 1 - j) & pack_mask)
    return k if j >= jlo else BIG_KEY


@njit(cache=True, fastmath=FASTMATH)
def row_cost(col, acc, keys, x0, x1, rx, ax, max_disp, kind, pack_mask, sl, il, sr, ir, n_inv):
    """Window costs of one row as order keys, keys[x, j] for x0 <= x < x1.

    A key is an int32 that sorts like the float32 cost (its IEEE bits, sign-folded), so
    the winner is an integer min; BIG_KEY (the key of BIG) where d > x - rx.
    col: (W, ndisp) column sums (over the window's rows and frames) of the pixel costs;
    ax: horizontal aggregation radius (rx, or 0 for census); acc: (ndisp,) scratch.
    pack_mask: 0, or (when the costs are exact integers with that many spare low mantissa
    bits) a mask 2^b - 1 >= ndisp - 1: the keys then carry d - min_disp in their low bits,
    so one min gives both the cost and the smallest such d. :func:`cost_of_key` inverts.
    sl/il, sr/ir: zncc window sums and inverse norms of this row (left, padded right).
    """
    nd = col.shape[1]
    _start_window_sums(col, acc, x0, ax)
    for i in range(x1 - x0):
        x = x0 + i
        xi = u64(x)
        xa = u64(x + ax)
        xb = u64(x - ax)
        jlo = max_disp - 1 - (x - rx)
        if kind == ZNCC:
            a = np.float32(sl[xi] * n_inv)
            b = il[xi]
            for j in range(nd):
                s = acc[j] + col[xa, j]
                acc[j] = s - col[xb, j]
                c = np.float32(1.0) - (s - a * sr[xi + u64(j)]) * b * ir[xi + u64(j)]
                keys[xi, j] = _window_key(c, j, jlo, nd, 0)
        else:
            for j in range(nd):
                s = acc[j] + col[xa, j]
                acc[j] = s - col[xb, j]
                keys[xi, j] = _window_key(s, j, jlo, nd, pack_mask)


@njit(cache=True, fastmath=FASTMATH)
def packed_row_keys(col, acc, keys, x0, x1, rx, ax, max_disp, pack_mask, best, min_r):
    """:func:`row_cost`'s keys of a row whose keys carry d (pack_mask != 0: SAD, SSD or census
    of exact integer costs), and in the same pass each pixel's smallest key, best[x] (its
    winner, x0 <= x < x1), and the right view's: min_r[x + j] = min(min_r[x + j], keys[x, j])
    (the running minimum :func:`stereo.winner.wta_row` takes, from the keys still in
    registers)."""
    nd = col.shape[1]
    _start_window_sums(col, acc, x0, ax)
    for i in range(x1 - x0):
        x = x0 + i
        xi = u64(x)
        xa = u64(x + ax)
        xb = u64(x - ax)
        jlo = max_disp - 1 - (x - rx)
        low = INT_MAX
        for j in range(nd):
            s = acc[j] + col[xa, j]
            acc[j] = s - col[xb, j]
            k = _window_key(s, j, jlo, nd, pack_mask)
            keys[xi, j] = k
            low = min(low, k)
            r = xi + u64(j)
            min_r[r] = min(min_r[r], k)
        best[xi] = low


@njit(cache=True)
def fill_col(col, kind, left, rightp, cl, crp, y_lo, y_hi, x0, x1):
    """col = sum over frames and rows y_lo..y_hi-1 of the pixel costs (x0 <= x < x1)."""
    t_n = left.shape[0]
    col[:, :] = 0.0
    for y in range(y_lo, y_hi):
        for t in range(t_n):
            accumulate(col, kind, left[t, y], rightp[t, y], left[t, y], rightp[t, y],
                       cl[t, y], crp[t, y], cl[t, y], crp[t, y], False, x0, x1)


@njit(cache=True)
def slide_col(col, kind, left, rightp, cl, crp, y_in, y_out, x0, x1):
    """col += costs of row y_in - costs of row y_out, over every frame (x0 <= x < x1)."""
    t_n = left.shape[0]
    t = 0
    if kind == SAD:  # three frames a pass: col's row is read and written once for them
        while t + 3 <= t_n:
            _slide_sad3(col, left, rightp, t, y_in, y_out, x0, x1)
            t += 3
    while t < t_n:
        accumulate(col, kind, left[t, y_in], rightp[t, y_in], left[t, y_out],
                   rightp[t, y_out], cl[t, y_in], crp[t, y_in], cl[t, y_out], crp[t, y_out],
                   True, x0, x1)
        t += 1


@njit(cache=True, fastmath=FASTMATH)
def _slide_sad3(dst, left, rightp, t, y_in, y_out, x0, x1):
    """dst += SAD of row y_in - SAD of row y_out over frames t, t + 1, t + 2 (x0 <= x < x1):
    three :func:`_acc_sad` passes in one, adding in their order (the same float32 sums)."""
    nd = dst.shape[1]
    la0, ra0, lb0, rb0 = left[t, y_in], rightp[t, y_in], left[t, y_out], rightp[t, y_out]
    la1, ra1 = left[t + 1, y_in], rightp[t + 1, y_in]
    lb1, rb1 = left[t + 1, y_out], rightp[t + 1, y_out]
    la2, ra2 = left[t + 2, y_in], rightp[t + 2, y_in]
    lb2, rb2 = left[t + 2, y_out], rightp[t + 2, y_out]
    for i in range(x1 - x0):
        x = u64(x0 + i)
        a0, b0, a1, b1, a2, b2 = la0[x], lb0[x], la1[x], lb1[x], la2[x], lb2[x]
        for j in range(nd):
            k = x + u64(j)
            c = dst[x, j] + (abs(a0 - ra0[k]) - abs(b0 - rb0[k]))
            c += abs(a1 - ra1[k]) - abs(b1 - rb1[k])
            dst[x, j] = c + (abs(a2 - ra2[k]) - abs(b2 - rb2[k]))


@dataclass(frozen=True)
class Prepared:
    """Kernel inputs of a :class:`~stereo.validation.Problem` (see the module docstring).

    left (T, H, W) and right_p (T, H, W + max_disp - 1) float32 grey levels; census codes
    codes_l / codes_rp (uint64, same shapes; (T, H, 1) placeholders for other costs); zncc
    statistics zsl, zil (H, W) and zsr, zir (H, W + max_disp - 1) ((H, 1) placeholders).
    rx, ry: border radii; ax, ay: aggregation radii; n_inv: 1 / pixels per window;
    pack_mask: see :func:`row_cost` (0 unless the costs are exact integers with room).
    """

    left: np.ndarray
    right_p: np.ndarray
    codes_l: np.ndarray
    codes_rp: np.ndarray
    zsl: np.ndarray
    zil: np.ndarray
    zsr: np.ndarray
    zir: np.ndarray
    kind: int
    ndisp: int
    max_disp: int
    rx: int
    ry: int
    ax: int
    ay: int
    n_inv: float
    pack_mask: int


def pack_mask_for(pb) -> int:
    """Mask of the low key bits that can carry d - min_disp exactly (0: none)."""
    if not pb.integral or pb.ndisp < 2:
        return 0
    worst = worst_window_cost(pb)
    if worst is None:
        return 0
    bits = (pb.ndisp - 1).bit_length()
    # an integer below 2^(e+1) has 23 - e zero bits at the end of its float32 mantissa
    if max(worst, 1).bit_length() - 1 <= 23 - bits:
        return (1 << bits) - 1
    return 0


def prepare(pb, *, stats=True) -> Prepared:
    """Pad, census codes (costs that need them) and zncc window statistics (costs that need
    them, unless ``stats`` is False) of a validated problem."""
    t_n, h, _ = pb.left.shape
    spec = COSTS[pb.cost]
    rx, ry = pb.wx // 2, pb.wy // 2
    right_p = pad_right(pb.right, pb.max_disp)
    if spec.needs_census:
        codes_l = census_codes(pb.left, pb.wx, pb.wy)
        codes_rp = pad_right(census_codes(pb.right, pb.wx, pb.wy), pb.max_disp)
        ax = ay = 0
    else:
        codes_l = codes_rp = np.zeros((t_n, h, 1), np.uint64)
        ax, ay = rx, ry
    if spec.needs_stats and stats:
        zsl, zil = zncc_stats(pb.left, pb.wx, pb.wy)
        zsr, zir = zncc_stats(right_p, pb.wx, pb.wy)
    else:
        zsl = zil = zsr = zir = np.zeros((h, 1), np.float32)
    return Prepared(pb.left, right_p, codes_l, codes_rp, zsl, zil, zsr, zir, spec.kind,
                    pb.ndisp, pb.max_disp, rx, ry, ax, ay, 1.0 / (pb.wx * pb.wy * pb.wt),
                    pack_mask_for(pb))
