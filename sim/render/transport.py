"""The transport lookup: a view's pattern-independent light transport, and its kernels.

A view is traced once (:mod:`sim.render.views`); every pattern image is then a lookup:
radiance = mean over a pixel's samples of weight * pattern at the projector pixel that lights
the sample (nearest, like Mitsuba's projector with ``filter_type='nearest'``). Units: radiance
per unit pattern value as in ``docs/render-model.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from sim.render.optics import (
    BLOCK,
    cell_jitter,
    fine_bilinear,
    jittered_offset,
    nearest_pixel,
    plane_coords,
    plane_hit,
    plane_sample,
    projector_frame,
    projector_light,
    surface_response,
)
from sim.render.pattern_input import binary_planes

__all__ = ["LightTransport", "LookupTables", "sample_directions", "sample_lookup",
           "sample_offsets", "store_sample_means"]


class LookupTables(NamedTuple):
    """The pattern-independent arrays of one view's projector lookup.

    Samples on a known triangle are mapped exactly through that triangle's camera ->
    projector homography ``coef`` (F, 13) at render time: all samples of the pixels with
    ``tri`` >= 0 (int32 (H*W,), weight scale ``scale``), and of the ``seam`` pixels (K,) each
    sample through its own triangle ``seam_tri`` (S, K) with weight scale ``seam_scale``
    (S, K). The other pixels (``sel``, K') keep their traced samples: ``s_idx`` int32 (S, K')
    flat projector pixel (row * Wp + col), ``s_w`` float32 (S, K') radiance per unit pattern
    value, and ``s_col`` / ``s_row`` float32 (S, K') their continuous projector coordinates
    (for blurred patterns). ``proj``: the projector's (f, W, H, brightness). ``jitter_key``:
    uint64 (1,) the key of the samples' jitter in their grid cells
    (:func:`~sim.render.optics.cell_jitter`; 0: the cell centres).
    """

    tri: np.ndarray
    scale: np.ndarray
    coef: np.ndarray
    proj: np.ndarray
    seam: np.ndarray
    seam_tri: np.ndarray
    seam_scale: np.ndarray
    sel: np.ndarray
    s_idx: np.ndarray
    s_w: np.ndarray
    s_col: np.ndarray
    s_row: np.ndarray
    jitter_key: np.ndarray


@dataclass(frozen=True, eq=False)
class LightTransport:
    """Projector lookup of one view: any pattern image is ``render(patterns)``.

    n_sub: samples per pixel along x and y (spp = n_sub**2); tables: :class:`LookupTables`;
    ambient: float32 (H, W) albedo seen in each pixel (mean over the samples); shape: (H, W);
    projector_shape: (Hp, Wp).
    """

    n_sub: int
    tables: LookupTables
    ambient: np.ndarray
    shape: tuple
    projector_shape: tuple

    @property
    def spp(self) -> int:
        return self.n_sub * self.n_sub

    def render(self, patterns: np.ndarray) -> np.ndarray:
        """Radiance float32 (T, H, W) of patterns (T, Hp, Wp) (or one (Hp, Wp))."""
        pats = np.asarray(patterns, dtype=np.float32)
        if pats.ndim == 2:
            pats = pats[None]
        if pats.ndim != 3 or pats.shape[1:] != tuple(self.projector_shape):
            raise ValueError(f"patterns must be (T, {self.projector_shape[0]}, "
                             f"{self.projector_shape[1]}), got {pats.shape}")
        flat = np.ascontiguousarray(pats.reshape(len(pats), -1))
        return self._render(flat, binary_planes(flat))

    def _render(self, flat: np.ndarray, planes: np.ndarray, up: int = 0,
                skip: np.ndarray | None = None) -> np.ndarray:
        """:meth:`render` of C-contiguous float32 patterns ``flat`` (T, Hp*Wp) with their
        :func:`~sim.render.pattern_input.binary_planes`, each sample lit by its nearest
        projector pixel. With ``up`` > 0 the patterns are blurred ones on a grid ``up`` times
        finer (T, up*Hp * up*Wp; ``planes`` empty), whose irradiance is continuous: samples on
        planes, seams and traced samples interpolate them bilinearly.
        ``skip`` (bool (H, W), with ``up`` > 0): pixels left 0, not looked up."""
        out = np.empty((len(flat), self.shape[0] * self.shape[1]), np.float32)
        if up:
            hp, wp = self.projector_shape
            if planes.shape[0] or flat.shape[1] != up * up * hp * wp:
                raise ValueError(f"fine patterns must be float (T, {up * hp} x {up * wp}), got "
                                 f"{flat.shape[1]} values per pattern")
        skip = (np.zeros(0, np.uint8) if skip is None or not up
                else np.ascontiguousarray(skip.reshape(-1), np.uint8))
        _lookup_kernel(self.n_sub, self.shape[1], self.tables, flat, planes, int(up), skip, out)
        return out.reshape(len(flat), *self.shape)


@numba.njit(parallel=True, cache=True, error_model="numpy")
def sample_directions(sel, offs, jitter, cam, rot, d64, d32):  # pragma: no cover - numba
    """Unit world directions of the sub-samples of pixels ``sel`` of a pinhole camera (cell
    offsets ``offs`` (S, 2), jittered in their cells by the key ``jitter`` (1,)):
    sample s of pixel j is row s * len(sel) + j of float64 ``d64`` and row j * S + s of its
    float32 ``d32`` (the rays cast: a pixel's samples side by side trace faster)."""
    width = int(cam[3])
    n_sel = sel.shape[0]
    n_sub = np.sqrt(offs.shape[0])
    key = jitter[0]
    for j in numba.prange(n_sel):
        x, y = float(sel[j] % width), float(sel[j] // width)
        for s in range(offs.shape[0]):  # the arithmetic of Camera.ray_directions
            jx, jy = cell_jitter(key, sel[j], s)
            a = (x + jittered_offset(offs[s, 0], jx, n_sub) - cam[1]) / cam[0]
            b = (y + jittered_offset(offs[s, 1], jy, n_sub) - cam[2]) / cam[0]
            dx = a * rot[0, 0] + b * rot[1, 0] + rot[2, 0]
            dy = a * rot[0, 1] + b * rot[1, 1] + rot[2, 1]
            dz = a * rot[0, 2] + b * rot[1, 2] + rot[2, 2]
            nrm = math.sqrt(dx * dx + dy * dy + dz * dz)
            m = s * n_sel + j
            d64[m, 0], d64[m, 1], d64[m, 2] = dx / nrm, dy / nrm, dz / nrm
            m32 = j * offs.shape[0] + s
            d32[m32, 0], d32[m32, 1], d32[m32, 2] = d64[m, 0], d64[m, 1], d64[m, 2]


@numba.njit(parallel=True, cache=True, error_model="numpy")
def sample_lookup(o, dirs, n_s, hits, tris, proj, idx, w, amb, col, row):  # pragma: no cover
    """Projector lookup (flat pixel ``idx``, weight ``w``, continuous projector coordinates
    ``col`` / ``row``, 0 where unlit) and ambient ``amb`` of traced sample
    rays (o, dirs (M, 3)) with :class:`RayHits` ``hits`` on ``tris``, lit by ``proj``
    (:class:`ProjectorArgs`): ray i = s * K + j (sample s of pixel j, K = M / n_s) has its
    hit in row j * n_s + s of the hits."""
    # the tuples' fields by name, outside the prange loop (see ground_truth._gt_kernel)
    px, py, pz, oid, prim, alb = hits.px, hits.py, hits.pz, hits.oid, hits.prim, hits.albedo
    occ_p = hits.occ[0]
    tri_n, tri_d, tri_off = tris.normals, tris.plane, tris.first
    n_sel = px.shape[0] // n_s
    pj = projector_frame(proj.intrinsics, proj.rot, proj.t, proj.center)
    for i in numba.prange(px.shape[0]):
        idx[i] = 0
        w[i] = 0.0
        amb[i] = 0.0
        col[i] = 0.0
        row[i] = 0.0
        s = i // n_sel
        h = (i - s * n_sel) * n_s + s
        if oid[h] < 0:
            continue
        k = tri_off[oid[h]] + prim[h]
        nx, ny, nz = tri_n[k, 0], tri_n[k, 1], tri_n[k, 2]
        ok, qx, qy, qz = plane_hit(o[0], o[1], o[2], dirs[i, 0], dirs[i, 1], dirs[i, 2], nx, ny,
                                    nz, tri_d[k])
        if not ok:
            qx, qy, qz = float(px[h]), float(py[h]), float(pz[h])
        if ((o[0] - qx) * nx + (o[1] - qy) * ny + (o[2] - qz) * nz) <= 0:
            continue  # faces away from the camera
        amb[i] = alb[h]
        if occ_p[h]:
            continue
        sees, c, r, wt = projector_light(qx, qy, qz, nx, ny, nz, pj)
        if sees:
            w[i] = surface_response(alb[h], wt)
            idx[i] = int(nearest_pixel(c, r, True, pj[1], pj[2]))
            col[i], row[i] = c, r


@numba.njit(cache=True, error_model="numpy")
def store_sample_means(values, n_s, sel, out):  # pragma: no cover - numba
    """out[sel[j]] = float64 mean over s of values[s * K + j] (rounded to out's float32)."""
    n_sel = sel.shape[0]
    for j in range(n_sel):
        a = 0.0
        for s in range(n_s):
            a += values[s * n_sel + j]
        out[sel[j]] = a / n_s


@numba.njit(inline="always", error_model="numpy")
def _store_smooth_mean(cc, rr, ww, ns, inv_s, pats, pw, ph, up, out, i):  # pragma: no cover
    """out[t, i] = mean over samples s of ww[s] * fine pattern t interpolated at (cc[s],
    rr[s]) (projector px)."""
    for t in range(out.shape[0]):
        a = 0.0
        for s in range(ns):
            a += ww[s] * fine_bilinear(pats[t], cc[s], rr[s], pw, ph, up)
        out[t, i] = a * inv_s


@numba.njit(inline="always", error_model="numpy")
def _store_mean(kk, ww, ns, inv_s, pats, out, i):  # pragma: no cover - numba
    """out[t, i] = mean over samples s of ww[s] * pattern t at projector pixel kk[s]."""
    for t in range(out.shape[0]):  # each pattern is a gather + weighted sum
        a = 0.0
        for s in range(ns):
            a += ww[s] * pats[t, kk[s]]
        out[t, i] = a * inv_s


@numba.njit(inline="always", error_model="numpy")
def sample_offsets(n_sub):  # pragma: no cover - numba
    """(x, y) float64 (n_sub**2,) offsets (px) from the pixel centre of its n_sub x n_sub
    sub-samples, row by row."""
    ns = n_sub * n_sub
    off_x, off_y = np.empty(ns), np.empty(ns)
    for s in range(ns):
        off_x[s] = (s % n_sub + 0.5) / n_sub - 0.5
        off_y[s] = (s // n_sub + 0.5) / n_sub - 0.5
    return off_x, off_y


# Rows of the lookup kernel's scratch block (BLOCK pixels): the triangle's camera -> projector
# map (its first _MAP_COEFS coefficients, see optics.plane_sample), its weight scale, the
# weighted sum of one pattern, then one weight per sub-sample.
_MAP_COEFS = 12
_SCALE, _SUM, _WEIGHT0 = _MAP_COEFS, _MAP_COEFS + 1, _MAP_COEFS + 2


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _lookup_kernel(n_sub, width, tables, pats, planes, up, skip, out):  # pragma: no cover
    """Radiance (T, N) of patterns (T, Hp*Wp), the mean over each pixel's n_sub x n_sub
    samples: PLANE pixels (tri >= 0) through their triangle's camera -> projector map
    (:func:`~sim.render.optics.plane_sample`, in blocks as in the GT kernel so that it
    vectorises),
    ``seam`` pixels through each sample's triangle (seam_tri, seam_scale: (S, K)), traced
    pixels ``sel`` from their samples (s_idx, s_w: (S, K)). ``planes``: the patterns' bits
    (:func:`~sim.render.pattern_input.binary_planes`, one gather a sample for all patterns)
    or empty. ``up`` > 0: the patterns are blurred ones on a grid ``up`` times finer, which
    PLANE and seam samples interpolate bilinearly (:func:`~sim.render.optics.fine_bilinear`)
    and traced samples at their stored coordinates. ``skip``:
    uint8 (H*W), pixels (of a blurred lookup) left 0; empty for none.
    ``tables``: :class:`LookupTables`, read by name outside the prange loops."""
    tri, scale, coef, proj, seam = tables.tri, tables.scale, tables.coef, tables.proj, tables.seam
    seam_tri, seam_scale, sel = tables.seam_tri, tables.seam_scale, tables.sel
    s_idx, s_w, s_col, s_row = tables.s_idx, tables.s_w, tables.s_col, tables.s_row
    key = tables.jitter_key[0]
    n_t = pats.shape[0]
    ns = n_sub * n_sub
    inv_s = 1.0 / ns
    off_x, off_y = sample_offsets(n_sub)
    pf, pw, ph = proj[0], proj[1], proj[2]
    height = tri.shape[0] // width
    binary = planes.shape[0] > 0
    smooth = up > 0
    for y in numba.prange(height):
        g = np.empty((_WEIGHT0 + ns, BLOCK))
        kk = np.empty((ns, BLOCK), np.int64)  # the samples' flat projector pixels
        kb = np.empty((ns, BLOCK), np.uint32)  # the samples' pattern bits
        sc_col = np.empty((ns if smooth else 0, BLOCK))  # the samples' projector coordinates
        sc_row = np.empty((ns if smooth else 0, BLOCK))
        yf = float(y)
        for x0 in range(0, width, BLOCK):
            n = min(BLOCK, width - x0)
            i0 = y * width + x0
            for j in range(n):  # gathers (scalar); pixels without a triangle get weight 0
                k = tri[i0 + j]
                kc = max(k, 0)
                for m in range(_MAP_COEFS):
                    g[m, j] = coef[kc, m]
                g[_SCALE, j] = scale[i0 + j] if k >= 0 else 0.0
            for s in range(ns):
                ox, oy = off_x[s], off_y[s]
                if smooth:
                    for j in range(n):
                        q = (g[0, j], g[1, j], g[2, j], g[3, j], g[4, j], g[5, j], g[6, j],
                             g[7, j], g[8, j], g[9, j], g[10, j], g[11, j])
                        jx, jy = cell_jitter(key, i0 + j, s)
                        c, r, _, w = plane_coords(
                            q, float(x0 + j) + jittered_offset(ox, jx, n_sub),
                            yf + jittered_offset(oy, jy, n_sub), g[_SCALE, j], pf, pw, ph)
                        g[_WEIGHT0 + s, j] = w if skip.shape[0] == 0 or skip[i0 + j] == 0 \
                            else 0.0
                        sc_col[s, j], sc_row[s, j] = c, r
                    continue
                for j in range(n):  # vectorised
                    q = (g[0, j], g[1, j], g[2, j], g[3, j], g[4, j], g[5, j], g[6, j], g[7, j],
                         g[8, j], g[9, j], g[10, j], g[11, j])
                    jx, jy = cell_jitter(key, i0 + j, s)
                    f, g[_WEIGHT0 + s, j] = plane_sample(
                        q, float(x0 + j) + jittered_offset(ox, jx, n_sub),
                        yf + jittered_offset(oy, jy, n_sub), g[_SCALE, j], pf, pw, ph)
                    kk[s, j] = int(f)
            if binary:
                for s in range(ns):  # one gather a sample for all patterns (scalar)
                    for j in range(n):
                        kb[s, j] = planes[kk[s, j]]
            for t in range(n_t):  # the weighted sums, pixels innermost
                pat, bit = pats[t], np.uint32(t)
                for j in range(n):
                    g[_SUM, j] = 0.0
                for s in range(ns):
                    if binary:
                        for j in range(n):  # vectorised: weight * (0.0 or 1.0), exact
                            g[_SUM, j] += g[_WEIGHT0 + s, j] * np.float64((kb[s, j] >> bit) & 1)
                    elif smooth:
                        for j in range(n):  # weight-0 samples (unlit, skipped) read nothing
                            if g[_WEIGHT0 + s, j] != 0.0:
                                g[_SUM, j] += g[_WEIGHT0 + s, j] * fine_bilinear(
                                    pat, sc_col[s, j], sc_row[s, j], pw, ph, up)
                    else:
                        for j in range(n):  # pattern gathers (scalar)
                            g[_SUM, j] += g[_WEIGHT0 + s, j] * pat[kk[s, j]]
                for j in range(n):
                    out[t, i0 + j] = g[_SUM, j] * inv_s
    chunk = 64
    for c in numba.prange((seam.shape[0] + chunk - 1) // chunk):
        kk = np.empty(ns, np.int64)
        ww = np.empty(ns)
        cc, rr = np.empty(ns), np.empty(ns)
        for j in range(c * chunk, min((c + 1) * chunk, seam.shape[0])):
            i = seam[j]
            if skip.shape[0] and skip[i]:
                for t in range(n_t):
                    out[t, i] = 0.0
                continue
            y = i // width
            x = i - y * width
            for s in range(ns):
                jx, jy = cell_jitter(key, i, s)
                if smooth:
                    cc[s], rr[s], _, ww[s] = plane_coords(
                        coef[seam_tri[s, j]], x + jittered_offset(off_x[s], jx, n_sub),
                        y + jittered_offset(off_y[s], jy, n_sub), np.float64(seam_scale[s, j]),
                        pf, pw, ph)
                else:
                    f, ww[s] = plane_sample(coef[seam_tri[s, j]],
                                            x + jittered_offset(off_x[s], jx, n_sub),
                                            y + jittered_offset(off_y[s], jy, n_sub),
                                            np.float64(seam_scale[s, j]), pf, pw, ph)
                    kk[s] = int(f)
            if smooth:
                _store_smooth_mean(cc, rr, ww, ns, inv_s, pats, pw, ph, up, out, i)
            else:
                _store_mean(kk, ww, ns, inv_s, pats, out, i)
    n_sel = sel.shape[0]
    for j in numba.prange(n_sel):
        i = sel[j]
        if skip.shape[0] and skip[i]:
            for t in range(n_t):
                out[t, i] = 0.0
            continue
        for t in range(n_t):
            a = 0.0
            for s in range(s_idx.shape[0]):
                if smooth:
                    if s_w[s, j] != 0.0:
                        a += s_w[s, j] * fine_bilinear(pats[t], np.float64(s_col[s, j]),
                                                       np.float64(s_row[s, j]), pw, ph, up)
                else:
                    a += s_w[s, j] * pats[t, s_idx[s, j]]
            out[t, i] = a / s_idx.shape[0]
