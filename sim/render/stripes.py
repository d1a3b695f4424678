"""The projector-defocus lookup of stripe patterns: patterns whose rows are all alike (SNB, Gray,
XOR, De Bruijn, phase shift), so that every defocus level is one row per pattern.

:func:`~sim.render.renderer.projector_defocus` blurs each pattern into levels of projector CoC
on a grid :data:`~sim.render.optics.SMOOTH_UPSAMPLE` times finer and looks each level up over
the whole image: for stripes that is tens of MB per level read at random, and the sample
coordinates computed once per level. Here a level is its row alone (``profiles``: a few KB,
in cache), and one pass per view computes each sample's projector coordinates once and blends
the two levels around each pixel's projector depth. The numbers are those of the per-level
lookup bit for bit (``tests/test_lens_kernels.py``): the same rows (:func:`stripe_levels` blurs a
strip of rows exactly as :func:`~sim.render.lens.blur_images` does for an image whose rows
are alike), the same bilinear arithmetic (its two rows are equal), each level's mean rounded
to float32 and blended in float32 as the per-level sums are.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sim.render import lens
from sim.render.optics import BLOCK, TIE_BREAK_PX, cell_jitter, jittered_offset, plane_coords
from sim.render.transport import LightTransport, sample_offsets

__all__ = ["rows_alike", "stripe_levels", "stripe_defocus"]

_MAP_COEFS = 12  # of a triangle's camera -> projector map that plane_coords reads


def rows_alike(pats: np.ndarray) -> bool:
    """Whether every pattern of ``pats`` (T, Hp, Wp) has all its rows equal to its first, on
    a projector tall enough that a blur of it takes :func:`~sim.render.lens.blur_images`'
    strip of rows."""
    return pats.shape[1] > lens.STRIP_ROWS and bool((pats == pats[:, :1]).all())


def _strip_blur(rows: np.ndarray, diameter: float, psf: float) -> np.ndarray:
    """float32 (T, W): :func:`~sim.render.lens.blur_images` of images whose rows are all
    ``rows`` (T, W), one row each (the strip of rows that function blurs, tap for tap)."""
    import cv2

    k = lens.disk_kernel(diameter)
    if k.shape == (1, 1) and psf <= 0:
        return rows
    out = np.empty(rows.shape, np.float32)
    for i, row in enumerate(rows):
        strip = np.ascontiguousarray(np.broadcast_to(row, (lens.STRIP_ROWS, len(row))))
        blurred = lens._blur_one(cv2, strip, k, psf)
        out[i] = lens._non_negative(blurred)[lens.STRIP_ROWS // 2]
    return out


def stripe_levels(pats: np.ndarray, levels: np.ndarray, plens, up: int) -> tuple:
    """(profiles float32 (K, T, up * Wp), sharp uint8 (K,)) of stripe patterns ``pats``
    (T, Hp, Wp) at the defocus ``levels`` (K,) (CoC diameters, projector px) of a projector
    lens ``plens``: level j's row of each pattern on the fine grid (the patterns upsampled,
    through the lens PSF, then its disk), or, where ``sharp[j]`` (a disk inside one fine pixel
    and no PSF), the patterns' own rows (the first Wp values), looked up nearest."""
    fine_src = np.repeat(np.asarray(pats[:, 0, :], np.float32), up, axis=1)
    fine_psf = _strip_blur(fine_src, 0.0, up * plens.psf_px)
    profiles = np.zeros((len(levels), len(pats), fine_src.shape[1]), np.float32)
    sharp = np.zeros(len(levels), np.uint8)
    for j, d in enumerate(levels):
        k = lens.disk_kernel(up * d)
        if k.shape == (1, 1) and fine_psf is fine_src:
            sharp[j] = 1
            profiles[j, :, :pats.shape[2]] = pats[:, 0, :]
        else:
            profiles[j] = fine_psf if k.max() == 1.0 else _strip_blur(fine_psf, up * d, 0.0)
    return profiles, sharp


