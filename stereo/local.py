"""Local (window) stereo and space-time stereo: cost, box aggregation, winner, refinement.

Spatial stereo is space-time stereo with one frame: :func:`block_match` and
:func:`spacetime_match` run the same kernel. Rows are processed in blocks in parallel; in a
block the per-disparity column sums slide down one row at a time and the window sums slide
along the row, so the work per pixel and disparity does not depend on the window size.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

from .cost_catalog import COSTS
from .costs import (
    accumulate,
    add_rows,
    fill_col,
    prepare,
    slide_col,
    stats_rows,
)
from .numba_policy import kernel_running, load_aware_threads
from .sharing import take_rows
from .validation import check_number, check_problem
from .winner import row_buffers, row_disparities, subpixel_mode

__all__ = ["block_match", "spacetime_match", "spacetime_sequence"]


@njit(parallel=True, cache=True, nogil=True)
def _local_kernel(left, right_p, cl, crp, zsl, zil, zsr, zir, kind, nd, max_disp, rx, ry, ax,
                  ay, n_inv, pack, sub_mode, uniq, lr, tol, nblocks, workers, out):
    _, h, w = left.shape
    rows = h - 2 * ry
    per = (rows + nblocks - 1) // nblocks
    taken = np.zeros(1, np.int64)
    for _ in prange(workers):  # each thread takes the next block (stereo.sharing)
        col = np.zeros((w, nd), np.float32)
        keys = np.empty((w, nd), np.int32)
        acc = np.empty(nd, np.float32)
        min_r, arg_r, dl, dsub = row_buffers(w, nd)
        while True:
            y0, y1 = take_rows(taken, ry, h - ry, per)
            if y0 >= y1:
                break
            fill_col(col, kind, left, right_p, cl, crp, y0 - ay, y0 + ay + 1, 0, w)
            for y in range(y0, y1):
                if y > y0:
                    slide_col(col, kind, left, right_p, cl, crp, y + ay, y - ay - 1, 0, w)
                row_disparities(col, acc, keys, rx, w - rx, rx, ax, max_disp, kind, pack,
                                zsl[y], zil[y], zsr[y], zir[y], n_inv, sub_mode, uniq, lr, tol,
                                dl, dsub, min_r, arg_r, out[y])
    return out


def _blocks(rows: int) -> int:
    return max(1, min(rows, max(4 * numba.get_num_threads(), rows // 32)))


def _options(pb, lr_check, lr_tolerance, subpixel, uniqueness_ratio, engine):
    tol = check_number(lr_tolerance, "lr_tolerance", low=0.0, engine=engine)
    uniq = check_number(uniqueness_ratio, "uniqueness_ratio", low=0.0, engine=engine,
                        allow_none=True)
    return (bool(lr_check), tol, subpixel_mode(subpixel, pb.cost, engine),
            -1.0 if uniq is None else uniq)


def _run_local(pb, lr, tol, sub, uniq):
    p = prepare(pb)
    h, w = pb.shape
    out = np.full((h, w), np.nan, np.float32)
    nblocks = _blocks(h - 2 * p.ry)
    with load_aware_threads(follow_load=False) as workers, kernel_running():
        _local_kernel(p.left, p.right_p, p.codes_l, p.codes_rp, p.zsl, p.zil, p.zsr, p.zir,
                      p.kind, p.ndisp, p.max_disp, p.rx, p.ry, p.ax, p.ay, p.n_inv, p.pack_mask,
                      sub, uniq, lr, tol, nblocks, workers, out)
    return out


def block_match(left, right, max_disp, window=(5, 5), *, min_disp=0, cost="sad",
                lr_check=True, lr_tolerance=1.0, subpixel=True, uniqueness_ratio=None):
    """Window stereo (winner-take-all) on a rectified pair; left view is the reference.

    Parameters
    ----------
    left, right : ndarray, (H, W)
        float32 (or float64) in [0, 1], or uint8; same shape and dtype.
    max_disp : int
        One past the largest disparity: d = min_disp .. max_disp - 1 are searched
        (OpenCV's minDisparity + numDisparities; Middlebury's ndisp when min_disp = 0).
    window : (wx, wy)
        Odd window size in pixels (the paper: 5 x 5).
    min_disp : int
        Smallest disparity searched (>= 0).
    cost : {"sad", "ssd", "zncc", "census"}
        Matching cost (see :mod:`stereo.cost_catalog`); "sad" is the paper's.
    lr_check : bool
        Keep x only where |d_L(x) - d_R(x - d_L(x))| <= lr_tolerance (integer winners of
        both views from the same costs).
    lr_tolerance : float
        0 is the paper's exact equality.
    subpixel : bool or {"parabola", "equiangular"}
        True: equiangular fit for sad/census, parabola for ssd/zncc.
    uniqueness_ratio : float or None
        Reject a pixel when some d with |d - d*| > 1 costs <= C(d*) * (1 + ratio)
        (OpenCV's uniquenessRatio / 100).

    Returns
    -------
    ndarray, float32 (H, W)
        Left disparity in pixels (x_left - x_right), NaN where invalid: where the window
        leaves the image (rx = wx // 2 columns, ry rows at the border), where no disparity
        keeps the right window inside the image (x - min_disp - rx < 0), or where a check
        fails. Only disparities d <= x - rx are considered at column x.

    Examples
    --------
    >>> d = block_match(left, right, 64, window=(5, 5))  # doctest: +SKIP
    """
    engine = "block_match"
    pb = check_problem(left, right, max_disp, window, min_disp=min_disp, cost=cost,
                       spatial_only=True, engine=engine)
    return _run_local(pb, *_options(pb, lr_check, lr_tolerance, subpixel, uniqueness_ratio,
                                    engine))


def spacetime_match(left, right, max_disp, window=(5, 3, None), *, min_disp=0, cost="sad",
                    lr_check=True, lr_tolerance=1.0, subpixel=True, uniqueness_ratio=None):
    """Space-time stereo: windows of (wx, wy) pixels by wt frames of a (T, H, W) stack.

    The same pipeline as :func:`block_match` (same options and border rule), with costs
    summed over the frames 0 .. wt - 1 of the stacks (zncc normalises over the whole
    spatio-temporal window; census sums the per-frame Hamming distances).

    Parameters
    ----------
    left, right : ndarray, (T, H, W) (or (H, W) for T = 1)
    window : (wx, wy, wt)
        wt frames, the FIRST wt of the stack (None: all T). The paper: 5 x 3 x w_t.

    Returns
    -------
    ndarray, float32 (H, W)
        Left disparity (NaN = invalid) for the scene as seen over those frames.
    """
    engine = "spacetime_match"
    pb = check_problem(left, right, max_disp, window, min_disp=min_disp, cost=cost,
                       engine=engine)
    return _run_local(pb, *_options(pb, lr_check, lr_tolerance, subpixel, uniqueness_ratio,
                                    engine))


# ---------------------------------------------------------------------------------------------
# Sliding temporal window over a sequence
# ---------------------------------------------------------------------------------------------

@njit(parallel=True, cache=True, nogil=True)
def _sequence_kernel(left, right_p, cl, crp, kind, stats, nd, max_disp, rx, ry, ax, ay, wt,
                     n_inv, pack, sub_mode, uniq, lr, tol, strip, workers, out):
    n_f, h, w = left.shape
    taken = np.zeros(1, np.int64)
    for _ in prange(workers):  # each thread takes the next strip (stereo.sharing)
        # temporal running sums of the pixel costs of a strip's rows
        e = np.empty((strip + 2 * ay, w, nd), np.float32)
        col = np.zeros((w, nd), np.float32)
        keys = np.empty((w, nd), np.int32)
        acc = np.empty(nd, np.float32)
        min_r, arg_r, dl, dsub = row_buffers(w, nd)
        zw = w if stats else 1  # the cost needs window statistics (CostSpec.needs_stats)
        zwp = right_p.shape[2] if stats else 1
        zsl = np.zeros((strip, zw), np.float32)
        zil = np.zeros((strip, zw), np.float32)
        zsr = np.zeros((strip, zwp), np.float32)
        zir = np.zeros((strip, zwp), np.float32)
        while True:
            y0, y1 = take_rows(taken, ry, h - ry, strip)
            if y0 >= y1:
                break
            _strip_frames(left, right_p, cl, crp, kind, stats, max_disp, rx, ry, ax, ay, wt,
                          n_inv, pack, sub_mode, uniq, lr, tol, y0, y1, e, col, keys, acc,
                          min_r, arg_r, dl, dsub, zsl, zil, zsr, zir, out)
    return out


@njit(cache=True, nogil=True)
def _strip_frames(left, right_p, cl, crp, kind, stats, max_disp, rx, ry, ax, ay, wt, n_inv,
                  pack, sub_mode, uniq, lr, tol, y0, y1, e, col, keys, acc, min_r, arg_r, dl,
                  dsub, zsl, zil, zsr, zir, out):
    """Every frame's maps of rows y0..y1-1 (one strip of :func:`_sequence_kernel`; the arrays
    the strip's scratch)."""
    n_f, _, w = left.shape
    r0 = y0 - ay
    n_r = y1 + ay - r0
    e[:n_r] = 0.0
    for f in range(n_f):
        if 0 < f < wt:  # frames 0..wt-1 share the first window
            for y in range(y0, y1):
                out[f, y, :] = out[0, y, :]
            continue
        t0 = 0 if f == 0 else f - wt + 1
        for r in range(n_r):
            y = r0 + r
            if f == 0:
                for t in range(wt):
                    accumulate(e[r], kind, left[t, y], right_p[t, y], left[t, y],
                               right_p[t, y], cl[t, y], crp[t, y], cl[t, y], crp[t, y],
                               False, 0, w)
            else:
                o = f - wt
                accumulate(e[r], kind, left[f, y], right_p[f, y], left[o, y],
                           right_p[o, y], cl[f, y], crp[f, y], cl[o, y], crp[o, y], True,
                           0, w)
        if stats:
            stats_rows(left, t0, t0 + wt, rx, ry, y0, y1, zsl, zil, y0)
            stats_rows(right_p, t0, t0 + wt, rx, ry, y0, y1, zsr, zir, y0)
        col[:, :] = 0.0
        for r in range(2 * ay + 1):
            add_rows(col, e[r], e[r], False, 0, w)
        for y in range(y0, y1):
            if y > y0:
                add_rows(col, e[y + ay - r0], e[y - ay - 1 - r0], True, 0, w)
            row_disparities(col, acc, keys, rx, w - rx, rx, ax, max_disp, kind, pack,
                            zsl[y - y0], zil[y - y0], zsr[y - y0], zir[y - y0], n_inv, sub_mode,
                            uniq, lr, tol, dl, dsub, min_r, arg_r, out[f, y])
    return out


def spacetime_sequence(left_seq, right_seq, max_disp, window=(5, 3, 3), *, min_disp=0,
                       cost="sad", lr_check=True, lr_tolerance=1.0, subpixel=True,
                       uniqueness_ratio=None):
    """One space-time disparity map per frame of a sequence, over a sliding window.

    Frame f is matched over its trailing window, frames f - wt + 1 .. f; the first frames
    (f < wt - 1) use the first window, frames 0 .. wt - 1, so map f equals
    ``spacetime_match(left_seq[s:s + wt], right_seq[s:s + wt], ...)`` with
    s = max(0, f - wt + 1). Consecutive windows share work: per row strip the kernel keeps
    the temporal sum of the pixel costs and adds the entering frame and subtracts the
    leaving one, so a frame costs about the same for any wt.

    Parameters
    ----------
    left_seq, right_seq : ndarray, (F, H, W)
    window : (wx, wy, wt)
        wt <= F frames per window.
    Other parameters as in :func:`spacetime_match`.

    Returns
    -------
    ndarray, float32 (F, H, W)
        Left disparity of each frame, NaN where invalid.
    """
    engine = "spacetime_sequence"
    if not isinstance(window, (tuple, list)) or len(window) != 3 or window[2] is None:
        raise ValueError(f"{engine}: window must be (wx, wy, wt) with wt frames per window, "
                         f"got {window!r}")
    if isinstance(left_seq, np.ndarray) and left_seq.ndim != 3:
        raise ValueError(f"{engine}: sequences must be (F, H, W) stacks, got shape "
                         f"{left_seq.shape}")
    pb = check_problem(left_seq, right_seq, max_disp, window, min_disp=min_disp, cost=cost,
                       all_frames=True, engine=engine)
    n_f = pb.left.shape[0]
    lr, tol, sub, uniq = _options(pb, lr_check, lr_tolerance, subpixel, uniqueness_ratio,
                                  engine)
    p = prepare(pb, stats=False)
    h, w = pb.shape
    strip = int(np.clip(1.5e6 / (4.0 * w * p.ndisp) - 2 * p.ay, 4, 32))
    strip = max(1, min(strip, -(-(h - 2 * p.ry) // (2 * numba.get_num_threads()))))
    out = np.full((n_f, h, w), np.nan, np.float32)
    with load_aware_threads(follow_load=False) as workers, kernel_running():
        _sequence_kernel(p.left, p.right_p, p.codes_l, p.codes_rp, p.kind,
                         COSTS[pb.cost].needs_stats, p.ndisp, p.max_disp, p.rx, p.ry, p.ax,
                         p.ay, pb.wt, p.n_inv, p.pack_mask, sub, uniq, lr, tol, strip, workers,
                         out)
    return out
