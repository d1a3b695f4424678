"""Render pattern sets with exact ground truth: Mitsuba 3 ray casts + a light-transport lookup.

How a view is rendered (the "traced light-transport lookup" of ``mitsuba-facts.md``):

1. Ground truth: one ray through every exact pixel centre (OpenCV convention) is cast with
   Mitsuba (``scene.ray_intersect_preliminary``); the hit is re-intersected in float64 with the
   plane of the triangle Mitsuba hit, giving depth, normal and disparity to ~1e-12. Shadow
   rays (``scene.ray_test``) towards the projector and the other camera give the lit and
   non-occluded masks.
2. Light transport: ``spp`` samples per pixel on a regular n x n sub-pixel grid (box filter,
   no jitter; spp = 1 is the centre ray) each get the projector pixel that lights them and a
   radiometric weight ``albedo * brightness * cos_s / (z_p**2 * cos_e)`` (0 if unlit), the
   exact response of Mitsuba's ``projector`` emitter with the ``direct`` integrator. Where
   the 3x3 centre rays around a pixel hit one triangle with one shadow state, its samples lie
   on that triangle and go through the triangle's exact camera -> projector homography;
   where they hit one object (triangle seams, the image border), each sample goes through
   the nearest of those triangles that contains it in the image; the samples of all other
   pixels (object and shadow edges, textures, samples outside every candidate) are traced.
3. Any pattern image is then a lookup: radiance = mean over samples of weight * pattern
   (nearest projector pixel, like the projector's ``filter_type='nearest'``).

The scene is built in Mitsuba once per capture; moving objects are updated in place per frame.
``RenderSettings(method='mitsuba')`` instead renders each pattern with Mitsuba's ``direct``
integrator, swapping ``proj.irradiance.data`` without reloading (same GT); it and
:func:`render_reference` are the independent check of the lookup.

Units: radiance is Mitsuba's (projector brightness 1 = ``scale`` 1; a white pattern on a
fronto-parallel albedo-a surface at projector depth z_p gives a / z_p**2); the ambient image
is the albedo seen in each pixel. :mod:`sim.sensor` turns both into DN
(``DN = exposure * radiance + ambient * ambient_image`` before noise).
This module and :mod:`sim.backend` are the only ones that import mitsuba / drjit.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import math
import os
import sys
from dataclasses import asdict, dataclass

import numba
import numpy as np

from scenes.scene import Scene
from sim import backend
from sim.cache import cache_key, resolve_cache
from sim.capture import Capture, CleanRender, ViewGroundTruth, sensor_frames
from sim.rig import Camera, Rig
from sim.sensor import SensorModel

__all__ = [
    "RenderSettings",
    "LightTransport",
    "render_clean",
    "render_capture",
    "render_reference",
    "trace_view",
    "pattern_images",
    "RENDER_FORMAT",
]

RENDER_FORMAT = 4  # bump when the renderer's output changes (invalidates cached renders)
DEFAULT_SENSOR = SensorModel()
METHODS = ("lookup", "mitsuba")


@dataclass(frozen=True)
class RenderSettings:
    """How images are formed (ground truth is always at exact pixel centres).

    spp: samples per pixel for the pattern and ambient images, a perfect square (n x n regular
        sub-pixel grid, box filter); 1 = the pixel-centre ray only. The default 4 integrates
        2.5-px stripes over the pixel like a sensor does.
    method: 'lookup' (traced light transport, fast) or 'mitsuba' (Mitsuba's direct integrator
        with the projector emitter, pattern swapped by parameter update).
    projector_blur: Gaussian sigma of projector defocus in projector px, applied to every
        pattern before projection (0 = in focus).
    """

    spp: int = 4
    method: str = "lookup"
    projector_blur: float = 0.0

    def __post_init__(self):
        n = math.isqrt(int(self.spp)) if isinstance(self.spp, (int, np.integer)) else 0
        if isinstance(self.spp, bool) or n < 1 or n * n != self.spp:
            raise ValueError(f"RenderSettings.spp must be a perfect square >= 1 (1, 4, 9, 16, "
                             f"...), got {self.spp!r}")
        if self.method not in METHODS:
            raise ValueError(f"RenderSettings.method must be one of {METHODS}, got "
                             f"{self.method!r}")
        if not (np.isfinite(self.projector_blur) and self.projector_blur >= 0):
            raise ValueError(f"RenderSettings.projector_blur must be >= 0 projector px, got "
                             f"{self.projector_blur!r}")

    def to_dict(self) -> dict:
        return asdict(self)


# ---------------------------------------------------------------------------------------------
# Patterns
# ---------------------------------------------------------------------------------------------

def pattern_images(patterns, rig: Rig) -> np.ndarray:
    """Validate patterns for ``rig``'s projector: returns float32 (T, Hp, Wp), C-contiguous.

    ``patterns``: a PatternSet (anything with ``.images``), an (Hp, Wp) or (T, Hp, Wp) array of
    values >= 0 (1 = full brightness), or None for the projector switched off (one black image).
    """
    hp, wp = rig.projector.height, rig.projector.width
    if patterns is None:
        return np.zeros((1, hp, wp), np.float32)
    images = getattr(patterns, "images", patterns)
    arr = np.asarray(images, dtype=np.float32)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[0] < 1:
        raise ValueError(f"patterns must be (T, H, W) images, got shape {arr.shape}")
    if arr.shape[1:] != (hp, wp):
        raise ValueError(f"patterns are {arr.shape[2]}x{arr.shape[1]} px but the projector is "
                         f"{wp}x{hp}; generate them with width={wp}, height={hp}")
    arr = np.ascontiguousarray(arr)
    if _count_invalid(arr.reshape(-1)):
        raise ValueError("pattern values must be finite and >= 0 (1 = full brightness)")
    return arr


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _count_invalid(values):  # pragma: no cover - numba
    """Number of float32 ``values`` that are negative, infinite or NaN (one pass)."""
    n = 0
    for i in numba.prange(values.shape[0]):
        v = values[i]
        n += 0 if (v >= 0) & (v <= np.float32(3.4028234663852886e38)) else 1
    return n


def _binary_planes(flat: np.ndarray) -> np.ndarray:
    """uint32 (Hp*Wp,): bit t of pixel k = pattern t of ``flat`` (T, Hp*Wp) at k, for up to
    32 patterns of values 0.0 and 1.0 only; otherwise an empty array (lookups then gather the
    float patterns)."""
    planes = np.empty(flat.shape[1] if flat.shape[0] <= 32 else 0, np.uint32)
    if len(planes) and _pack_planes(flat, planes):
        return planes[:0]
    return planes


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _pack_planes(flat, planes):  # pragma: no cover - numba
    """Bits of binary patterns into ``planes``; returns how many values are not 0 or 1."""
    n = flat.shape[1]
    chunk = 4096
    bad = 0
    for c in numba.prange((n + chunk - 1) // chunk):
        lo, hi = c * chunk, min((c + 1) * chunk, n)
        out = planes[lo:hi]
        for k in range(hi - lo):
            out[k] = 0
        for t in range(flat.shape[0]):
            row = flat[t, lo:hi]
            bit = np.uint32(1) << np.uint32(t)
            for k in range(hi - lo):
                v = row[k]
                out[k] |= bit if v == 1.0 else np.uint32(0)
                bad += 0 if (v == 0.0) | (v == 1.0) else 1
    return bad


def _blurred(pats: np.ndarray, sigma: float) -> np.ndarray:
    if sigma <= 0:
        return pats
    import cv2

    return np.stack([cv2.GaussianBlur(p, (0, 0), sigmaX=sigma, sigmaY=sigma,
                                      borderType=cv2.BORDER_REPLICATE) for p in pats])


def _hash_array(a: np.ndarray) -> str:
    a = np.ascontiguousarray(a)
    h = hashlib.sha256(f"{a.dtype}{a.shape}".encode())
    h.update(a.tobytes())
    return h.hexdigest()


def _patterns_meta(patterns, pats: np.ndarray) -> dict:
    meta = {"sha256": _hash_array(pats), "shape": list(pats.shape)}
    if patterns is None:
        meta["family"] = "none"
    for name in ("family", "stripe_px", "params"):
        if hasattr(patterns, name):
            meta[name] = getattr(patterns, name)
    return meta


# ---------------------------------------------------------------------------------------------
# numba kernels (float64 geometry; shared by every mitsuba variant)
# ---------------------------------------------------------------------------------------------

@numba.njit(inline="always", error_model="numpy")
def _pixel_ray(x, y, cam, rot):  # pragma: no cover - numba
    """World direction (not normalised) through pixel (x, y); cam = (f, cx, cy, W, H, 1/f)."""
    a, b = (x - cam[1]) * cam[5], (y - cam[2]) * cam[5]
    return (rot[0, 0] * a + rot[1, 0] * b + rot[2, 0], rot[0, 1] * a + rot[1, 1] * b + rot[2, 1],
            rot[0, 2] * a + rot[1, 2] * b + rot[2, 2])


@numba.njit(inline="always", error_model="numpy")
def _plane_hit(o0, o1, o2, dx, dy, dz, nx, ny, nz, d):  # pragma: no cover - numba
    """(ok, x, y, z): float64 intersection of ray o + t d with the plane n . x = d; ok is
    False (the point undefined) where the ray is parallel to it. Branch-free."""
    den = dx * nx + dy * ny + dz * nz
    t = (d - (o0 * nx + o1 * ny + o2 * nz)) / den
    return abs(den) >= 1e-12, o0 + t * dx, o1 + t * dy, o2 + t * dz


@numba.njit(inline="always", error_model="numpy")
def _projector_frame(proj, p_rot, p_t, p_c):  # pragma: no cover - numba
    """The projector as one tuple of floats: (f, W, H, brightness, the rows of [R | t] (12),
    centre (3)). Kernels read it from registers: loads from the small arrays inside a loop
    would need run-time alias checks, and LLVM would not vectorise the loop."""
    return (proj[0], proj[1], proj[2], proj[3],
            p_rot[0, 0], p_rot[0, 1], p_rot[0, 2], p_t[0],
            p_rot[1, 0], p_rot[1, 1], p_rot[1, 2], p_t[1],
            p_rot[2, 0], p_rot[2, 1], p_rot[2, 2], p_t[2], p_c[0], p_c[1], p_c[2])


@numba.njit(inline="always", error_model="numpy")
def _projector_light(qx, qy, qz, nx, ny, nz, pj):  # pragma: no cover - numba
    """(sees the projector, col, row, weight per unit albedo) of a surface point with normal
    n, branch-free; pj is :func:`_projector_frame`. It sees the projector where it is in
    front of it, inside its image and faces it; facing the camera and shadows are the
    caller's. weight = brightness * cos_s / (z_p**2 cos_e) = brightness * (l . n) / z_p**3
    with l = projector centre - point."""
    p_z = pj[12] * qx + pj[13] * qy + pj[14] * qz + pj[15]
    iz = 1.0 / p_z
    c = pj[0] * (pj[4] * qx + pj[5] * qy + pj[6] * qz + pj[7]) * iz + (pj[1] - 1) * 0.5
    r = pj[0] * (pj[8] * qx + pj[9] * qy + pj[10] * qz + pj[11]) * iz + (pj[2] - 1) * 0.5
    ln = (pj[16] - qx) * nx + (pj[17] - qy) * ny + (pj[18] - qz) * nz
    sees = ((p_z > 0) & (c >= -0.5) & (c < pj[1] - 0.5) & (r >= -0.5) & (r < pj[2] - 0.5)
            & (ln > 0))
    return sees, c, r, pj[3] * ln * iz * iz * iz


@numba.njit(inline="always", error_model="numpy")
def _nearest_pixel(col, row, ok, pw, ph):  # pragma: no cover - numba
    """Flat index (row * W + col, exact in float64) of the projector pixel nearest to
    (col, row), like the projector's ``filter_type='nearest'``; 0 where not ``ok``."""
    cf = min(max(math.floor(col + 0.5) if ok else 0.0, 0.0), pw - 1)
    rf = min(max(math.floor(row + 0.5) if ok else 0.0, 0.0), ph - 1)
    return rf * pw + cf