def stripe_defocus(transport: LightTransport, profiles: np.ndarray, sharp: np.ndarray,
                   up: int, k: np.ndarray, t: np.ndarray) -> np.ndarray:
    """float32 (T, H, W) radiance of one view's ``transport`` under the stripe levels of
    :func:`stripe_levels`, each pixel blending level k and k + 1 with weights 1 - t and t
    (:func:`~sim.render.lens.level_weights`: int (H, W), float32 (H, W))."""
    h, w = transport.shape
    n_t = profiles.shape[1]
    kk = np.ascontiguousarray(np.minimum(k.reshape(-1), len(profiles) - 1), np.int64)
    tt = np.ascontiguousarray(t.reshape(-1), np.float32)
    wa = (np.float32(1.0) - tt).astype(np.float32)  # lens.level_weight of level k
    out = np.empty((n_t, h * w), np.float32)
    _stripe_kernel(transport.n_sub, w, transport.tables, profiles, sharp, int(up), kk, wa, tt,
                   out)
    return out.reshape(n_t, h, w)


@numba.njit(inline="always", error_model="numpy")
def _place(col, row, inside, pw, ph, up):  # pragma: no cover - numba
    """Where a sample at projector (col, row) reads every level: (the left fine column, the
    fractions along the fine columns and rows of :func:`~sim.render.optics.fine_bilinear`:
    the same arithmetic, and the projector column of
    :func:`~sim.render.optics.nearest_pixel`)."""
    fw, fh = up * pw, up * ph
    c = min(max(up * col + (up - 1) * 0.5, 0.0), fw - 1.0)
    r = min(max(up * row + (up - 1) * 0.5, 0.0), fh - 1.0)
    c0 = min(math.floor(c), fw - 2.0) if fw > 1 else 0.0
    r0 = min(math.floor(r), fh - 2.0) if fh > 1 else 0.0
    ncol = min(max(math.floor(col + 0.5 + TIE_BREAK_PX) if inside else 0.0, 0.0), pw - 1)
    return int(c0), c - c0, r - r0, int(ncol)


@numba.njit(inline="always", error_model="numpy")
def _fine_value(flat, at, i, fc, fr, dc):  # pragma: no cover - numba
    """A level's fine row (``flat`` from ``at``) at a sample of :func:`_place` (left column
    ``i``, fractions ``fc`` / ``fr``), interpolated as :func:`~sim.render.optics.bilinear`
    does: the same arithmetic, its bottom row equal to its top."""
    top = flat[at + i] * (1.0 - fc) + flat[at + i + dc] * fc
    return top * (1.0 - fr) + top * fr


@numba.njit(inline="always", error_model="numpy")
def _level_sum(prof, is_sharp, idx, fcs, frs, ncols, ws, ns, dc,
               traced):  # pragma: no cover - numba
    """Sum over samples s of ws[s] * the level's pattern at sample s (float64, in order): the
    nearest projector pixel's value (a traced sample's product in float32, as the lookup's
    float32 weights give it), or the fine row interpolated (:func:`_fine_value`)."""
    a = 0.0
    for s in range(ns):
        if is_sharp and traced:
            a += np.float32(ws[s]) * prof[ncols[s]]
        elif is_sharp:
            a += ws[s] * prof[ncols[s]]
        elif ws[s] != 0.0:
            a += ws[s] * _fine_value(prof, 0, idx[s], fcs[s], frs[s], dc)
    return a


