"""The per-triangle shortcuts: which sub-samples of a pinhole view need no ray.

From the pixel-centre hits, each pixel is PLANE (its 3x3 neighbourhood hits one triangle with
one shadow state: its samples go through that triangle's exact camera -> projector map),
CANDIDATES (one object, at triangle seams and the image border: each sample goes through the
nearest neighbourhood triangle containing it) or TRACED (object and shadow edges, textures:
its samples are ray traced). ``docs/render-model.md`` gives the model.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from sim.geometry import Camera, Rig
from sim.render.mitsuba_scene import RayHits, Triangles
from sim.render.optics import (
    camera_args,
    cell_jitter,
    jittered_offset,
    sub_offsets,
    surface_response,
    triangle_maps,
)

__all__ = ["PLANE", "CANDIDATES", "TRACED", "TriangleTables", "Shortcuts", "sample_shortcuts",
           "pixel_classes", "triangle_tables", "candidate_samples", "keep_seams"]


class TriangleTables(NamedTuple):
    """Per triangle of a scene frame in one pinhole view (:func:`triangle_tables`): coef
    (F, 13) camera -> projector map [Q (9), N (3), n . c_p - D], image (F, 12) image edges and
    inverse depth, in_image (F,) bool, facing (F,) the camera, lit (F,) facing the camera and
    the projector, scale (F,) float64 lit weight scale (0 where not lit)."""

    coef: np.ndarray
    image: np.ndarray
    in_image: np.ndarray
    facing: np.ndarray
    lit: np.ndarray
    scale: np.ndarray

    @classmethod
    def empty(cls, n_tri: int) -> TriangleTables:
        return cls(np.empty((n_tri, 13)), np.empty((n_tri, 12)), np.empty(n_tri, bool),
                   np.empty(n_tri, bool), np.empty(n_tri, bool), np.empty(n_tri))


class Shortcuts(NamedTuple):
    """What :func:`sample_shortcuts` found for a view of H*W pixels: cls int8 (H*W,) PLANE /
    CANDIDATES / TRACED (CANDIDATES left unresolved become TRACED); tri int32 / scale float32
    (H*W,) each PLANE pixel's triangle and weight scale (-1 / 0 elsewhere); coef (F, 13) the
    triangles' maps; seam int32 (K,) seam pixels with seam_tri int32 / seam_scale float32
    (S, K) each sample's triangle and weight scale."""

    cls: np.ndarray
    tri: np.ndarray
    scale: np.ndarray
    coef: np.ndarray
    seam: np.ndarray
    seam_tri: np.ndarray
    seam_scale: np.ndarray


PLANE, CANDIDATES, TRACED = 0, 1, 2  # how a pixel's sub-samples are computed


@numba.njit(inline="always", error_model="numpy")
def _border_class(okey, width, height, x, y):  # pragma: no cover - numba
    c = okey[y * width + x]
    same = c >= 0
    for yy in range(max(y - 1, 0), min(y + 2, height)):
        for xx in range(max(x - 1, 0), min(x + 2, width)):
            same &= okey[yy * width + xx] == c
    return CANDIDATES if same else TRACED


_CLASS_ROWS = 16  # image rows per task of pixel_classes (plus one halo row above and below)


@numba.njit(parallel=True, cache=True, error_model="numpy")
def pixel_classes(width, height, hits, textured, tri_off, tables, cls, tri,
                  scale):  # pragma: no cover - numba
    """How each pixel's sub-samples are found, from the centre rays around it:

    PLANE where the full 3x3 neighbourhood hits one untextured triangle (or nothing) with one
    shadow state: the samples lie inside that triangle (convexity) and are mapped through its
    plane. CANDIDATES where the in-image neighbourhood hits one untextured object with one
    shadow state (triangle seams, the image border): each sample is matched against the
    neighbourhood's triangles (:func:`candidate_samples`). TRACED elsewhere (object edges,
    shadow edges, textures): the samples are ray traced.

    PLANE pixels out of shadow on a triangle lit by the projector (``tri_lit``, see
    :func:`triangle_tables`) get that triangle in ``tri`` and its ``tri_scale`` in ``scale``;
    all other pixels -1 and 0 (dark, or not PLANE). Whether each sample is inside the
    projector image is decided per sample at render time. ``hits`` are the pixel-centre
    :class:`RayHits` (occ[0]: in the projector's shadow), ``tables`` :class:`TriangleTables`."""
    oid, prim, shadow = hits.oid, hits.prim, hits.occ[0]  # by name, outside the prange loops
    tri_lit, tri_scale = tables.lit, tables.scale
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
def triangle_tables(view, maps, p_c, brightness, tris, out):  # pragma: no cover - numba
    """Per triangle k of ``tris``, in the pinhole camera ``view``, into ``out``
    (:class:`TriangleTables`): its camera -> projector map ``coef[k]`` (``maps`` = (m, q0, g)
    of :func:`~sim.render.optics.triangle_maps`), its image edges and inverse depth ``image[k]``
    (:func:`_image_triangle`; ``in_image[k]`` False where it has none), whether it faces the
    camera, whether it faces the camera and the projector (``lit``), and the weight scale
    :func:`~sim.render.optics.surface_response` of brightness * (n . c_p - D) where lit, else 0.
    Every triangle costs less here than the BVH Mitsuba built for it."""
    cam, rot, t, cam_c = view.intrinsics, view.rot, view.t, view.center
    # fields by name or index before the prange loop: numba 0.68 loses the writes through
    # arrays unpacked from a tuple argument (a, b = out) or read from it inside a prange body
    m, q0, g = maps[0], maps[1], maps[2]
    tri_v, tri_n, tri_d, tri_alb = tris.corners, tris.normals, tris.plane, tris.albedo
    coef, img, img_ok, facing, lit = out.coef, out.image, out.in_image, out.facing, out.lit
    scale = out.scale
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
        scale[k] = surface_response(np.float64(tri_alb[k]), brightness * coef[k, 12]) if lt else 0.0


