"""What the render kernels share: the camera and projector as kernel arguments, pixel rays,
plane hits, the projector's light on a surface point, and the surface response.

Frames and units (``docs/rig.md``): world = the left camera's OpenCV frame, metres; pixel
centres at integer (x, y); projector pixel (col, row) lights where floor(col + 0.5) falls.
Kernels take float64 geometry and are shared by every Mitsuba variant.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numba
import numpy as np

from sim.geometry import Camera, Rig


class CameraArgs(NamedTuple):
    """A pinhole camera as numba kernels take it.

    intrinsics: float64 (6,) = (f, cx, cy, W, H, 1/f) in px; rot: (3, 3) world -> camera;
    t: (3,) world -> camera translation (m); center: (3,) camera centre in the world (m).
    """

    intrinsics: np.ndarray
    rot: np.ndarray
    t: np.ndarray
    center: np.ndarray


class ProjectorArgs(NamedTuple):
    """The projector as numba kernels take it.

    intrinsics: float64 (4,) = (f px, W px, H px, brightness); rot, t: world -> projector;
    center: (3,) projector centre in the world (m).
    """

    intrinsics: np.ndarray
    rot: np.ndarray
    t: np.ndarray
    center: np.ndarray


def camera_args(cam: Camera) -> CameraArgs:
    """``cam`` as :class:`CameraArgs` (its pinhole part; distortion is the caller's)."""
    return CameraArgs(np.array([cam.f, cam.cx, cam.cy, cam.width, cam.height, 1.0 / cam.f],
                               np.float64), cam.R, cam.t, cam.center)


def projector_args(rig: Rig) -> ProjectorArgs:
    """``rig.projector`` as :class:`ProjectorArgs`."""
    p = rig.projector
    return ProjectorArgs(np.array([p.focal, p.width, p.height, p.brightness], np.float64), p.R,
                         p.t, p.center)


def view_cameras(rig: Rig, view: str) -> tuple[Camera, Camera]:
    """(the camera of ``view``, the other camera); ``view`` is 'left' or 'right'."""
    if view == "left":
        return rig.left, rig.right
    if view == "right":
        return rig.right, rig.left
    raise ValueError(f"view must be 'left' or 'right', got {view!r}")


def triangle_maps(cam: Camera, rig: Rig) -> tuple:
    """(m, q0, g) of the exact per-triangle maps from camera pixel X = (x, y, 1) to the
    projector, each triangle's [Q (9, row-major), N (3), n . c_p - D] computed by
    :func:`sim.render.shortcuts.triangle_tables`.

    With the camera ray d = M X (M = R^T K^-1), the triangle plane n . p = D and k = D - n . o:
    the hit is p = o + k M X / (N . X) with N = n^T M, so the projector-frame point is
    q = Q X / (N . X) with Q = q0 N^T + k G (q0 = R_p o + t_p, G = R_p M): column
    f_p (Q_0 . X) / (Q_2 . X) + c_x and row alike, z_p = (Q_2 . X) / (N . X), and
    n . l = n . c_p - D is constant, so the weight is brightness * (n . c_p - D) * z_p**-3.
    """
    p = rig.projector
    m = cam.R.T @ np.linalg.inv(cam.K)
    return np.ascontiguousarray(m), p.R @ cam.center + p.t, np.ascontiguousarray(p.R @ m)


def sub_offsets(spp: int) -> np.ndarray:
    """(spp, 2) sub-pixel offsets (x, y) of the samples: sample s = (s % n, s // n)."""
    return _sub_offsets_of(spp).copy()


@functools.cache
def _sub_offsets_of(spp: int) -> np.ndarray:
    n = math.isqrt(spp)
    o = (np.arange(n) + 0.5) / n - 0.5
    return np.stack(np.meshgrid(o, o), -1).reshape(-1, 2)


#: the stream tag of the sub-samples' jitter keys (apart from the paths' of sim.render.path)
JITTER_STREAM = 0x5B


def jitter_key(seed: int | None, view: int) -> np.ndarray:
    """uint64 (1,) the key of the jittered sub-samples of one view (``view`` 0 left, 1 right)
    of a Monte Carlo render seeded by ``seed`` (``transport='path'``: its ``path_seed``); 0,
    the cell centres, for ``seed`` None (:func:`cell_jitter`)."""
    if seed is None:
        return np.zeros(1, np.uint64)
    k = np.random.SeedSequence([int(seed), int(view), JITTER_STREAM]).generate_state(1, np.uint64)
    return k | np.uint64(1 << 63)  # never 0


_GOLDEN, _MIX = np.uint64(0x9E3779B97F4A7C15), np.uint64(0xD1B54A32D192ED03)
_M1, _M2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31 = np.uint64(30), np.uint64(27), np.uint64(31)
_S40, _S16, _LOW24 = np.uint64(40), np.uint64(16), np.uint64(0xFFFFFF)


@numba.njit(inline="always", error_model="numpy")
def cell_jitter(key, pixel, s):  # pragma: no cover - numba
    """(jx, jy) float64 in [-1/2, 1/2): sample ``s`` of flat ``pixel`` moved within its grid
    cell, in cells, uniform and independent per (pixel, sample): a splitmix64 hash of
    (``key``, pixel, s) (:func:`cell_jitters`: for arrays of pixels). (0, 0), the cell
    centre, for ``key`` 0. Jittered strata: unbiased where an edge cuts a pixel, with the
    noise of stratified sampling (falling as n^-3/2 per pixel for an edge)."""
    if key == 0:
        return 0.0, 0.0
    h = key + np.uint64(pixel) * _GOLDEN + np.uint64(s) * _MIX
    h = (h ^ (h >> _S30)) * _M1
    h = (h ^ (h >> _S27)) * _M2
    h = h ^ (h >> _S31)
    return (float(h >> _S40) * 5.9604644775390625e-08 - 0.5,
            float((h >> _S16) & _LOW24) * 5.9604644775390625e-08 - 0.5)


def cell_jitters(key: np.ndarray, pixels: np.ndarray, spp: int) -> tuple:
    """(jx, jy) float64 (spp, K): :func:`cell_jitter` of every sample of ``pixels`` (K,) for
    the key ``key`` (uint64 (1,), :func:`jitter_key`)."""
    out = np.empty((2, spp, len(pixels)))
    _cell_jitters(key, np.ascontiguousarray(pixels, np.int64), out)
    return out[0], out[1]


@numba.njit(cache=True, error_model="numpy")
def _cell_jitters(key, pixels, out):  # pragma: no cover - numba
    k = key[0]
    for j in range(pixels.shape[0]):
        for s in range(out.shape[1]):
            out[0, s, j], out[1, s, j] = cell_jitter(k, pixels[j], s)


@numba.njit(inline="always", error_model="numpy")
def jittered_offset(offset, jitter, n_sub):  # pragma: no cover - numba
    """A sub-sample's offset (px) from its pixel centre: its cell centre's ``offset``
    (:func:`sub_offsets`) moved by ``jitter`` (cells, :func:`cell_jitter`) in the ``n_sub`` x
    ``n_sub`` grid; ``offset`` itself, bit for bit, for a jitter of 0."""
    return offset + jitter / n_sub


@numba.njit(inline="always", error_model="numpy")
def pixel_ray(x, y, cam, rot):  # pragma: no cover - numba
    """World direction (not normalised) through pixel (x, y); cam = (f, cx, cy, W, H, 1/f)."""
    a, b = (x - cam[1]) * cam[5], (y - cam[2]) * cam[5]
    return (rot[0, 0] * a + rot[1, 0] * b + rot[2, 0], rot[0, 1] * a + rot[1, 1] * b + rot[2, 1],
            rot[0, 2] * a + rot[1, 2] * b + rot[2, 2])


@numba.njit(inline="always", error_model="numpy")
def plane_hit(o0, o1, o2, dx, dy, dz, nx, ny, nz, d):  # pragma: no cover - numba
    """(ok, x, y, z): float64 intersection of ray o + t d with the plane n . x = d; ok is
    False (the point undefined) where the ray is parallel to it. Branch-free."""
    den = dx * nx + dy * ny + dz * nz
    t = (d - (o0 * nx + o1 * ny + o2 * nz)) / den
    return abs(den) >= 1e-12, o0 + t * dx, o1 + t * dy, o2 + t * dz


@numba.njit(inline="always", error_model="numpy")
def projector_frame(proj, p_rot, p_t, p_c):  # pragma: no cover - numba
    """The projector as one tuple of floats: (f, W, H, brightness, the rows of [R | t] (12),
    centre (3)). Kernels read it from registers: loads from the small arrays inside a loop
    would need run-time alias checks, and LLVM would not vectorise the loop."""
    return (proj[0], proj[1], proj[2], proj[3],
            p_rot[0, 0], p_rot[0, 1], p_rot[0, 2], p_t[0],
            p_rot[1, 0], p_rot[1, 1], p_rot[1, 2], p_t[1],
            p_rot[2, 0], p_rot[2, 1], p_rot[2, 2], p_t[2], p_c[0], p_c[1], p_c[2])


@numba.njit(inline="always", error_model="numpy")
def projector_light(qx, qy, qz, nx, ny, nz, pj):  # pragma: no cover - numba
    """(sees the projector, col, row, weight per unit albedo) of a surface point with normal
    n, branch-free; pj is :func:`projector_frame`. It sees the projector where it is in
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


#: Projector px added before rounding to the nearest pixel. On a plane at a "round" depth the
#: rig's rational pixel ratios put sample points exactly on pixel boundaries, where the two
#: views' float64 rounding (errors ~1e-12 px) would pick different pixels and so see different
#: patterns at the same point (a 0.06-px disparity bias with blurred patterns); the offset
#: makes every such tie fall the same way in every view (1e-7 px is 0.2 nm at 1.5 m).
TIE_BREAK_PX = 1e-7


@numba.njit(inline="always", error_model="numpy")
def nearest_pixel(col, row, ok, pw, ph):  # pragma: no cover - numba
    """Flat index (row * W + col, exact in float64) of the projector pixel nearest to
    (col, row), like the projector's ``filter_type='nearest'`` (ties broken upwards, the same
    way in every view: :data:`TIE_BREAK_PX`); 0 where not ``ok``."""
    cf = min(max(math.floor(col + 0.5 + TIE_BREAK_PX) if ok else 0.0, 0.0), pw - 1)
    rf = min(max(math.floor(row + 0.5 + TIE_BREAK_PX) if ok else 0.0, 0.0), ph - 1)
    return rf * pw + cf


@numba.njit(inline="always", error_model="numpy")
def plane_sample(q, sx, sy, sc, pf, pw, ph):  # pragma: no cover - numba
    """(flat projector pixel as float, weight) of camera sample (sx, sy) on the plane of a
    triangle with map ``q`` (its first 12 coefficients, :func:`triangle_maps`) and weight
    scale ``sc``, branch-free; weight 0 outside the projector image, behind it, or where sc
    is 0."""
    col, row, inside, w = plane_coords(q, sx, sy, sc, pf, pw, ph)
    return nearest_pixel(col, row, inside, pw, ph), w


@numba.njit(inline="always", error_model="numpy")
def plane_coords(q, sx, sy, sc, pf, pw, ph):  # pragma: no cover - numba
    """(col, row, inside, weight) of camera sample (sx, sy) on the plane of a triangle with
    map ``q`` and weight scale ``sc`` (:func:`plane_sample`): its continuous projector
    coordinates (px, centres at integers), whether the projector lights it, and its weight;
    (0, 0, False, 0) where it does not."""
    inv = 1.0 / (q[6] * sx + q[7] * sy + q[8])
    col = pf * (q[0] * sx + q[1] * sy + q[2]) * inv + (pw - 1) * 0.5
    row = pf * (q[3] * sx + q[4] * sy + q[5]) * inv + (ph - 1) * 0.5
    r = (q[9] * sx + q[10] * sy + q[11]) * inv  # 1 / projector depth
    inside = ((sc != 0.0) & (r > 0) & (col >= -0.5) & (col < pw - 0.5) & (row >= -0.5)
              & (row < ph - 0.5))
    # unlit: (0, 0), a safe place to read (NaN or far-off coordinates are not); selects, not
    # branches, so that the callers' loops still vectorise
    return ((col if inside else 0.0), (row if inside else 0.0), inside,
            (sc * r * r * r if inside else 0.0))


#: A blurred pattern is blurred and interpolated on a grid this many times finer than the
#: projector's (each projector pixel split into UP x UP): bilinear interpolation adds a
#: triangle of one grid pixel to the blur (sigma 0.41 grid px), 0.2 projector px here.
SMOOTH_UPSAMPLE = 2


@numba.njit(inline="always", error_model="numpy")
def fine_bilinear(pat, col, row, pw, ph, up):  # pragma: no cover - numba
    """Pattern ``pat`` (flat, up*Hp x up*Wp: the projector's pixels split ``up`` x ``up``) at
    projector coordinates (col, row), interpolated bilinearly between its pixel centres: a
    blurred pattern's irradiance is continuous on the surface."""
    return bilinear(pat, up * col + (up - 1) * 0.5, up * row + (up - 1) * 0.5, up * pw,
                    up * ph)


@numba.njit(inline="always", error_model="numpy")
def bilinear(pat, col, row, pw, ph):  # pragma: no cover - numba
    """Pattern ``pat`` (flat, ph x pw) interpolated bilinearly between pixel centres at
    (col, row) (clamped to the edge pixels)."""
    c = min(max(col, 0.0), pw - 1.0)
    r = min(max(row, 0.0), ph - 1.0)
    c0 = min(math.floor(c), pw - 2.0) if pw > 1 else 0.0
    r0 = min(math.floor(r), ph - 2.0) if ph > 1 else 0.0
    fc, fr = c - c0, r - r0
    i = int(r0 * pw + c0)
    dc = 1 if pw > 1 else 0
    dr = int(pw) if ph > 1 else 0
    top = pat[i] * (1.0 - fc) + pat[i + dc] * fc
    bottom = pat[i + dr] * (1.0 - fc) + pat[i + dr + dc] * fc
    return top * (1.0 - fr) + bottom * fr



# Pixels per block of the GT and lookup kernels. A block's inputs and outputs live in one
# scratch array of constant shape, so LLVM can prove its rows apart and vectorise the
# per-pixel arithmetic (with a dozen separate arrays it gives up: too many alias checks).
BLOCK = 64


@numba.njit(inline="always", error_model="numpy")
def surface_response(albedo, light):  # pragma: no cover - numba
    """Radiance towards the camera of a matte (Lambertian) surface of ``albedo`` that receives
    ``light`` (the projector's geometric weight brightness * cos_s / (z_p**2 cos_e), see
    :func:`projector_light`): the one place a surface's response to the projector is written,
    for every kernel. Its ambient image is the albedo itself (the response to uniform unit
    light). A new material changes this function, the scene's material and the Mitsuba BSDF
    (:func:`sim.render.mitsuba_scene.bsdf_dict`)."""
    return light * albedo