@numba.njit(inline="always", error_model="numpy")
def _blend(profiles, sharp, level, wa, wb, idx, fcs, frs, ncols, ws, ns, dc, traced, out,
           i):  # pragma: no cover - numba
    """out[t, i] = float32(level's mean * wa) + float32(level + 1's mean * wb) for every
    pattern t, each mean rounded to float32 (``traced``: a traced pixel's, whose sums are
    divided by the samples, not multiplied by 1 / samples, as the lookup does)."""
    nxt = min(level + 1, profiles.shape[0] - 1)
    inv = 1.0 / ns
    for t in range(profiles.shape[1]):
        v = np.float32(0.0)
        if wa != 0.0:
            a = _level_sum(profiles[level, t], sharp[level], idx, fcs, frs, ncols, ws, ns, dc,
                           traced)
            v = np.float32(np.float32(a / ns if traced else a * inv) * wa)
        if wb != 0.0:
            b = _level_sum(profiles[nxt, t], sharp[nxt], idx, fcs, frs, ncols, ws, ns, dc,
                           traced)
            v = np.float32(v + np.float32(np.float32(b / ns if traced else b * inv) * wb))
        out[t, i] = v


@numba.njit(inline="always", error_model="numpy")
def _add_level(flat, rows, t_off, sharp, any_sharp, idx, fcs, frs, ncols, ws, dc, n,
               sums):  # pragma: no cover - numba
    """sums[j] += ws[j] * pixel j's level (its row rows[j] + t_off of ``flat``) at one sample
    of each of the n pixels of a block: nearest where ``sharp[j]``, else the fine row
    interpolated (:func:`_fine_value`)."""
    if any_sharp:
        for j in range(n):
            at = rows[j] + t_off
            v = _fine_value(flat, at, idx[j], fcs[j], frs[j], dc)
            sums[j] += ws[j] * (flat[at + ncols[j]] if sharp[j] else v)
    else:  # no select: the loop vectorises (gathers)
        for j in range(n):
            sums[j] += ws[j] * _fine_value(flat, rows[j] + t_off, idx[j], fcs[j], frs[j], dc)


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _stripe_kernel(n_sub, width, tables, profiles, sharp, up, kk, wa, wb,
                   out):  # pragma: no cover - numba
    """Radiance (T, N): every pixel of the lookup tables (plane pixels through their
    triangle's map, seam pixels through each sample's triangle, traced pixels from their
    stored samples, as :func:`sim.render.transport._lookup_kernel`) under its two levels."""
    tri, scale, coef, proj, seam = tables.tri, tables.scale, tables.coef, tables.proj, tables.seam
    seam_tri, seam_scale, sel = tables.seam_tri, tables.seam_scale, tables.sel
    s_idx, s_w, s_col, s_row = tables.s_idx, tables.s_w, tables.s_col, tables.s_row
    key = tables.jitter_key[0]
    ns = n_sub * n_sub
    off_x, off_y = sample_offsets(n_sub)
    pf, pw, ph = proj[0], proj[1], proj[2]
    height = tri.shape[0] // width
    n_t = out.shape[0]
    dc = 1 if up * pw > 1 else 0
    n_l, fw = profiles.shape[0], profiles.shape[2]
    flat = profiles.reshape(-1)
    any_sharp = False
    for j in range(n_l):
        any_sharp |= sharp[j] != 0
    inv_s = 1.0 / ns
    for y in numba.prange(height):  # plane pixels in blocks, pixels innermost (vectorised)
        g = np.empty((_MAP_COEFS + 1, BLOCK))
        ws, fcs, frs = np.empty((ns, BLOCK)), np.empty((ns, BLOCK)), np.empty((ns, BLOCK))
        idx, ncols = np.empty((ns, BLOCK), np.int64), np.empty((ns, BLOCK), np.int64)
        row_a, row_b = np.empty(BLOCK, np.int64), np.empty(BLOCK, np.int64)
        sharp_a, sharp_b = np.empty(BLOCK, np.bool_), np.empty(BLOCK, np.bool_)
        sum_a, sum_b = np.empty(BLOCK), np.empty(BLOCK)
        yf = float(y)
        for x0 in range(0, width, BLOCK):
            n = min(BLOCK, width - x0)
            i0 = y * width + x0
            for j in range(n):  # gathers; pixels without a triangle get weight 0 (dark)
                k = tri[i0 + j]
                kc = max(k, 0)
                for m in range(_MAP_COEFS):
                    g[m, j] = coef[kc, m]
                g[_MAP_COEFS, j] = scale[i0 + j] if k >= 0 else 0.0
                la = kk[i0 + j]
                lb = min(la + 1, n_l - 1)
                sharp_a[j], sharp_b[j] = sharp[la] != 0, sharp[lb] != 0
                row_a[j], row_b[j] = la * n_t * fw, lb * n_t * fw
            for s in range(ns):
                ox, oy = off_x[s], off_y[s]
                for j in range(n):
                    q = (g[0, j], g[1, j], g[2, j], g[3, j], g[4, j], g[5, j], g[6, j], g[7, j],
                         g[8, j], g[9, j], g[10, j], g[11, j])
                    jx, jy = cell_jitter(key, i0 + j, s)
                    c, r, inside, ws[s, j] = plane_coords(
                        q, float(x0 + j) + jittered_offset(ox, jx, n_sub),
                        yf + jittered_offset(oy, jy, n_sub), g[_MAP_COEFS, j], pf, pw, ph)
                    idx[s, j], fcs[s, j], frs[s, j], ncols[s, j] = _place(c, r, inside, pw,
                                                                          ph, up)
            # a level that no pixel of the block weighs adds 0 (the lookup's skipped level)
            need_a = need_b = False
            for j in range(n):
                need_a |= wa[i0 + j] != 0.0
                need_b |= wb[i0 + j] != 0.0
            for t in range(n_t):
                for j in range(n):
                    sum_a[j] = 0.0
                    sum_b[j] = 0.0
                for s in range(ns):  # a weight-0 sample adds 0: the lookup's skip
                    if need_a:
                        _add_level(flat, row_a, t * fw, sharp_a, any_sharp, idx[s], fcs[s],
                                   frs[s], ncols[s], ws[s], dc, n, sum_a)
                    if need_b:
                        _add_level(flat, row_b, t * fw, sharp_b, any_sharp, idx[s], fcs[s],
                                   frs[s], ncols[s], ws[s], dc, n, sum_b)
                for j in range(n):
                    v = np.float32(np.float32(sum_a[j] * inv_s) * wa[i0 + j])
                    out[t, i0 + j] = np.float32(v + np.float32(np.float32(sum_b[j] * inv_s)
                                                               * wb[i0 + j]))
    for j in numba.prange(seam.shape[0]):
        fcs, frs, ws = np.empty(ns), np.empty(ns), np.empty(ns)
        idx, ncols = np.empty(ns, np.int64), np.empty(ns, np.int64)
        i = seam[j]
        y = i // width
        x = i - y * width
        for s in range(ns):
            jx, jy = cell_jitter(key, i, s)
            c, r, inside, ws[s] = plane_coords(coef[seam_tri[s, j]],
                                               x + jittered_offset(off_x[s], jx, n_sub),
                                               y + jittered_offset(off_y[s], jy, n_sub),
                                               np.float64(seam_scale[s, j]), pf, pw, ph)
            idx[s], fcs[s], frs[s], ncols[s] = _place(c, r, inside, pw, ph, up)
        _blend(profiles, sharp, kk[i], wa[i], wb[i], idx, fcs, frs, ncols, ws, ns, dc, False,
               out, i)
    n_s = s_idx.shape[0]
    for j in numba.prange(sel.shape[0]):
        fcs, frs, ws = np.empty(n_s), np.empty(n_s), np.empty(n_s)
        idx, ncols = np.empty(n_s, np.int64), np.empty(n_s, np.int64)
        i = sel[j]
        for s in range(n_s):
            ws[s] = s_w[s, j]
            idx[s], fcs[s], frs[s], _ = _place(np.float64(s_col[s, j]),
                                               np.float64(s_row[s, j]), False, pw, ph, up)
            ncols[s] = s_idx[s, j] % int(pw)  # its own nearest pixel
        _blend(profiles, sharp, kk[i], wa[i], wb[i], idx, fcs, frs, ncols, ws, n_s, dc, True,
               out, i)