@numba.njit(parallel=True, cache=True, error_model="numpy")
def candidate_samples(cand, offs, jitter, width, height, hits, tris, tables, s_tri, s_scale,
                      amb, ok):  # pragma: no cover - numba
    """Sub-samples (cell offsets ``offs``, jittered in their cells by the key ``jitter``
    (1,)) of the CANDIDATES pixels ``cand``: the nearest of the triangles hit by the
    pixel's in-image 3x3 centre rays that contains each sample in the image (``s_tri`` (S, K),
    global triangle), its weight scale ``s_scale`` (``tri_scale``; 0 where the pixel is in
    shadow) and the pixel's ambient ``amb`` (K,). The triangle tables are
    :func:`triangle_tables`'. ``ok[j]`` False where some sample lies in none of them: that
    pixel is traced instead. ``hits``: the pixel-centre :class:`RayHits`."""
    oid, prim, shadow = hits.oid, hits.prim, hits.occ[0]  # by name, outside the prange loop
    tri_off, tri_alb = tris.first, tris.albedo
    img, img_ok, tri_facing, tri_scale = tables.image, tables.in_image, tables.facing, tables.scale
    n_s = offs.shape[0]
    n_sub = np.sqrt(n_s)
    key = jitter[0]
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
                jx, jy = cell_jitter(key, i, s)
                sx = x + jittered_offset(offs[s, 0], jx, n_sub)
                sy = y + jittered_offset(offs[s, 1], jy, n_sub)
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
def keep_seams(cand, ok, s_tri, s_scale, s_amb, cls, amb, seam, seam_tri,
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


def sample_shortcuts(triangles: Triangles, textured: np.ndarray, rig: Rig, cam: Camera, spp: int,
                     hits: RayHits, amb: np.ndarray, jitter: np.ndarray) -> Shortcuts:
    """Which sub-samples of the pinhole view ``cam`` (jittered in their cells by the key
    ``jitter``, :func:`~sim.render.optics.cell_jitter`) need no ray, from its pixel-centre
    ``hits`` (``textured``: per object); ``amb`` (H*W,) of the seam pixels is filled in."""
    h, w = cam.shape
    n = h * w
    tables = TriangleTables.empty(len(triangles.normals))
    triangle_tables(camera_args(cam), triangle_maps(cam, rig), rig.projector.center,
                    float(rig.projector.brightness), triangles, tables)
    cls, tri, scale = np.empty(n, np.int8), np.empty(n, np.int32), np.empty(n, np.float32)
    pixel_classes(w, h, hits, textured, triangles.first, tables, cls, tri, scale)
    cand = np.flatnonzero(cls == CANDIDATES).astype(np.int32)
    seam_tri = np.empty((spp, len(cand)), np.int32)
    seam_scale = np.empty((spp, len(cand)), np.float32)
    seam_amb = np.empty(len(cand), np.float32)
    ok = np.empty(len(cand), bool)
    candidate_samples(cand, sub_offsets(spp), jitter, w, h, hits, triangles, tables, seam_tri,
                      seam_scale, seam_amb, ok)
    n_seam = int(np.count_nonzero(ok))
    seam = np.empty(n_seam, np.int32)
    kept_tri = np.empty((spp, n_seam), np.int32)
    kept_scale = np.empty((spp, n_seam), np.float32)
    keep_seams(cand, ok, seam_tri, seam_scale, seam_amb, cls, amb, seam, kept_tri, kept_scale)
    return Shortcuts(cls, tri, scale, tables.coef, seam, kept_tri, kept_scale)