@numba.njit(inline="always", error_model="numpy")
def _plane_sample(q, sx, sy, sc, pf, pw, ph):  # pragma: no cover - numba
    """(flat projector pixel as float, weight) of camera sample (sx, sy) on the plane of a
    triangle with map ``q`` (its first 12 coefficients, :func:`_triangle_maps`) and weight
    scale ``sc``, branch-free; weight 0 outside the projector image, behind it, or where sc
    is 0."""
    inv = 1.0 / (q[6] * sx + q[7] * sy + q[8])
    col = pf * (q[0] * sx + q[1] * sy + q[2]) * inv + (pw - 1) * 0.5
    row = pf * (q[3] * sx + q[4] * sy + q[5]) * inv + (ph - 1) * 0.5
    r = (q[9] * sx + q[10] * sy + q[11]) * inv  # 1 / projector depth
    inside = ((sc != 0.0) & (r > 0) & (col >= -0.5) & (col < pw - 0.5) & (row >= -0.5)
              & (row < ph - 0.5))
    return _nearest_pixel(col, row, inside, pw, ph), (sc * r * r * r if inside else 0.0)


# Pixels per block of the GT and lookup kernels. A block's inputs and outputs live in one
# scratch array of constant shape, so LLVM can prove its rows apart and vectorise the
# per-pixel arithmetic (with a dozen separate arrays it gives up: too many alias checks).
_BLOCK = 64


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _gt_kernel(cam, cam_rot, cam_t, cam_c, dirs, px, py, pz, oid, prim, alb, occ_p, occ_o,
               tri_n, tri_d, tri_off, proj, p_rot, p_t, p_c, other, o_rot, o_t, o_c,
               left_view, weights, depth, disp, nonocc, lit, col, row, nrm, w, idx, amb,
               obj):  # pragma: no cover - numba
    """Ground truth at pixel centres from Mitsuba's hits (float32) refined in float64.

    cam / other = (f, cx, cy, W, H, 1/f); dirs (N, 3), or (0, 3) for pinhole rays. ``w``
    and ``idx`` (the centre ray's projector weight and pixel, the lookup of spp 1) are
    written if ``weights``; ``obj`` (int16) is the object index, -1 = none."""
    width = int(cam[3])
    pinhole = dirs.shape[0] == 0
    # every constant in a local or a tuple: loads from the small arrays would need alias checks
    c0, c1, c2 = cam_c[0], cam_c[1], cam_c[2]
    z0, z1, z2, zt = cam_rot[2, 0], cam_rot[2, 1], cam_rot[2, 2], cam_t[2]
    pj = _projector_frame(proj, p_rot, p_t, p_c)
    of, ocx, ocy, ow, oh = other[0], other[1], other[2], other[3], other[4]
    b00, b01, b02, b03 = o_rot[0, 0], o_rot[0, 1], o_rot[0, 2], o_t[0]
    b10, b11, b12, b13 = o_rot[1, 0], o_rot[1, 1], o_rot[1, 2], o_t[1]
    b20, b21, b22, b23 = o_rot[2, 0], o_rot[2, 1], o_rot[2, 2], o_t[2]
    oc0, oc1, oc2 = o_c[0], o_c[1], o_c[2]
    for yi in numba.prange(px.shape[0] // width):
        y = float(yi)
        g = np.empty((23, _BLOCK))  # rows 0-13: inputs, 14-22: outputs of the block
        for x0 in range(0, width, _BLOCK):
            n = min(_BLOCK, width - x0)
            i0 = yi * width + x0
            for j in range(n):  # gathers (scalar)
                i = i0 + j
                o = oid[i]
                obj[i] = o
                k = tri_off[o] + prim[i] if o >= 0 else 0
                g[0, j], g[1, j], g[2, j], g[3, j] = tri_n[k, 0], tri_n[k, 1], tri_n[k, 2], tri_d[k]
                if o >= 0:
                    nrm[i, 0], nrm[i, 1], nrm[i, 2] = g[0, j], g[1, j], g[2, j]
                else:
                    nrm[i, 0], nrm[i, 1], nrm[i, 2] = 0.0, 0.0, 0.0
                if not pinhole:
                    g[4, j], g[5, j], g[6, j] = dirs[i, 0], dirs[i, 1], dirs[i, 2]
                g[7, j], g[8, j], g[9, j], g[10, j] = px[i], py[i], pz[i], alb[i]
                g[11, j] = 1.0 if occ_p[i] else 0.0
                g[12, j] = 1.0 if occ_o[i] else 0.0
                g[13, j] = 1.0 if o >= 0 else 0.0
            for j in range(n):  # arithmetic (vectorised)
                x = float(x0 + j)
                valid = g[13, j] != 0.0
                nx, ny, nz = g[0, j], g[1, j], g[2, j]
                if pinhole:
                    dx, dy, dz = _pixel_ray(x, y, cam, cam_rot)
                else:
                    dx, dy, dz = g[4, j], g[5, j], g[6, j]
                ok, qx, qy, qz = _plane_hit(c0, c1, c2, dx, dy, dz, nx, ny, nz, g[3, j])
                qx = qx if ok else g[7, j]
                qy = qy if ok else g[8, j]
                qz = qz if ok else g[9, j]
                g[14, j] = z0 * qx + z1 * qy + z2 * qz + zt if valid else np.inf
                facing = ((c0 - qx) * nx + (c1 - qy) * ny + (c2 - qz) * nz) > 0
                a = g[10, j]
                g[15, j] = a if (facing and valid) else 0.0
                sees, c, r, wt = _projector_light(qx, qy, qz, nx, ny, nz, pj)
                lt = valid & facing & (g[11, j] == 0.0) & sees
                g[16, j] = 1.0 if lt else 0.0
                g[17, j] = c if lt else np.nan
                g[18, j] = r if lt else np.nan
                g[19, j] = wt * a if lt else 0.0
                g[20, j] = _nearest_pixel(c, r, lt, pj[1], pj[2])
                oz = b20 * qx + b21 * qy + b22 * qz + b23
                foz = of / oz  # one division for both coordinates
                u = foz * (b00 * qx + b01 * qy + b02 * qz + b03) + ocx
                v = foz * (b10 * qx + b11 * qy + b12 * qz + b13) + ocy
                front = valid & (oz > 0)
                g[21, j] = (x - u if left_view else u - x) if front else np.inf
                o_facing = ((oc0 - qx) * nx + (oc1 - qy) * ny + (oc2 - qz) * nz) > 0
                inside = (u >= -0.5) & (u < ow - 0.5) & (v >= -0.5) & (v < oh - 0.5)
                g[22, j] = 1.0 if front & o_facing & inside & (g[12, j] == 0.0) else 0.0
            for j in range(n):  # one loop per output: each vectorises
                depth[i0 + j] = g[14, j]
            for j in range(n):
                amb[i0 + j] = g[15, j]
            for j in range(n):
                lit[i0 + j] = g[16, j] != 0.0
            for j in range(n):
                col[i0 + j] = g[17, j]
            for j in range(n):
                row[i0 + j] = g[18, j]
            if weights:
                for j in range(n):
                    w[i0 + j] = g[19, j]
                for j in range(n):
                    idx[i0 + j] = int(g[20, j])
            for j in range(n):
                disp[i0 + j] = g[21, j]
            for j in range(n):
                nonocc[i0 + j] = g[22, j] != 0.0


PLANE, CANDIDATES, TRACED = 0, 1, 2  # how a pixel's sub-samples are computed


@numba.njit(inline="always", error_model="numpy")
def _border_class(okey, width, height, x, y):  # pragma: no cover - numba
    c = okey[y * width + x]
    same = c >= 0
    for yy in range(max(y - 1, 0), min(y + 2, height)):
        for xx in range(max(x - 1, 0), min(x + 2, width)):
            same &= okey[yy * width + xx] == c
    return CANDIDATES if same else TRACED


_CLASS_ROWS = 16  # image rows per task of _pixel_classes (plus one halo row above and below)


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _pixel_classes(width, height, oid, prim, shadow, textured, tri_off, tri_lit, tri_scale, cls,
                   tri, scale):  # pragma: no cover - numba
    """How each pixel's sub-samples are found, from the centre rays around it:

    PLANE where the full 3x3 neighbourhood hits one untextured triangle (or nothing) with one
    shadow state: the samples lie inside that triangle (convexity) and are mapped through its
    plane. CANDIDATES where the in-image neighbourhood hits one untextured object with one
    shadow state (triangle seams, the image border): each sample is matched against the
    neighbourhood's triangles (:func:`_candidate_samples`). TRACED elsewhere (object edges,
    shadow edges, textures): the samples are ray traced.

    PLANE pixels out of shadow on a triangle lit by the projector (``tri_lit``, see
    :func:`_triangle_tables`) get that triangle in ``tri`` and its ``tri_scale`` in ``scale``;
    all other pixels -1 and 0 (dark, or not PLANE). Whether each sample is inside the
    projector image is decided per sample at render time."""
    for c in numba.prange((height + _CLASS_ROWS - 1) // _CLASS_ROWS):
        y0, y1 = c * _CLASS_ROWS, min((c + 1) * _CLASS_ROWS, height)
        h0, h1 = max(y0 - 1, 0), min(y1 + 1, height)  # the rows whose keys are needed
        key = np.empty((h1 - h0) * width, np.int32)  # (global triangle, shadow); -1 = no hit
        okey = np.empty((h1 - h0) * width, np.int32)  # (object, shadow) if untextured, or -1
        for y in range(h0, h1):
            own = y0 <= y < y1
            for x in range(width):
                i, q = y * width + x, (y - h0) * width + x
                o = oid[i]
                sh = np.int32(shadow[i])
                k = np.int32(tri_off[o]) + prim[i] if o >= 0 else -1
                key[q] = k * 2 + sh if o >= 0 else -1
                okey[q] = o * 2 + sh if o >= 0 and not textured[o] else -1
                if own:
                    lit = o >= 0 and not shadow[i] and tri_lit[k]
                    tri[i] = k if lit else -1
                    scale[i] = tri_scale[k] if lit else 0.0
        for y in range(max(y0, 1), min(y1, height - 1)):
            # row slices: the x - 1 reads are then not negative-index wrap-arounds (vectorised)
            r = (y - h0) * width
            k0, k1, k2 = key[r - width:r], key[r:r + width], key[r + width:r + 2 * width]
            s0, s1, s2 = okey[r - width:r], okey[r:r + width], okey[r + width:r + 2 * width]
            out = cls[y * width:(y + 1) * width]
            for x in range(1, width - 1):
                kc, sc = k1[x], s1[x]
                same = ((k0[x - 1] == kc) & (k0[x] == kc) & (k0[x + 1] == kc)
                        & (k1[x - 1] == kc) & (k1[x + 1] == kc) & (k2[x - 1] == kc)
                        & (k2[x] == kc) & (k2[x + 1] == kc))
                same_s = ((s0[x - 1] == sc) & (s0[x] == sc) & (s0[x + 1] == sc)
                          & (s1[x - 1] == sc) & (s1[x + 1] == sc) & (s2[x - 1] == sc)
                          & (s2[x] == sc) & (s2[x + 1] == sc))
                out[x] = PLANE if same else (CANDIDATES if same_s & (sc >= 0) else TRACED)
            t1, c1 = tri[y * width:(y + 1) * width], scale[y * width:(y + 1) * width]
            for x in range(1, width - 1):  # separate loop: fewer arrays, so it still vectorises
                t1[x] = t1[x] if out[x] == PLANE else -1
                c1[x] = c1[x] if out[x] == PLANE else 0.0
        for y in range(y0, y1):  # image border: the in-image neighbourhood
            step = 1 if y == 0 or y == height - 1 else max(width - 1, 1)
            for x in range(0, width, step):
                i = y * width + x
                cls[i] = _border_class(okey, width, h1 - h0, x, y - h0)
                tri[i], scale[i] = -1, 0.0
    if textured.any():
        for i in numba.prange(width * height):
            if oid[i] >= 0 and textured[oid[i]]:
                cls[i], tri[i], scale[i] = TRACED, -1, 0.0


@numba.njit(inline="always", error_model="numpy")
def _project(cam, rot, t, tri_v, k, v):  # pragma: no cover - numba
    """(in front, x, y): pixel of vertex v of triangle k in a pinhole camera."""
    wx, wy, wz = tri_v[k, v, 0], tri_v[k, v, 1], tri_v[k, v, 2]
    z = rot[2, 0] * wx + rot[2, 1] * wy + rot[2, 2] * wz + t[2]
    if not z > 1e-9:
        return False, 0.0, 0.0
    return (True, cam[0] * (rot[0, 0] * wx + rot[0, 1] * wy + rot[0, 2] * wz + t[0]) / z
            + cam[1], cam[0] * (rot[1, 0] * wx + rot[1, 1] * wy + rot[1, 2] * wz + t[1]) / z
            + cam[2])


@numba.njit(inline="always", error_model="numpy")
def _edge(xa, ya, xb, yb, sgn, e, m, o):  # pragma: no cover - numba
    ex, ey = xb - xa, yb - ya
    e[m, o], e[m, o + 1], e[m, o + 2] = -ey * sgn, ex * sgn, (ey * xa - ex * ya) * sgn


@numba.njit(inline="always", error_model="numpy")
def _image_triangle(cam, rot, t, tri_v, tri_n, tri_d, k, e, m):  # pragma: no cover - numba
    """Triangle k in the image of a pinhole camera (cam = (f, cx, cy, W, H, 1/f), world ->
    camera rot, t), into row ``m`` of ``e`` (., 12): three edge functions a x + b y + c, each
    >= 0 inside, then its plane's inverse depth 1/z = a x + b y + c at pixel (x, y). False
    where a vertex is not in front of the camera or the triangle is seen edge-on."""
    ok0, x0, y0 = _project(cam, rot, t, tri_v, k, 0)
    ok1, x1, y1 = _project(cam, rot, t, tri_v, k, 1)
    ok2, x2, y2 = _project(cam, rot, t, tri_v, k, 2)
    area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
    if not (ok0 and ok1 and ok2) or area == 0.0:
        return False
    sgn = 1.0 if area > 0 else -1.0
    _edge(x0, y0, x1, y1, sgn, e, m, 0)  # inside: cross(b - a, x - a) * sign(area) >= 0
    _edge(x1, y1, x2, y2, sgn, e, m, 3)
    _edge(x2, y2, x0, y0, sgn, e, m, 6)
    nx = rot[0, 0] * tri_n[k, 0] + rot[0, 1] * tri_n[k, 1] + rot[0, 2] * tri_n[k, 2]
    ny = rot[1, 0] * tri_n[k, 0] + rot[1, 1] * tri_n[k, 1] + rot[1, 2] * tri_n[k, 2]
    nz = rot[2, 0] * tri_n[k, 0] + rot[2, 1] * tri_n[k, 1] + rot[2, 2] * tri_n[k, 2]
    dc = tri_d[k] + nx * t[0] + ny * t[1] + nz * t[2]  # plane n_c . P = dc, camera frame
    if dc == 0.0:
        return False
    e[m, 9], e[m, 10] = nx * cam[5] / dc, ny * cam[5] / dc
    e[m, 11] = (nz - (nx * cam[1] + ny * cam[2]) * cam[5]) / dc
    return True


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _triangle_tables(cam, rot, t, cam_c, m, q0, g, p_c, tri_v, tri_n, tri_d, tri_alb, brightness,
                     coef, img, img_ok, facing, lit, scale):  # pragma: no cover - numba
    """Per triangle k, in one pinhole view: its camera -> projector map ``coef[k]``
    (:func:`_triangle_maps`, which gives m, q0, g), its image edges and inverse depth
    ``img[k]`` (:func:`_image_triangle`; ``img_ok[k]`` False where it has none), whether it
    faces the camera, whether it faces the camera and the projector (``lit``), and the weight
    scale brightness * (n . c_p - D) * albedo where lit, else 0. Every triangle costs less
    here than the BVH Mitsuba built for it."""
    for k in numba.prange(tri_n.shape[0]):
        n0, n1, n2 = tri_n[k, 0], tri_n[k, 1], tri_n[k, 2]
        kk = tri_d[k] - (n0 * cam_c[0] + n1 * cam_c[1] + n2 * cam_c[2])
        for c in range(3):
            coef[k, 9 + c] = n0 * m[0, c] + n1 * m[1, c] + n2 * m[2, c]  # N = n^T M
        for r in range(3):
            for c in range(3):  # Q = q0 N^T + k G
                coef[k, 3 * r + c] = q0[r] * coef[k, 9 + c] + kk * g[r, c]
        coef[k, 12] = (n0 * p_c[0] + n1 * p_c[1] + n2 * p_c[2]) - tri_d[k]
        img_ok[k] = _image_triangle(cam, rot, t, tri_v, tri_n, tri_d, k, img, k)
        f = (cam_c[0] * n0 + cam_c[1] * n1 + cam_c[2] * n2) > tri_d[k]
        lt = f and coef[k, 12] > 0
        facing[k], lit[k] = f, lt
        scale[k] = brightness * coef[k, 12] * np.float64(tri_alb[k]) if lt else 0.0


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _candidate_samples(cand, offs, width, height, oid, prim, shadow, tri_off, tri_alb, img,
                       img_ok, tri_facing, tri_scale, s_tri, s_scale, amb,
                       ok):  # pragma: no cover - numba
    """Sub-samples of the CANDIDATES pixels ``cand``: the nearest of the triangles hit by the
    pixel's in-image 3x3 centre rays that contains each sample in the image (``s_tri`` (S, K),
    global triangle), its weight scale ``s_scale`` (``tri_scale``; 0 where the pixel is in
    shadow) and the pixel's ambient ``amb`` (K,). The triangle tables are
    :func:`_triangle_tables`'. ``ok[j]`` False where some sample lies in none of them: that
    pixel is traced instead."""
    n_s = offs.shape[0]
    chunk = 64
    for c in numba.prange((cand.shape[0] + chunk - 1) // chunk):
        ks = np.empty(9, np.int64)
        for j in range(c * chunk, min((c + 1) * chunk, cand.shape[0])):
            i = cand[j]
            y = i // width
            x = i - y * width
            n_k = 0  # the distinct triangles hit by the in-image 3x3 centre rays
            for yy in range(max(y - 1, 0), min(y + 2, height)):
                for xx in range(max(x - 1, 0), min(x + 2, width)):
                    q = yy * width + xx
                    k = tri_off[oid[q]] + prim[q]
                    new = img_ok[k]
                    for m in range(n_k):
                        new &= ks[m] != k
                    if new:
                        ks[n_k] = k
                        n_k += 1
            ok[j] = True
            amb_sum = 0.0
            for s in range(n_s):
                sx, sy = x + offs[s, 0], y + offs[s, 1]
                best_iz, best_k = 0.0, -1
                for m in range(n_k):
                    e = img[ks[m]]
                    inside = ((e[0] * sx + e[1] * sy + e[2] >= 0)
                              & (e[3] * sx + e[4] * sy + e[5] >= 0)
                              & (e[6] * sx + e[7] * sy + e[8] >= 0))
                    iz = e[9] * sx + e[10] * sy + e[11]
                    if inside and iz > best_iz:
                        best_iz, best_k = iz, ks[m]
                if best_k < 0:
                    ok[j] = False
                    break
                s_tri[s, j] = best_k
                s_scale[s, j] = 0.0 if shadow[i] else tri_scale[best_k]
                amb_sum += np.float64(tri_alb[best_k]) if tri_facing[best_k] else 0.0
            amb[j] = amb_sum / n_s


@numba.njit(cache=True, error_model="numpy")
def _keep_seams(cand, ok, s_tri, s_scale, s_amb, cls, amb, seam, seam_tri,
                seam_scale):  # pragma: no cover - numba
    """The candidates with ``ok`` become seam pixels (``seam``, ``seam_tri``, ``seam_scale``
    in order; their ``amb`` set), the others TRACED in ``cls``."""
    n = 0
    for j in range(cand.shape[0]):
        i = cand[j]
        if ok[j]:
            seam[n] = i
            amb[i] = s_amb[j]
            n += 1
        else:
            cls[i] = TRACED
    for s in range(s_tri.shape[0]):  # row by row: contiguous reads and writes
        n = 0
        row_tri, row_scale, out_tri, out_scale = s_tri[s], s_scale[s], seam_tri[s], seam_scale[s]
        for j in range(cand.shape[0]):
            if ok[j]:
                out_tri[n] = row_tri[j]
                out_scale[n] = row_scale[j]
                n += 1


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _sample_dirs(sel, offs, cam, rot, d64, d32):  # pragma: no cover - numba
    """Unit world directions of the sub-samples of pixels ``sel`` of a pinhole camera:
    sample s of pixel j is row s * len(sel) + j of float64 ``d64`` and row j * S + s of its
    float32 ``d32`` (the rays cast: a pixel's samples side by side trace faster)."""
    width = int(cam[3])
    n_sel = sel.shape[0]
    for j in numba.prange(n_sel):
        x, y = float(sel[j] % width), float(sel[j] // width)
        for s in range(offs.shape[0]):  # the arithmetic of Camera.ray_directions
            a, b = (x + offs[s, 0] - cam[1]) / cam[0], (y + offs[s, 1] - cam[2]) / cam[0]
            dx = a * rot[0, 0] + b * rot[1, 0] + rot[2, 0]
            dy = a * rot[0, 1] + b * rot[1, 1] + rot[2, 1]
            dz = a * rot[0, 2] + b * rot[1, 2] + rot[2, 2]
            nrm = math.sqrt(dx * dx + dy * dy + dz * dz)
            m = s * n_sel + j
            d64[m, 0], d64[m, 1], d64[m, 2] = dx / nrm, dy / nrm, dz / nrm
            m32 = j * offs.shape[0] + s
            d32[m32, 0], d32[m32, 1], d32[m32, 2] = d64[m, 0], d64[m, 1], d64[m, 2]


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _sample_kernel(o, dirs, n_s, px, py, pz, oid, prim, alb, occ_p, tri_n, tri_d, tri_off,
                   proj, p_rot, p_t, p_c, idx, w, amb):  # pragma: no cover - numba
    """Projector lookup of traced sample rays (o, dirs (M, 3)): ray i = s * K + j (sample s
    of pixel j, K = M / n_s) has its hit in row j * n_s + s of the hit arrays."""
    n_sel = px.shape[0] // n_s
    pj = _projector_frame(proj, p_rot, p_t, p_c)
    for i in numba.prange(px.shape[0]):
        idx[i] = 0
        w[i] = 0.0
        amb[i] = 0.0
        s = i // n_sel
        h = (i - s * n_sel) * n_s + s
        if oid[h] < 0:
            continue
        k = tri_off[oid[h]] + prim[h]
        nx, ny, nz = tri_n[k, 0], tri_n[k, 1], tri_n[k, 2]
        ok, qx, qy, qz = _plane_hit(o[0], o[1], o[2], dirs[i, 0], dirs[i, 1], dirs[i, 2], nx, ny,
                                    nz, tri_d[k])
        if not ok:
            qx, qy, qz = float(px[h]), float(py[h]), float(pz[h])
        if ((o[0] - qx) * nx + (o[1] - qy) * ny + (o[2] - qz) * nz) <= 0:
            continue  # faces away from the camera
        amb[i] = alb[h]
        if occ_p[h]:
            continue
        sees, c, r, wt = _projector_light(qx, qy, qz, nx, ny, nz, pj)
        if sees:
            w[i] = wt * alb[h]
            idx[i] = int(_nearest_pixel(c, r, True, pj[1], pj[2]))


@numba.njit(cache=True, error_model="numpy")
def _store_sample_means(values, n_s, sel, out):  # pragma: no cover - numba
    """out[sel[j]] = float64 mean over s of values[s * K + j] (rounded to out's float32)."""
    n_sel = sel.shape[0]
    for j in range(n_sel):
        a = 0.0
        for s in range(n_s):
            a += values[s * n_sel + j]
        out[sel[j]] = a / n_s


@numba.njit(inline="always", error_model="numpy")
def _store_mean(kk, ww, ns, inv_s, pats, out, i):  # pragma: no cover - numba
    """out[t, i] = mean over samples s of ww[s] * pattern t at projector pixel kk[s]."""
    for t in range(out.shape[0]):  # each pattern is a gather + weighted sum
        a = 0.0
        for s in range(ns):
            a += ww[s] * pats[t, kk[s]]
        out[t, i] = a * inv_s


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _lookup_kernel(n_sub, width, tri, scale, coef, proj, seam, seam_tri, seam_scale, sel, s_idx,
                   s_w, pats, planes, out):  # pragma: no cover - numba
    """Radiance (T, N) of patterns (T, Hp*Wp), the mean over each pixel's n_sub x n_sub
    samples: PLANE pixels (tri >= 0) through their triangle's camera -> projector map
    (:func:`_plane_sample`, in blocks as in :func:`_gt_kernel` so that it vectorises),
    ``seam`` pixels through each sample's triangle (seam_tri, seam_scale: (S, K)), traced
    pixels ``sel`` from their samples (s_idx, s_w: (S, K)). ``planes``: the patterns' bits
    (:func:`_binary_planes`, one gather a sample for all patterns) or empty."""
    n_t = pats.shape[0]
    ns = n_sub * n_sub
    inv_s = 1.0 / ns
    off_x, off_y = np.empty(ns), np.empty(ns)
    for s in range(ns):
        off_x[s] = (s % n_sub + 0.5) / n_sub - 0.5
        off_y[s] = (s // n_sub + 0.5) / n_sub - 0.5
    pf, pw, ph = proj[0], proj[1], proj[2]
    height = tri.shape[0] // width
    binary = planes.shape[0] > 0
    for y in numba.prange(height):
        # the triangle's map and scale, a sum, the samples' weights
        g = np.empty((14 + ns, _BLOCK))
        kk = np.empty((ns, _BLOCK), np.int64)  # the samples' flat projector pixels
        kb = np.empty((ns, _BLOCK), np.uint32)  # the samples' pattern bits
        yf = float(y)
        for x0 in range(0, width, _BLOCK):
            n = min(_BLOCK, width - x0)
            i0 = y * width + x0
            for j in range(n):  # gathers (scalar); pixels without a triangle get weight 0
                k = tri[i0 + j]
                kc = max(k, 0)
                for m in range(12):
                    g[m, j] = coef[kc, m]
                g[12, j] = scale[i0 + j] if k >= 0 else 0.0
            for s in range(ns):
                ox, oy = off_x[s], off_y[s]
                for j in range(n):  # vectorised
                    q = (g[0, j], g[1, j], g[2, j], g[3, j], g[4, j], g[5, j], g[6, j], g[7, j],
                         g[8, j], g[9, j], g[10, j], g[11, j])
                    f, g[14 + s, j] = _plane_sample(q, float(x0 + j) + ox, yf + oy, g[12, j],
                                                    pf, pw, ph)
                    kk[s, j] = int(f)
            if binary:
                for s in range(ns):  # one gather a sample for all patterns (scalar)
                    for j in range(n):
                        kb[s, j] = planes[kk[s, j]]
            for t in range(n_t):  # the weighted sums, pixels innermost
                pat, bit = pats[t], np.uint32(t)
                for j in range(n):
                    g[13, j] = 0.0
                for s in range(ns):
                    if binary:
                        for j in range(n):  # vectorised: weight * (0.0 or 1.0), exact
                            g[13, j] += g[14 + s, j] * np.float64((kb[s, j] >> bit) & 1)
                    else:
                        for j in range(n):  # pattern gathers (scalar)
                            g[13, j] += g[14 + s, j] * pat[kk[s, j]]
                for j in range(n):
                    out[t, i0 + j] = g[13, j] * inv_s
    chunk = 64
    for c in numba.prange((seam.shape[0] + chunk - 1) // chunk):
        kk = np.empty(ns, np.int64)
        ww = np.empty(ns)
        for j in range(c * chunk, min((c + 1) * chunk, seam.shape[0])):
            i = seam[j]
            y = i // width
            x = i - y * width
            for s in range(ns):
                f, ww[s] = _plane_sample(coef[seam_tri[s, j]], x + off_x[s], y + off_y[s],
                                         np.float64(seam_scale[s, j]), pf, pw, ph)
                kk[s] = int(f)
            _store_mean(kk, ww, ns, inv_s, pats, out, i)
    n_sel = sel.shape[0]
    for j in numba.prange(n_sel):
        i = sel[j]
        for t in range(n_t):
            a = 0.0
            for s in range(s_idx.shape[0]):
                a += s_w[s, j] * pats[t, s_idx[s, j]]
            out[t, i] = a / s_idx.shape[0]


# ---------------------------------------------------------------------------------------------
# Mitsuba scene
# ---------------------------------------------------------------------------------------------

ENV_KEEP_FREED_MEMORY = "ACTIVESTEREO_KEEP_FREED_MEMORY"
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters
_memory_kept = False


def _keep_freed_memory() -> None:
    """Ask glibc's malloc to keep up to 256 MB of freed memory for reuse (arrays up to 32 MB
    from its heap), once per process; ``ACTIVESTEREO_KEEP_FREED_MEMORY=0`` leaves malloc alone.

    A capture returns ~30 MB of fresh arrays (640 x 480). With glibc's defaults the freed
    arrays of the previous capture go back to the OS and every page of the next one is
    faulted in again (1.2 us a page on the reference VM: ~6 ms a capture)."""
    global _memory_kept
    if _memory_kept or os.environ.get(ENV_KEEP_FREED_MEMORY, "1") == "0":
        return
    _memory_kept = True
    if not sys.platform.startswith("linux"):
        return
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc
        return
    mallopt(_M_MMAP_THRESHOLD, 32 << 20)  # glibc's largest; setting it fixes both thresholds
    mallopt(_M_TRIM_THRESHOLD, 256 << 20)


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _triangle_normals(verts, faces, tri_v, tri_n):  # pragma: no cover - numba
    """Corners ``tri_v`` (F, 3, 3) and unit normals ``tri_n`` (F, 3) (right-handed in the
    corner order; 0 for a degenerate triangle) of ``faces`` (F, 3) into ``verts`` (V, 3)."""
    for k in numba.prange(faces.shape[0]):
        for v in range(3):
            for c in range(3):
                tri_v[k, v, c] = verts[faces[k, v], c]
        ax, ay, az = (tri_v[k, 1, 0] - tri_v[k, 0, 0], tri_v[k, 1, 1] - tri_v[k, 0, 1],
                      tri_v[k, 1, 2] - tri_v[k, 0, 2])
        bx, by, bz = (tri_v[k, 2, 0] - tri_v[k, 0, 0], tri_v[k, 2, 1] - tri_v[k, 0, 1],
                      tri_v[k, 2, 2] - tri_v[k, 0, 2])
        nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        norm = math.sqrt(nx * nx + ny * ny + nz * nz)
        if norm > 0:
            nx, ny, nz = nx / norm, ny / norm, nz / norm
        else:
            nx, ny, nz = 0.0, 0.0, 0.0
        tri_n[k, 0], tri_n[k, 1], tri_n[k, 2] = nx, ny, nz


def _park_workers() -> None:
    """Stop drjit's idle workers spinning (they busy-wait ~20 ms after a kernel, taking a core
    from the numba kernels that follow): restarting the pool (~0.1 ms) puts them to sleep."""
    import drjit as dr

    n = dr.thread_count()
    if n > 0:
        dr.set_thread_count(0)
        dr.set_thread_count(n)


def _to_world(mi, R: np.ndarray, t: np.ndarray):
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = R, t
    return mi.ScalarTransform4f(np.linalg.inv(m) @ np.diag([-1.0, -1.0, 1.0, 1.0]))


def _sensor_dict(cam: Camera, spp: int) -> dict:
    if cam.dist is not None:
        raise ValueError(f"{cam.name} camera has lens distortion: Mitsuba's perspective sensor "
                         f"cannot render it; use RenderSettings(method='lookup')")
    mi = backend.mitsuba()
    w, h = cam.width, cam.height
    return {
        "type": "perspective",
        "fov": math.degrees(2 * math.atan(w / (2 * cam.f))),
        "fov_axis": "x",
        "principal_point_offset_x": ((w - 1) / 2 - cam.cx) / w,
        "principal_point_offset_y": ((h - 1) / 2 - cam.cy) / h,
        "near_clip": 1e-3,
        "far_clip": 1e4,
        "to_world": _to_world(mi, cam.R, cam.t),
        "sampler": {"type": "stratified", "sample_count": spp, "jitter": False},
        "film": {"type": "hdrfilm", "width": w, "height": h, "rfilter": {"type": "box"},
                 "pixel_format": "luminance", "sample_border": False},
    }


class _MiScene:
    """A Scene in Mitsuba (optionally with the rig's cameras and projector for real renders)."""

    def __init__(self, scene: Scene, frame: int = 0, rig: Rig | None = None,
                 pattern: np.ndarray | None = None, spp: int = 1):
        if not isinstance(scene, Scene):
            raise ValueError(f"expected a scenes.scene.Scene, got {type(scene).__name__}")
        if not scene.objects:
            raise ValueError(f"scene {scene.name!r} has no objects")
        mi = backend.mitsuba()
        self.mi = mi
        self.scene_data = scene
        verts = [o.vertices_at(frame) for o in scene.objects]
        self.meshes = [self._mesh(i, o, v) for i, (o, v) in enumerate(zip(scene.objects, verts,
                                                                          strict=True))]
        self.albedo = np.array([float(o.albedo) for o in scene.objects], np.float32)
        self.textured = np.array([o.texture is not None and o.uv is not None
                                  for o in scene.objects], bool)
        d = {"type": "scene"}
        for i, m in enumerate(self.meshes):
            d[f"obj{i}"] = m
        if rig is not None:
            d["cam0"] = _sensor_dict(rig.left, spp)
            d["cam1"] = _sensor_dict(rig.right, spp)
            p = rig.projector
            d["proj"] = {
                "type": "projector",
                "irradiance": {"type": "bitmap", "data": mi.TensorXf(pattern[..., None]),
                               "raw": True, "filter_type": "nearest", "wrap_mode": "clamp"},
                "scale": p.brightness,
                "fov": p.fov_x,
                "fov_axis": "x",
                "to_world": _to_world(mi, p.R, p.t),
            }
            d["integrator"] = {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0}
        self.scene = mi.load_dict(d, optimize=False)
        self.jit = not mi.variant().startswith("scalar")
        self.frame = None
        self._set_triangles(frame, verts)

    def _mesh(self, i, obj, verts):
        mi = self.mi
        faces = np.asarray(obj.faces)
        if verts.ndim != 2 or verts.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(f"object {obj.name!r}: vertices must be (V, 3) and faces (F, 3)")
        if len(faces) == 0 or faces.min() < 0 or faces.max() >= len(verts):
            raise ValueError(f"object {obj.name!r}: faces must index its {len(verts)} vertices")
        albedo = float(obj.albedo)
        if obj.texture is not None and obj.uv is not None:
            tex = (albedo * np.asarray(obj.texture, np.float32))[..., None]
            refl = {"type": "bitmap", "data": mi.TensorXf(np.ascontiguousarray(tex)),
                    "raw": True, "filter_type": "bilinear", "wrap_mode": "repeat"}
        else:
            refl = {"type": "uniform", "value": albedo}
        props = mi.Properties()
        props["bsdf"] = mi.load_dict({"type": "diffuse", "reflectance": refl})
        has_uv = obj.texture is not None and obj.uv is not None
        mesh = mi.Mesh(f"obj{i}", len(verts), len(faces), props=props,
                       has_vertex_texcoords=has_uv)
        params = mi.traverse(mesh)
        params["vertex_positions"] = type(params["vertex_positions"])(
            np.ascontiguousarray(verts, np.float32).ravel())
        params["faces"] = type(params["faces"])(np.ascontiguousarray(faces, np.uint32).ravel())
        if has_uv:
            params["vertex_texcoords"] = type(params["vertex_texcoords"])(
                np.ascontiguousarray(obj.uv, np.float32).ravel())
        params.update()
        return mesh

    def set_frame(self, frame: int) -> None:
        """Move the dynamic objects to ``frame`` (in place, no reload)."""
        if frame == self.frame:
            return
        objs = self.scene_data.objects
        verts = [o.vertices_at(frame) for o in objs]
        if self.frame is not None:
            moving = [i for i, o in enumerate(objs)
                      if not np.array_equal(o.transform(frame), o.transform(self.frame))]
            if moving:
                params = self.mi.traverse(self.scene)
                for i in moving:
                    key = f"obj{i}.vertex_positions"
                    params[key] = type(params[key])(
                        np.ascontiguousarray(verts[i], np.float32).ravel())
                params.update()
        self._set_triangles(frame, verts)

    def _set_triangles(self, frame: int, verts: list) -> None:
        """The float64 triangle tables of the objects with vertices ``verts`` at ``frame``."""
        objs = self.scene_data.objects
        n_faces = [len(o.faces) for o in objs]
        v_off = np.cumsum([0] + [len(v) for v in verts[:-1]])
        faces = np.concatenate([np.asarray(o.faces, np.int64) + off
                                for o, off in zip(objs, v_off, strict=True)])
        self.tri_v = np.empty((len(faces), 3, 3))
        self.tri_n = np.empty((len(faces), 3))
        _triangle_normals(np.concatenate(verts).astype(np.float64), faces, self.tri_v, self.tri_n)
        self.tri_d = np.ascontiguousarray(np.einsum("ij,ij->i", self.tri_n, self.tri_v[:, 0]))
        self.tri_off = np.cumsum([0] + n_faces[:-1]).astype(np.int64)
        self.tri_alb = np.repeat(self.albedo, n_faces)  # of each triangle's object
        self.frame = frame

    def set_pattern(self, pattern: np.ndarray) -> None:
        params = self.mi.traverse(self.scene)
        params["proj.irradiance.data"] = self.mi.TensorXf(np.ascontiguousarray(pattern[..., None]))
        params.update()

    def render(self, sensor: int, spp: int) -> np.ndarray:
        img = self.mi.render(self.scene, sensor=sensor, spp=spp)
        return np.array(img, dtype=np.float32).reshape(img.shape[0], img.shape[1], -1)[..., 0]

    # ---- ray casts -------------------------------------------------------------------------

    def trace(self, origin, targets, dirs=None, pinhole=None) -> dict:
        """Cast rays from ``origin``: float32 unit ``dirs`` (M, 3), or every pixel centre of
        ``pinhole`` = (width, height, f, cx, cy, R world->camera). Each hit is shadow-tested
        towards every point of ``targets``.

        Returns numpy arrays px, py, pz (float32 hit points), oid (int32 object index, -1 =
        no hit), prim (int32 triangle index), albedo (float32), occ (K, M) bool.
        """
        return self.trace_many([(origin, targets, dirs, pinhole)])[0]

    def trace_many(self, jobs) -> list[dict]:
        """:meth:`trace` of several (origin, targets, dirs, pinhole) jobs, cast together (one
        Mitsuba call) where they are alike: all ``dirs`` or all ``pinhole``, as many targets."""
        if not self.jit:
            return [self._trace_scalar(*self._scalar_job(*j)) for j in jobs]
        kinds = {(j[2] is None, len(j[1])) for j in jobs}
        if len(kinds) > 1:
            return [self._trace_jit([j])[0] for j in jobs]
        return self._trace_jit(jobs)

    @staticmethod
    def _scalar_job(origin, targets, dirs, pinhole):
        if dirs is None:
            w, h, f, cx, cy, rot = pinhole
            ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
            d = np.stack([(xs - cx) / f, (ys - cy) / f, np.ones_like(xs)], -1).reshape(-1, 3)
            d = d @ np.asarray(rot)
            dirs = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
        return origin, dirs, targets

    def _trace_jit(self, jobs):
        mi = self.mi
        import drjit as dr

        def op(v):
            return dr.opaque(mi.Float, float(v))

        pinholes = jobs[0][2] is None
        sizes = [len(j[2]) if not pinholes else j[3][0] * j[3][1] for j in jobs]
        offs = np.cumsum([0] + sizes)
        gi = dr.arange(mi.UInt32, int(offs[-1]))
        # lane -> job: per-job values are picked with selects on the lane index (one kernel)
        in_job = [None] + [gi >= dr.opaque(mi.UInt32, int(o)) for o in offs[1:-1]]

        def pick(values, cast=op):
            out = cast(values[0])
            for k in range(1, len(values)):
                out = dr.select(in_job[k], cast(values[k]), out)
            return out

        if not pinholes:
            d = np.concatenate([np.asarray(j[2], np.float32) for j in jobs]) if len(jobs) > 1 \
                else np.asarray(jobs[0][2], np.float32)
            direction = mi.Vector3f(mi.Float(np.ascontiguousarray(d[:, 0])),
                                    mi.Float(np.ascontiguousarray(d[:, 1])),
                                    mi.Float(np.ascontiguousarray(d[:, 2])))
        else:
            ph = [j[3] for j in jobs]
            i = gi - pick(offs[:-1], lambda v: dr.opaque(mi.UInt32, int(v)))
            w = pick([q[0] for q in ph], lambda v: dr.opaque(mi.UInt32, int(v)))
            f = pick([q[2] for q in ph])
            a = (mi.Float(i % w) - pick([q[3] for q in ph])) / f
            b = (mi.Float(i // w) - pick([q[4] for q in ph])) / f
            r = [[pick([np.asarray(q[5])[u, v] for q in ph]) for v in range(3)]
                 for u in range(3)]
            direction = dr.normalize(mi.Vector3f(r[0][0] * a + r[1][0] * b + r[2][0],
                                                 r[0][1] * a + r[1][1] * b + r[2][1],
                                                 r[0][2] * a + r[1][2] * b + r[2][2]))
        origin = mi.Point3f(*(pick([j[0][c] for j in jobs]) for c in range(3)))
        targets = [mi.Point3f(*(pick([j[1][k][c] for j in jobs]) for c in range(3)))
                   for k in range(len(jobs[0][1]))]
        ray = mi.Ray3f(origin, direction)
        # coherent packets, like Mitsuba's camera rays: pixel-centre grids, and sub-samples
        # ordered pixel by pixel. A ray exactly through a mesh edge may land on either side
        # depending on its packet; the packets follow from the inputs, so renders repeat.
        coherent = True
        pi = self.scene.ray_intersect_preliminary(ray, coherent)
        valid = pi.is_valid()
        # the shape's registry id, mapped to the object index in numpy: comparing with each
        # mesh pointer would bake the pointers into the kernel (a recompile per new scene)
        sid = dr.select(valid, dr.reinterpret_array(mi.UInt32, pi.shape), 0)
        t = dr.select(valid, pi.t, 0.0)
        p = ray.o + ray.d * t
        # shadow rays start a hair in front of the surface (pulled back towards the camera),
        # so they cannot hit the surface they start on when it faces the target
        start = ray.o + ray.d * (t * (1.0 - 1e-5))
        occ = []
        for tgt in targets:
            to = tgt - start
            dist = dr.norm(to)
            occ.append(self.scene.ray_test(mi.Ray3f(start, to / dist, dist * (1.0 - 1e-5)),
                                           coherent, valid))
        prim = mi.Int32(pi.prim_index)
        alb = None
        if self.textured.any():  # uniform albedos come from the table, no BSDF call
            si = pi.compute_surface_interaction(ray)
            alb = dr.select(valid, si.bsdf().eval_diffuse_reflectance(si, valid)[0], 0.0)
        lut, alb_table = self._oid_table()
        # shifted table: 0 = no hit / another shape, so masked-off lanes (0) read as -1
        oid = dr.gather(mi.Int32, lut, sid, sid < dr.width(lut)) - 1
        if alb is None:
            alb = dr.gather(mi.Float, alb_table, oid, oid >= 0)
        dr.eval(p, oid, prim, alb, *occ)
        res = {"px": p.x.numpy(), "py": p.y.numpy(), "pz": p.z.numpy(), "oid": oid.numpy(),
               "prim": prim.numpy(), "albedo": alb.numpy(), "occ": [o_.numpy() for o_ in occ]}
        _park_workers()
        if len(jobs) == 1:
            return [res]
        return [{k: ([o_[lo:hi] for o_ in v] if k == "occ" else v[lo:hi])
                 for k, v in res.items()} for lo, hi in zip(offs[:-1], offs[1:], strict=True)]

    def _oid_table(self):
        """drjit tables: shape registry id -> object index + 1 (0: no hit or another shape),
        and object index -> albedo."""
        if getattr(self, "_oid_lut", None) is None:
            mi = self.mi
            import drjit as dr

            ids = [int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(m))[0]) for m in self.meshes]
            lut = np.zeros(max(ids) + 1, np.int32)
            lut[ids] = np.arange(1, len(ids) + 1, dtype=np.int32)
            self._oid_lut = (mi.Int32(lut), mi.Float(self.albedo))
        return self._oid_lut

    def _trace_scalar(self, origin, dirs, targets):
        mi = self.mi
        n = len(dirs)
        out = {"px": np.zeros(n, np.float32), "py": np.zeros(n, np.float32),
               "pz": np.zeros(n, np.float32), "oid": np.full(n, -1, np.int32),
               "prim": np.zeros(n, np.int32), "albedo": np.zeros(n, np.float32),
               "occ": [np.zeros(n, bool) for _ in targets]}
        ids = {m.id(): i for i, m in enumerate(self.meshes)}
        o = mi.Point3f(*(float(v) for v in origin))
        tgts = [mi.Point3f(*(float(v) for v in t)) for t in targets]
        import drjit as dr

        for i in range(n):
            d = mi.Vector3f(*(float(v) for v in dirs[i]))
            si = self.scene.ray_intersect(mi.Ray3f(o, d))
            if not si.is_valid():
                continue
            out["px"][i], out["py"][i], out["pz"][i] = si.p
            out["oid"][i] = ids.get(si.shape.id(), -1)
            out["prim"][i] = int(si.prim_index)
            out["albedo"][i] = float(si.bsdf().eval_diffuse_reflectance(si)[0])
            start = o + d * (si.t * (1.0 - 1e-5))
            for k, t in enumerate(tgts):
                to = t - start
                dist = dr.norm(to)
                out["occ"][k][i] = bool(self.scene.ray_test(
                    mi.Ray3f(start, to / dist, dist * (1.0 - 1e-5))))
        return out


# ---------------------------------------------------------------------------------------------
# Light transport and ground truth of one view
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class LightTransport:
    """Projector lookup of one view: any pattern image is ``render(patterns)``.

    Samples on a known triangle are mapped exactly through that triangle's camera ->
    projector homography ``coef`` at render time: all samples of the pixels with ``tri`` >= 0,
    and of the ``seam`` pixels each sample through its own triangle ``seam_tri`` (S, K) with
    weight scale ``seam_scale`` (S, K). The other pixels (``sel``) keep their traced samples:
    ``s_idx`` int32 (S, K) flat projector pixel (row * Wp + col) and ``s_w`` float32 (S, K)
    radiance per unit pattern value.
    ambient: float32 (H, W) albedo seen in each pixel (mean over the samples).
    """

    n_sub: int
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
        return self._render(flat, _binary_planes(flat))

    def _render(self, flat: np.ndarray, planes: np.ndarray) -> np.ndarray:
        """:meth:`render` of C-contiguous float32 patterns ``flat`` (T, Hp*Wp) with their
        :func:`_binary_planes`."""
        out = np.empty((len(flat), self.tri.shape[0]), np.float32)
        _lookup_kernel(self.n_sub, self.shape[1], self.tri, self.scale, self.coef, self.proj,
                       self.seam, self.seam_tri, self.seam_scale, self.sel, self.s_idx,
                       self.s_w, flat, planes, out)
        return out.reshape(len(flat), *self.shape)


def _view_cameras(rig: Rig, view: str) -> tuple[Camera, Camera]:
    if view == "left":
        return rig.left, rig.right
    if view == "right":
        return rig.right, rig.left
    raise ValueError(f"view must be 'left' or 'right', got {view!r}")


def _proj_args(rig: Rig):
    p = rig.projector
    return (np.array([p.focal, p.width, p.height, p.brightness], np.float64), p.R, p.t,
            p.center)


def _cam_args(cam: Camera):
    return np.array([cam.f, cam.cx, cam.cy, cam.width, cam.height, 1.0 / cam.f], np.float64)


def _triangle_maps(cam: Camera, rig: Rig) -> tuple:
    """(m, q0, g) of the exact per-triangle maps from camera pixel X = (x, y, 1) to the
    projector, each triangle's [Q (9, row-major), N (3), n . c_p - D] computed by
    :func:`_triangle_tables`.

    With the camera ray d = M X (M = R^T K^-1), the triangle plane n . p = D and k = D - n . o:
    the hit is p = o + k M X / (N . X) with N = n^T M, so the projector-frame point is
    q = Q X / (N . X) with Q = q0 N^T + k G (q0 = R_p o + t_p, G = R_p M): column
    f_p (Q_0 . X) / (Q_2 . X) + c_x and row alike, z_p = (Q_2 . X) / (N . X), and
    n . l = n . c_p - D is constant, so the weight is brightness * (n . c_p - D) * z_p**-3.
    """
    p = rig.projector
    m = cam.R.T @ np.linalg.inv(cam.K)
    return np.ascontiguousarray(m), p.R @ cam.center + p.t, np.ascontiguousarray(p.R @ m)


def _sub_offsets(spp: int) -> np.ndarray:
    """(spp, 2) sub-pixel offsets (x, y) of the samples: sample s = (s % n, s // n)."""
    return _sub_offsets_of(spp).copy()


@functools.cache
def _sub_offsets_of(spp: int) -> np.ndarray:
    n = math.isqrt(spp)
    o = (np.arange(n) + 0.5) / n - 0.5
    return np.stack(np.meshgrid(o, o), -1).reshape(-1, 2)


def _trace_view_in(mis: _MiScene, rig: Rig, view: str, spp: int):
    return _trace_views_in(mis, rig, (view,), spp)[0]


def _trace_views_in(mis: _MiScene, rig: Rig, views, spp: int) -> list:
    """[(LightTransport, ViewGroundTruth)] of ``views``; their rays are cast together (one
    Mitsuba call for the pixel centres, one for the sub-samples)."""
    jobs, dirs_all = [], []
    for view in views:
        cam, other = _view_cameras(rig, view)
        h, w = cam.shape
        targets = [rig.projector.center, other.center]
        if cam.dist is None:
            jobs.append((cam.center, targets, None, (w, h, cam.f, cam.cx, cam.cy, cam.R)))
            dirs_all.append(np.zeros((0, 3)))
        else:
            ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
            dirs = np.ascontiguousarray(cam.ray_directions(xs, ys).reshape(-1, 3))
            jobs.append((cam.center, targets, dirs.astype(np.float32), None))
            dirs_all.append(dirs)
    states = [_view_gt(mis, rig, view, spp, hits, dirs)
              for view, hits, dirs in zip(views, mis.trace_many(jobs), dirs_all, strict=True)]
    sub = [st for st in states if "d" in st]
    if sub:
        sub_hits = mis.trace_many([(st["cam"].center, [rig.projector.center], st["d32"], None)
                                   for st in sub])
        for st, hs in zip(sub, sub_hits, strict=True):
            _view_samples(mis, rig, st, hs)
    return [st["result"] if "result" in st else _view_transport(rig, st) for st in states]


def _no_seams(spp: int) -> tuple:
    """(seam, seam_tri, seam_scale) of a view without seam pixels."""
    return np.zeros(0, np.int32), np.zeros((spp, 0), np.int32), np.zeros((spp, 0), np.float32)


def _view_gt(mis: _MiScene, rig: Rig, view: str, spp: int, hits: dict, dirs) -> dict:
    """Ground truth of a view from its pixel-centre hits, and what its samples need."""
    cam, other = _view_cameras(rig, view)
    h, w = cam.shape
    n = h * w
    oid = np.ascontiguousarray(hits["oid"], np.int32)
    prim = np.ascontiguousarray(hits["prim"], np.int32)
    alb = np.ascontiguousarray(hits["albedo"], np.float32)
    f4 = np.float32
    n_w = n if spp == 1 else 0  # the centre rays' lookup is the transport of spp 1 only
    out = {k: np.empty(size, dt) for k, size, dt in (
        ("depth", n, f4), ("disp", n, f4), ("nonocc", n, bool), ("lit", n, bool),
        ("col", n, f4), ("row", n, f4), ("w", n_w, f4), ("idx", n_w, np.int32), ("amb", n, f4),
        ("obj", n, np.int16))}
    nrm = np.empty((n, 3), f4)
    _gt_kernel(_cam_args(cam), cam.R, cam.t, cam.center, dirs, hits["px"], hits["py"],
               hits["pz"], oid, prim, alb, hits["occ"][0], hits["occ"][1], mis.tri_n,
               mis.tri_d, mis.tri_off, *_proj_args(rig), _cam_args(other), other.R, other.t,
               other.center, view == "left", spp == 1, out["depth"], out["disp"], out["nonocc"],
               out["lit"], out["col"], out["row"], nrm, out["w"], out["idx"], out["amb"],
               out["obj"])
    if other.dist is not None:  # the kernel projected through a pinhole: redo with distortion
        valid = oid >= 0
        xs = np.tile(np.arange(w, dtype=np.float64), h)[valid]
        ys = np.repeat(np.arange(h, dtype=np.float64), w)[valid]
        pts = cam.backproject(xs, ys, out["depth"][valid].astype(np.float64))
        uv = other.project(pts)
        inside = ((uv[:, 0] >= -0.5) & (uv[:, 0] < other.width - 0.5)
                  & (uv[:, 1] >= -0.5) & (uv[:, 1] < other.height - 0.5))
        facing = np.einsum("ij,ij->i", other.center - pts, nrm[valid].astype(np.float64)) > 0
        out["disp"][valid] = xs - uv[:, 0] if view == "left" else uv[:, 0] - xs
        out["nonocc"][valid] = inside & facing & ~hits["occ"][1][valid]
    gt = ViewGroundTruth(
        depth=out["depth"].reshape(h, w),
        disparity=out["disp"].reshape(h, w),
        nonoccluded=out["nonocc"].reshape(h, w),
        lit=out["lit"].reshape(h, w),
        proj_col=out["col"].reshape(h, w),
        proj_row=out["row"].reshape(h, w),
        normals=nrm.reshape(h, w, 3),
        object_id=out["obj"].reshape(h, w),
    )
    pshape = (rig.projector.height, rig.projector.width)
    proj = _proj_args(rig)[0]
    if spp == 1:
        lit_px = np.flatnonzero(out["lit"]).astype(np.int32)
        lt = LightTransport(1, np.full(n, -1, np.int32), np.zeros(n, np.float32),
                            np.zeros((1, 13)), proj, *_no_seams(1), lit_px,
                            out["idx"][lit_px][None],
                            out["w"][lit_px][None], out["amb"].reshape(h, w), (h, w), pshape)
        return {"result": (lt, gt)}
    if cam.dist is None:
        cls, tri, scale, coef, seam, seam_tri, seam_scale = _sample_shortcuts(
            mis, rig, cam, spp, oid, prim, hits["occ"][0], out["amb"])
    else:  # distorted camera: every sample is traced
        cls, tri, scale = np.full(n, TRACED, np.int8), np.full(n, -1, np.int32), np.zeros(n, f4)
        coef = np.zeros((1, 13))
        seam, seam_tri, seam_scale = _no_seams(spp)
    sel = np.flatnonzero(cls == TRACED).astype(np.int32)
    st = {"cam": cam, "gt": gt, "spp": spp, "tri": tri, "scale": scale, "coef": coef,
          "seam": seam, "seam_tri": seam_tri, "seam_scale": seam_scale, "sel": sel,
          "amb": out["amb"],
          "s_idx": np.zeros((spp, len(sel)), np.int32),
          "s_w": np.zeros((spp, len(sel)), np.float32)}
    if len(sel):
        offs = _sub_offsets(spp)
        if cam.dist is None:
            d = np.empty((spp * len(sel), 3))
            d32 = np.empty((spp * len(sel), 3), np.float32)
            _sample_dirs(sel, offs, _cam_args(cam), cam.R, d, d32)
        else:
            sx = (sel % w)[None, :] + offs[:, :1]
            sy = (sel // w)[None, :] + offs[:, 1:]
            d = np.ascontiguousarray(cam.ray_directions(sx, sy).reshape(-1, 3))
            d32 = np.ascontiguousarray(d.reshape(spp, len(sel), 3).transpose(1, 0, 2)
                                       .reshape(-1, 3), np.float32)
        st["d"], st["d32"] = d, d32
    return st


def _sample_shortcuts(mis: _MiScene, rig: Rig, cam: Camera, spp: int, oid, prim, shadow,
                      amb) -> tuple:
    """Which sub-samples of a pinhole view need no ray: (cls, tri, scale, coef, seam, seam_tri,
    seam_scale) as in :class:`LightTransport`; ``amb`` of the seam pixels is filled in."""
    h, w = cam.shape
    n = h * w
    n_tri = len(mis.tri_n)
    coef, img, img_ok = np.empty((n_tri, 13)), np.empty((n_tri, 12)), np.empty(n_tri, bool)
    facing, lit, tri_scale = np.empty(n_tri, bool), np.empty(n_tri, bool), np.empty(n_tri)
    _triangle_tables(_cam_args(cam), cam.R, cam.t, cam.center, *_triangle_maps(cam, rig),
                     rig.projector.center, mis.tri_v, mis.tri_n, mis.tri_d, mis.tri_alb,
                     float(rig.projector.brightness), coef, img, img_ok, facing, lit, tri_scale)
    cls, tri, scale = np.empty(n, np.int8), np.empty(n, np.int32), np.empty(n, np.float32)
    _pixel_classes(w, h, oid, prim, shadow, mis.textured, mis.tri_off, lit, tri_scale, cls, tri,
                   scale)
    cand = np.flatnonzero(cls == CANDIDATES).astype(np.int32)
    seam_tri = np.empty((spp, len(cand)), np.int32)
    seam_scale = np.empty((spp, len(cand)), np.float32)
    seam_amb = np.empty(len(cand), np.float32)
    ok = np.empty(len(cand), bool)
    _candidate_samples(cand, _sub_offsets(spp), w, h, oid, prim, shadow, mis.tri_off, mis.tri_alb,
                       img, img_ok, facing, tri_scale, seam_tri, seam_scale, seam_amb, ok)
    n_seam = int(np.count_nonzero(ok))
    seam = np.empty(n_seam, np.int32)
    kept_tri = np.empty((spp, n_seam), np.int32)
    kept_scale = np.empty((spp, n_seam), np.float32)
    _keep_seams(cand, ok, seam_tri, seam_scale, seam_amb, cls, amb, seam, kept_tri, kept_scale)
    return cls, tri, scale, coef, seam, kept_tri, kept_scale


def _view_samples(mis: _MiScene, rig: Rig, st: dict, hs: dict) -> None:
    """Projector lookup of a view's traced sub-samples (hits ``hs``), into ``st``."""
    d, spp = st["d"], st["spp"]
    s_amb = np.empty(len(d), np.float32)
    _sample_kernel(st["cam"].center, d, spp, hs["px"], hs["py"], hs["pz"],
                   np.ascontiguousarray(hs["oid"], np.int32),
                   np.ascontiguousarray(hs["prim"], np.int32),
                   np.ascontiguousarray(hs["albedo"], np.float32), hs["occ"][0],
                   mis.tri_n, mis.tri_d, mis.tri_off, *_proj_args(rig), st["s_idx"].reshape(-1),
                   st["s_w"].reshape(-1), s_amb)
    _store_sample_means(s_amb, spp, st["sel"], st["amb"])


def _view_transport(rig: Rig, st: dict):
    h, w = st["cam"].shape
    pshape = (rig.projector.height, rig.projector.width)
    lt = LightTransport(math.isqrt(st["spp"]), st["tri"], st["scale"], st["coef"],
                        _proj_args(rig)[0], st["seam"], st["seam_tri"], st["seam_scale"],
                        st["sel"], st["s_idx"], st["s_w"],
                        st["amb"].reshape(h, w), (h, w), pshape)
    return lt, st["gt"]


def trace_view(scene: Scene, rig: Rig, view: str = "left", *, frame: int = 0,
               spp: int = 4) -> tuple[LightTransport, ViewGroundTruth]:
    """Trace one camera view of ``scene`` at ``frame``.

    Returns (LightTransport, ViewGroundTruth): the pattern-independent lookup of the view and
    its exact ground truth. ``view`` is 'left' or 'right'; ``spp`` a perfect square.
    """
    RenderSettings(spp=spp)
    _view_cameras(rig, view)
    return _trace_view_in(_MiScene(scene, frame), rig, view, spp)


# ---------------------------------------------------------------------------------------------
# Public renders
# ---------------------------------------------------------------------------------------------

def _package_version() -> str:
    try:
        from importlib.metadata import version

        return version("activestereo")
    except Exception:  # noqa: BLE001 - not installed: still cache, under a fixed tag
        return "0+unknown"


def _key(scene: Scene, rig: Rig, pats: np.ndarray, frame: int, settings: RenderSettings) -> str:
    mi = backend.mitsuba()
    return cache_key({
        "kind": "clean", "format": RENDER_FORMAT, "scene": scene.fingerprint(),
        "rig": rig.fingerprint(), "patterns": _hash_array(pats), "frame": int(frame),
        "settings": settings.to_dict(), "package": _package_version(),
        "variant": backend.variant(), "mitsuba": mi.__version__,
    })


def _check_inputs(scene, rig, frame):
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be a scenes.scene.Scene (use scenes.load_scene(name)), got "
                         f"{type(scene).__name__}")
    if not isinstance(rig, Rig):
        raise ValueError(f"rig must be a sim.rig.Rig (e.g. Rig.default()), got "
                         f"{type(rig).__name__}")
    if isinstance(frame, bool) or int(frame) != frame or frame < 0:
        raise ValueError(f"frame must be an integer >= 0, got {frame!r}")


class _FrameRenderer:
    """Renders frames of one scene, building the Mitsuba scene only when first needed."""

    def __init__(self, scene: Scene, rig: Rig, settings: RenderSettings):
        _keep_freed_memory()
        self.scene, self.rig, self.settings = scene, rig, settings
        self.mis = None
        self.ref = None

    def render(self, pats: np.ndarray, frame: int, on_step=None) -> CleanRender:
        s = self.settings
        src = _blurred(pats, s.projector_blur)
        if s.method == "lookup":  # packed while the patterns are still in cache
            flat = np.ascontiguousarray(src.reshape(len(src), -1))
            planes = _binary_planes(flat)  # once for both views
        if self.mis is None:
            if s.method == "mitsuba":  # one scene with cameras and projector serves both
                self.ref = self.mis = _MiScene(self.scene, frame, self.rig, src[0], s.spp)
            else:
                self.mis = _MiScene(self.scene, frame)
        self.mis.set_frame(frame)
        views = dict(zip(("left", "right"),
                         _trace_views_in(self.mis, self.rig, ("left", "right"), s.spp),
                         strict=True))
        if on_step:
            on_step()
            on_step()
        if s.method == "lookup":
            rad = {v: views[v][0]._render(flat, planes) for v in views}
        else:
            rad = {"left": [], "right": []}
            for img in src:
                self.ref.set_pattern(img)
                rad["left"].append(self.ref.render(0, s.spp))
                rad["right"].append(self.ref.render(1, s.spp))
            _park_workers()
            rad = {v: np.stack(r) for v, r in rad.items()}
        return CleanRender(left=rad["left"], right=rad["right"],
                           ambient_left=views["left"][0].ambient,
                           ambient_right=views["right"][0].ambient,
                           gt_left=views["left"][1], gt_right=views["right"][1], frame=frame)


def _cached_frame(renderer: _FrameRenderer, store, pats, frame, on_step=None) -> CleanRender:
    key = None
    if store is not None:
        key = _key(renderer.scene, renderer.rig, pats, frame, renderer.settings)
        hit = store.get(key)
        if hit is not None:
            if on_step:
                on_step()
                on_step()
            return CleanRender.from_arrays(hit)
    clean = renderer.render(pats, frame, on_step)
    if store is not None:
        store.put(key, clean.to_arrays())
    return clean


def render_clean(scene: Scene, rig: Rig, patterns, frame: int = 0, *,
                 settings: RenderSettings = RenderSettings(), cache=False) -> CleanRender:
    """Noise-free render of ``scene`` at ``frame`` under every pattern, both cameras.

    Parameters
    ----------
    scene : scenes.scene.Scene.
    rig : sim.rig.Rig.
    patterns : PatternSet, (T, Hp, Wp) / (Hp, Wp) float array at the projector's resolution
        (values >= 0, 1 = full brightness), or None (projector off).
    frame : scene frame (dynamic scenes).
    settings : RenderSettings.
    cache : False (default), True (default cache folder), a folder or a RenderCache.

    Returns
    -------
    CleanRender: radiance float32 (T, H, W) per camera, ambient (albedo) images, and exact
    ground truth of both views.
    """
    _check_inputs(scene, rig, frame)
    pats = pattern_images(patterns, rig)
    return _cached_frame(_FrameRenderer(scene, rig, settings), resolve_cache(cache), pats,
                         int(frame))


def render_capture(scene: Scene, rig: Rig, patterns, *, n_frames: int | None = None,
                   sensor: SensorModel = DEFAULT_SENSOR, seed=0,
                   settings: RenderSettings = RenderSettings(), cache=True,
                   progress: bool = False) -> Capture:
    """Render a capture: N frames per camera, frame f lit by pattern f % T, sensor applied.

    Parameters
    ----------
    scene, rig, patterns, settings : as in :func:`render_clean`.
    n_frames : number of frames; default ``scene.n_frames`` for a dynamic scene, else T (one
        frame per pattern). Static scenes repeat the clean render of pattern f % T with fresh
        noise per frame; dynamic scenes move objects to frame f and render its own GT.
    sensor : SensorModel applied to every frame (:func:`sim.sensor.apply_sensor`).
    seed : int or sequence of ints; left and right frames use streams (seed, 0), (seed, 1).
    cache : True (default folder), False, a folder or a RenderCache; clean renders are
        cached, the sensor is always re-applied.
    progress : show a tqdm bar on stderr.

    Returns
    -------
    Capture.
    """
    _check_inputs(scene, rig, 0)
    pats = pattern_images(patterns, rig)
    n_pat = len(pats)
    dynamic = scene.is_dynamic
    if n_frames is None:
        n_frames = scene.n_frames if dynamic else n_pat
    if isinstance(n_frames, bool) or int(n_frames) != n_frames or n_frames < 1:
        raise ValueError(f"n_frames must be an integer >= 1, got {n_frames!r}")
    n_frames = int(n_frames)
    store = resolve_cache(cache)
    renderer = _FrameRenderer(scene, rig, settings)
    pattern_index = np.arange(n_frames) % n_pat
    bar = None
    steps = 2 * (n_frames if dynamic else 1)
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc=f"render {scene.name}", unit="view", leave=False)
    tick = bar.update if bar is not None else None
    if dynamic:
        cleans = [_cached_frame(renderer, store, pats[pattern_index[f]:pattern_index[f] + 1], f,
                                tick) for f in range(n_frames)]
        rad_l = np.stack([c.left[0] for c in cleans])
        rad_r = np.stack([c.right[0] for c in cleans])
        amb_l = np.stack([c.ambient_left for c in cleans])
        amb_r = np.stack([c.ambient_right for c in cleans])
        gt_l = tuple(c.gt_left for c in cleans)
        gt_r = tuple(c.gt_right for c in cleans)
    else:
        c = _cached_frame(renderer, store, pats, 0, tick)
        rad_l, rad_r = c.left[pattern_index], c.right[pattern_index]
        shape = (n_frames, *c.ambient_left.shape)
        amb_l = np.broadcast_to(c.ambient_left, shape)
        amb_r = np.broadcast_to(c.ambient_right, shape)
        gt_l, gt_r = (c.gt_left,) * n_frames, (c.gt_right,) * n_frames
    if bar is not None:
        bar.close()
    left, right = sensor_frames(rad_l, rad_r, amb_l, amb_r, sensor, seed)
    meta = {
        "scene": {"name": scene.name, "fingerprint": scene.fingerprint(),
                  "n_frames": scene.n_frames, "dynamic": dynamic,
                  "objects": [{"name": o.name, "albedo": float(o.albedo)}
                              for o in scene.objects]},
        "rig": rig.to_dict(),
        "patterns": _patterns_meta(patterns, pats),
        "pattern_index": pattern_index.tolist(),
        "sensor": sensor.to_dict(),
        "seed": seed if isinstance(seed, (int, np.integer)) else list(seed),
        "render": settings.to_dict(),
        "variant": backend.variant(),
        "mitsuba": backend.mitsuba().__version__,
        "package": _package_version(),
        "render_format": RENDER_FORMAT,
    }
    return Capture(left=left, right=right, radiance_left=rad_l, radiance_right=rad_r,
                   ambient_left=amb_l, ambient_right=amb_r, gt_left=gt_l, gt_right=gt_r,
                   pattern_index=pattern_index, rig=rig, sensor=sensor, seed=seed, meta=meta)


def render_reference(scene: Scene, rig: Rig, patterns, *, frame: int = 0, spp: int = 1,
                     reload_per_pattern: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Real Mitsuba renders (``direct`` integrator, projector emitter) of every pattern.

    The independent check of the lookup, and the benchmark's baseline: with
    ``reload_per_pattern`` the Mitsuba scene is rebuilt and reloaded for each pattern.
    Returns (left, right) float32 (T, H, W) radiance.
    """
    _check_inputs(scene, rig, frame)
    RenderSettings(spp=spp)
    pats = pattern_images(patterns, rig)
    left, right = [], []
    ref = None
    for img in pats:
        if ref is None or reload_per_pattern:
            ref = _MiScene(scene, frame, rig, img, spp)
        else:
            ref.set_pattern(img)
        left.append(ref.render(0, spp))
        right.append(ref.render(1, spp))
    _park_workers()  # after the renders, not between them: they share the warm pool
    return np.stack(left), np.stack(right)
