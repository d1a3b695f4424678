"""Exact ground truth of a view at pixel centres, from Mitsuba's hits refined in float64.

Each pixel-centre ray's hit is re-intersected in float64 with the plane of the triangle Mitsuba
hit, giving depth, normal and disparity to ~1e-12 (``docs/render-model.md``); the shadow rays
towards the projector and the other camera give the lit and non-occluded masks.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from sim.capture import ViewGroundTruth
from sim.geometry import Rig
from sim.render.mitsuba_scene import RayHits, Triangles
from sim.render.optics import (
    BLOCK,
    camera_args,
    nearest_pixel,
    pixel_ray,
    plane_hit,
    projector_args,
    projector_frame,
    projector_light,
    surface_response,
    view_cameras,
)

__all__ = ["GroundTruthBuffers", "view_ground_truth"]


class GroundTruthBuffers(NamedTuple):
    """Flat (H*W,) outputs of :func:`_gt_kernel`: depth (m), disparity (px), nonoccluded, lit,
    proj_col / proj_row (float64 projector px, NaN where unlit), normals (H*W, 3), weight and
    pixel (the centre ray's projector weight and flat pixel: spp 1 only, else empty), ambient
    (albedo seen), object_id (int16, -1 = none)."""

    depth: np.ndarray
    disparity: np.ndarray
    nonoccluded: np.ndarray
    lit: np.ndarray
    proj_col: np.ndarray
    proj_row: np.ndarray
    normals: np.ndarray
    weight: np.ndarray
    pixel: np.ndarray
    ambient: np.ndarray
    object_id: np.ndarray

    @classmethod
    def empty(cls, n: int, with_lookup: bool) -> GroundTruthBuffers:
        f4, n_w = np.float32, n if with_lookup else 0
        return cls(np.empty(n, f4), np.empty(n, f4), np.empty(n, bool), np.empty(n, bool),
                   np.empty(n), np.empty(n), np.empty((n, 3), f4), np.empty(n_w, f4),
                   np.empty(n_w, np.int32), np.empty(n, f4), np.empty(n, np.int16))


# Rows of the GT kernel's scratch block (BLOCK pixels): what the gathers read, then the outputs.
(_NX, _NY, _NZ, _PLANE_D, _DX, _DY, _DZ, _HX, _HY, _HZ, _ALBEDO, _SHADOWED, _HIDDEN, _VALID,
 _DEPTH, _AMBIENT, _LIT, _COL, _ROW, _WEIGHT, _PIXEL, _DISP, _SEEN, _N_ROWS) = range(24)


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _gt_kernel(view, other, proj, hits, tris, dirs, left_view, weights,
               out):  # pragma: no cover - numba
    """Ground truth at pixel centres of camera ``view`` (``CameraArgs``) into ``out``
    (:class:`GroundTruthBuffers`) from Mitsuba's float32 hits (:class:`RayHits`, occ =
    (towards the projector, towards ``other``)) on triangles ``tris``, refined in float64.
    ``dirs`` (N, 3) are the rays of a distorted camera, or (0, 3) for pinhole rays. weight and
    pixel are written if ``weights``."""
    # the tuples' fields by name, here, outside the prange loop: numba 0.68 loses the writes
    # through arrays read from a tuple argument inside a prange body, or unpacked from it
    # (a, b = out); tests/test_render.py checks the kernels against brute force
    cam, cam_rot, cam_t, cam_c = view.intrinsics, view.rot, view.t, view.center
    o_rot, o_t, o_c = other.rot, other.t, other.center
    px, py, pz, oid, prim, alb = hits.px, hits.py, hits.pz, hits.oid, hits.prim, hits.albedo
    occ_p, occ_o = hits.occ[0], hits.occ[1]
    tri_n, tri_d, tri_off = tris.normals, tris.plane, tris.first
    depth, disp, nonocc, lit = out.depth, out.disparity, out.nonoccluded, out.lit
    col, row, nrm, w, idx = out.proj_col, out.proj_row, out.normals, out.weight, out.pixel
    amb, obj = out.ambient, out.object_id
    width = int(cam[3])
    pinhole = dirs.shape[0] == 0
    # every constant in a local or a tuple: loads from the small arrays would need alias checks
    c0, c1, c2 = cam_c[0], cam_c[1], cam_c[2]
    z0, z1, z2, zt = cam_rot[2, 0], cam_rot[2, 1], cam_rot[2, 2], cam_t[2]
    pj = projector_frame(proj.intrinsics, proj.rot, proj.t, proj.center)
    of, ocx, ocy = other.intrinsics[0], other.intrinsics[1], other.intrinsics[2]
    ow, oh = other.intrinsics[3], other.intrinsics[4]
    b00, b01, b02, b03 = o_rot[0, 0], o_rot[0, 1], o_rot[0, 2], o_t[0]
    b10, b11, b12, b13 = o_rot[1, 0], o_rot[1, 1], o_rot[1, 2], o_t[1]
    b20, b21, b22, b23 = o_rot[2, 0], o_rot[2, 1], o_rot[2, 2], o_t[2]
    oc0, oc1, oc2 = o_c[0], o_c[1], o_c[2]
    for yi in numba.prange(px.shape[0] // width):
        y = float(yi)
        g = np.empty((_N_ROWS, BLOCK))
        for x0 in range(0, width, BLOCK):
            n = min(BLOCK, width - x0)
            i0 = yi * width + x0
            for j in range(n):  # gathers (scalar)
                i = i0 + j
                o = oid[i]
                obj[i] = o
                k = tri_off[o] + prim[i] if o >= 0 else 0
                g[_NX, j], g[_NY, j], g[_NZ, j] = tri_n[k, 0], tri_n[k, 1], tri_n[k, 2]
                g[_PLANE_D, j] = tri_d[k]
                if o >= 0:
                    nrm[i, 0], nrm[i, 1], nrm[i, 2] = g[_NX, j], g[_NY, j], g[_NZ, j]
                else:
                    nrm[i, 0], nrm[i, 1], nrm[i, 2] = 0.0, 0.0, 0.0
                if not pinhole:
                    g[_DX, j], g[_DY, j], g[_DZ, j] = dirs[i, 0], dirs[i, 1], dirs[i, 2]
                g[_HX, j], g[_HY, j], g[_HZ, j], g[_ALBEDO, j] = px[i], py[i], pz[i], alb[i]
                g[_SHADOWED, j] = 1.0 if occ_p[i] else 0.0
                g[_HIDDEN, j] = 1.0 if occ_o[i] else 0.0
                g[_VALID, j] = 1.0 if o >= 0 else 0.0
            for j in range(n):  # arithmetic (vectorised)
                x = float(x0 + j)
                valid = g[_VALID, j] != 0.0
                nx, ny, nz = g[_NX, j], g[_NY, j], g[_NZ, j]
                if pinhole:
                    dx, dy, dz = pixel_ray(x, y, cam, cam_rot)
                else:
                    dx, dy, dz = g[_DX, j], g[_DY, j], g[_DZ, j]
                ok, qx, qy, qz = plane_hit(c0, c1, c2, dx, dy, dz, nx, ny, nz, g[_PLANE_D, j])
                qx = qx if ok else g[_HX, j]
                qy = qy if ok else g[_HY, j]
                qz = qz if ok else g[_HZ, j]
                g[_DEPTH, j] = z0 * qx + z1 * qy + z2 * qz + zt if valid else np.inf
                facing = ((c0 - qx) * nx + (c1 - qy) * ny + (c2 - qz) * nz) > 0
                a = g[_ALBEDO, j]
                g[_AMBIENT, j] = a if (facing and valid) else 0.0
                sees, c, r, wt = projector_light(qx, qy, qz, nx, ny, nz, pj)
                lt = valid & facing & (g[_SHADOWED, j] == 0.0) & sees
                g[_LIT, j] = 1.0 if lt else 0.0
                g[_COL, j] = c if lt else np.nan
                g[_ROW, j] = r if lt else np.nan
                g[_WEIGHT, j] = surface_response(a, wt) if lt else 0.0
                g[_PIXEL, j] = nearest_pixel(c, r, lt, pj[1], pj[2])
                oz = b20 * qx + b21 * qy + b22 * qz + b23
                foz = of / oz  # one division for both coordinates
                u = foz * (b00 * qx + b01 * qy + b02 * qz + b03) + ocx
                v = foz * (b10 * qx + b11 * qy + b12 * qz + b13) + ocy
                front = valid & (oz > 0)
                g[_DISP, j] = (x - u if left_view else u - x) if front else np.inf
                o_facing = ((oc0 - qx) * nx + (oc1 - qy) * ny + (oc2 - qz) * nz) > 0
                inside = (u >= -0.5) & (u < ow - 0.5) & (v >= -0.5) & (v < oh - 0.5)
                g[_SEEN, j] = 1.0 if front & o_facing & inside & (g[_HIDDEN, j] == 0.0) else 0.0
            for j in range(n):  # one loop per output: each vectorises
                depth[i0 + j] = g[_DEPTH, j]
            for j in range(n):
                amb[i0 + j] = g[_AMBIENT, j]
            for j in range(n):
                lit[i0 + j] = g[_LIT, j] != 0.0
            for j in range(n):
                col[i0 + j] = g[_COL, j]
            for j in range(n):
                row[i0 + j] = g[_ROW, j]
            if weights:
                for j in range(n):
                    w[i0 + j] = g[_WEIGHT, j]
                for j in range(n):
                    idx[i0 + j] = int(g[_PIXEL, j])
            for j in range(n):
                disp[i0 + j] = g[_DISP, j]
            for j in range(n):
                nonocc[i0 + j] = g[_SEEN, j] != 0.0


def view_ground_truth(triangles: Triangles, rig: Rig, view: str, spp: int, hits: RayHits,
                      dirs: np.ndarray) -> tuple[ViewGroundTruth, GroundTruthBuffers]:
    """Ground truth of ``view`` from its pixel-centre ``hits`` (``dirs``: the rays of a
    distorted camera, or (0, 3)); also the flat buffers the view's light transport is built
    from (with the centre rays' lookup when ``spp`` is 1)."""
    cam, other = view_cameras(rig, view)
    h, w = cam.shape
    out = GroundTruthBuffers.empty(h * w, spp == 1)
    _gt_kernel(camera_args(cam), camera_args(other), projector_args(rig), hits, triangles, dirs,
               view == "left", spp == 1, out)
    if other.dist is not None:  # the kernel projected through a pinhole: redo with distortion
        valid = hits.oid >= 0
        xs = np.tile(np.arange(w, dtype=np.float64), h)[valid]
        ys = np.repeat(np.arange(h, dtype=np.float64), w)[valid]
        pts = cam.backproject(xs, ys, out.depth[valid].astype(np.float64))
        uv = other.project(pts)
        inside = ((uv[:, 0] >= -0.5) & (uv[:, 0] < other.width - 0.5)
                  & (uv[:, 1] >= -0.5) & (uv[:, 1] < other.height - 0.5))
        facing = np.einsum("ij,ij->i", other.center - pts,
                           out.normals[valid].astype(np.float64)) > 0
        out.disparity[valid] = xs - uv[:, 0] if view == "left" else uv[:, 0] - xs
        out.nonoccluded[valid] = inside & facing & ~hits.occ[1][valid]
    gt = ViewGroundTruth(
        depth=out.depth.reshape(h, w),
        disparity=out.disparity.reshape(h, w),
        nonoccluded=out.nonoccluded.reshape(h, w),
        lit=out.lit.reshape(h, w),
        proj_col=out.proj_col.reshape(h, w),
        proj_row=out.proj_row.reshape(h, w),
        normals=out.normals.reshape(h, w, 3),
        object_id=out.object_id.reshape(h, w),
    )
    return gt, out
