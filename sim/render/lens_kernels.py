"""The per-pixel arithmetic of :mod:`sim.render.lens` in one pass each (numba): a point's
projector depth, its CoC, its pair of defocus levels, the blur of a sub-pixel CoC. Each does
the operations of its formula in the order written there, in the same precision, so that it
gives the numbers numpy gives for that formula (tested against numpy, bit for bit, except
where numpy's matrix products fuse multiply-adds: a rotated camera's or projector's depth,
within 1e-12 m; ``tests/test_lens_kernels.py``), without numpy's temporary arrays: together
they took about 40 ms off a default 640 x 480 render.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["projector_depth_kernel", "coc_kernel", "level_pair_kernel", "small_blur_kernel"]


@numba.njit(parallel=True, cache=True, error_model="numpy")
def projector_depth_kernel(depth, xn, yn, t, rot, proj_z, proj_tz, out):  # pragma: no cover
    """out[y, x] = projector-axis depth (m) of the point at camera-z ``depth[y, x]`` along
    the normalised ray (xn, yn)[y, x] of a camera (world -> camera ``rot``, ``t``); inf where
    the depth is not finite. ``proj_z``: the projector's third rotation row, ``proj_tz`` its
    translation's z. The camera -> world map ``(p - t) @ rot``, then ``@ proj_z + proj_tz``,
    summed in index order."""
    h, w = depth.shape
    for y in numba.prange(h):
        for x in range(w):
            d = depth[y, x]
            finite = np.isfinite(d)
            z = d if finite else 1.0
            a0, a1, a2 = xn[y, x] * z - t[0], yn[y, x] * z - t[1], z - t[2]
            p0 = a0 * rot[0, 0] + a1 * rot[1, 0] + a2 * rot[2, 0]
            p1 = a0 * rot[0, 1] + a1 * rot[1, 1] + a2 * rot[2, 1]
            p2 = a0 * rot[0, 2] + a1 * rot[1, 2] + a2 * rot[2, 2]
            zp = p0 * proj_z[0] + p1 * proj_z[1] + p2 * proj_z[2] + proj_tz
            out[y, x] = zp if finite else np.inf


@numba.njit(parallel=True, cache=True, error_model="numpy")
def coc_kernel(z, f_a, inv_s, s, s_minus_f, out):  # pragma: no cover - numba
    """out = f_a * |1 / z - inv_s| * s / s_minus_f (the CoC of :func:`~sim.render.lens.coc_px`,
    ``f_a`` = f_px * A, ``inv_s`` = 1 / s), NaN where z is not > 0; flat float64 arrays."""
    for i in numba.prange(z.shape[0]):
        zi = z[i]
        out[i] = f_a * abs(1.0 / zi - inv_s) * s / s_minus_f if zi > 0 else np.nan


@numba.njit(parallel=True, cache=True, error_model="numpy")
def level_pair_kernel(diam, levels, k_out, t_out):  # pragma: no cover - numba
    """The two levels around each diameter (flat float64 ``diam``; NaN counts as
    ``levels[0]``): k_out the lower's index (clamped to 0 .. K - 2), t_out the float32 weight
    of the upper, linear in diameter and clamped to [0, 1] (numpy's searchsorted 'right' and
    clip); K = 1: k = 0, t = 0."""
    n_l = levels.shape[0]
    for i in numba.prange(diam.shape[0]):
        d = diam[i]
        if np.isnan(d):
            d = levels[0]
        if n_l == 1:
            k_out[i], t_out[i] = 0, 0.0
            continue
        above = 0
        for j in range(n_l):
            above += levels[j] <= d
        k = min(max(above - 1, 0), n_l - 2)
        f = (d - levels[k]) / (levels[k + 1] - levels[k])
        k_out[i] = k
        t_out[i] = np.float32(min(max(f, 0.0), 1.0))


@numba.njit(parallel=True, cache=True, error_model="numpy")
def small_blur_kernel(images, e, out):  # pragma: no cover - numba
    """out = ``images`` (float32 (T, H, W)) blurred by the 3-tap kernel [e, 1 - 2e, e] along x,
    then along y (e float32 (H, W); edges replicated), then clamped at 0: per pass
    ``v + e * ((before + after) - 2 v)`` in float32, numpy's order (a NaN or -0 comes out
    +0, where ``np.maximum`` kept it)."""
    n_t, h, w = images.shape
    two = np.float32(2.0)
    mid = np.empty_like(images)
    for r in numba.prange(n_t * h):
        t, y = r // h, r % h
        for x in range(w):
            v = images[t, y, x]
            before = images[t, y, max(x - 1, 0)]
            after = images[t, y, min(x + 1, w - 1)]
            mid[t, y, x] = v + e[y, x] * ((before + after) - two * v)
    for r in numba.prange(n_t * h):
        t, y = r // h, r % h
        up, down = max(y - 1, 0), min(y + 1, h - 1)
        for x in range(w):
            v = mid[t, y, x]
            blurred = v + e[y, x] * ((mid[t, up, x] + mid[t, down, x]) - two * v)
            out[t, y, x] = blurred if blurred > 0 else np.float32(0.0)
