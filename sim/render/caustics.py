"""The caustic term of ``transport='path'``: the projector's light that reaches a surface
through smooth glass or off a mirror, traced from the projector.

Camera paths cannot find this light: the projector is a delta light, and a path's shadow
ray towards it cannot pass a delta BSDF (smooth glass, a mirror). So light paths start at
the projector (uniform points of the projector pixels whose light meets a delta surface
first, with the flux of Mitsuba's ``emitter.sample_ray`` for a white pattern), follow
delta reflections and refractions only, and at every surface they reach after at least one
such bounce are connected to the camera (a shadow ray, ``bsdf.eval`` in importance mode):
the light paths P S+ D C that Mitsuba's ``ptracer`` splats, and that camera paths miss
(P D ... is the lookup's and the path term's). Each connection lands on one camera pixel with
a weight that does not depend on the pattern, and came from one projector pixel: the paths
are traced once per view and every pattern's image is a weighted sum of its projector pixels
(a sparse transport matrix, applied per pattern). Units: radiance as in :mod:`sim.render`.

Not traced: light that leaves the lit surface by a further delta bounce before the camera
(a caustic seen through the glass, P S+ D S+ C, which ``ptracer`` misses too) and the
diffuse interreflection of caustic light (P S+ D D ... C). Through a thin-lens projector
(``plens``) each light path leaves a uniform point of the lens's aperture towards the point
of the focal plane its image point maps to, the image point moved by a draw of the lens's
Gaussian PSF: the defocus and PSF that blur the direct light blur the caustics alike, however
long their path (the patterns themselves are the ones after ``projector_blur``).
"""

from __future__ import annotations

import numpy as np

from sim.geometry import Camera, Rig
from sim.render import lens
from sim.render.mitsuba_scene import MitsubaScene
from sim.render.optics import view_cameras
from sim.render.path import CHUNK_LANES, chunk_seed, projector_constants
from sim.render.tuning import park_workers

__all__ = ["LightTracer", "caustic_term", "has_delta_bsdf"]


def has_delta_bsdf(mis: MitsubaScene) -> bool:
    """Whether some object of ``mis`` has a delta lobe (smooth glass, a mirror): the only
    scenes whose caustic term is not zero."""
    mi = mis.mi
    return any(mi.has_flag(m.bsdf().flags(), mi.BSDFFlags.Delta) for m in mis.meshes)


#: the stream tag of the light paths' seeds (apart from the camera paths' of sim.render.path)
LIGHT_PATH_STREAM = 0xCA


class LightTracer:
    """Light paths from the projector of one Mitsuba scene (built with the rig and a white
    projector), delta bounces only, connected to a pinhole camera; through the thin lens
    ``plens`` (:class:`~sim.render.lens.Lens`; None: a pinhole)."""

    def __init__(self, mis: MitsubaScene, rig: Rig, max_depth: int, plens=None):
        import drjit as dr

        mi = mis.mi
        p = rig.projector
        self.mi, self.dr, self.mis = mi, dr, mis
        self.max_depth = max_depth
        self.emitter = mis.scene.emitters()[0]
        self.proj = projector_constants(mis.mi, p)
        self.proj_size = (p.width, p.height)
        self.centre = p.center
        # the lens: the pinhole-equivalent aperture radius (m), its focal plane (projector
        # z, m) and PSF sigma (projector px)
        self.lens, self.focal, self.width = plens, p.focal, p.width
        self.radius, self.focus, self.psf = 0.0, 1.0, 0.0
        if plens is not None:
            self.psf = float(plens.psf_px)
            if np.isfinite(plens.f_number):
                self.radius = lens.aperture_radius_m(plens, p.focal, p.width,
                                                     "Optics.projector", "projector")
                self.focus = plens.focus_m
        # the flux of one light path of a white pattern (Mitsuba's uniform image sample)
        _, power = self.emitter.sample_ray(0.0, mi.Float(0.5), mi.Point2f(0.5, 0.5),
                                           mi.Point2f(0.5, 0.5))
        self.power = float(power[0].numpy()[0])

    def _rays(self, col, row, lens_xy=None):
        """Ray3f from the projector's centre through projector image points (col, row) (Float,
        px, OpenCV's convention: pixel j spans j - 1/2 .. j + 1/2); with ``lens_xy`` (Float
        pair, projector frame, m) from that point of the lens towards the point of the focal
        plane that (col, row) maps to."""
        mi, dr = self.mi, self.dr
        r = self.proj
        a = (col - r[13]) / r[12]
        b = (row - r[14]) / r[12]
        o = mi.Point3f(*(dr.opaque(mi.Float, float(v)) for v in self.centre))
        if lens_xy is None:
            v = (a, b, mi.Float(1.0))
        else:  # (a, b, 1) s - (lx, ly, 0), and the origin moved by R^T (lx, ly, 0)
            lx, ly = lens_xy
            s = dr.opaque(mi.Float, self.focus)
            v = (a * s - lx, b * s - ly, dr.full(mi.Float, self.focus, dr.width(a)))
            o = o + mi.Vector3f(r[0] * lx + r[3] * ly, r[1] * lx + r[4] * ly,
                                r[2] * lx + r[5] * ly)
        d = dr.normalize(mi.Vector3f(r[0] * v[0] + r[3] * v[1] + r[6] * v[2],
                                     r[1] * v[0] + r[4] * v[1] + r[7] * v[2],
                                     r[2] * v[0] + r[5] * v[1] + r[8] * v[2]))
        return mi.Ray3f(o, d)

    def delta_pixels(self) -> np.ndarray:
        """int64 flat indices of the projector pixels whose centre ray first hits a surface
        with a delta lobe, and their neighbours within 1 px plus what the lens spreads a
        pixel's light over there (4 PSF sigmas and the largest CoC radius of such hits, at the
        nearest or the farthest): a light path from any other pixel meets a diffuse surface
        first, which the camera paths light. (The pixels are chosen by their centre rays; a
        lens ray of a chosen pixel whose first hit is diffuse sends nothing, the lookup's
        light, taken from the lens centre, has it: within a CoC of a glass silhouette the
        split between the two follows the centre ray.)"""
        import cv2

        mi, dr = self.mi, self.dr
        wp, hp = self.proj_size
        mask = np.zeros(wp * hp, bool)
        near, far = np.inf, 0.0  # the projector depths (m) of the delta hits
        for start in range(0, wp * hp, CHUNK_LANES):  # one Mitsuba call per chunk of pixels
            n = min(CHUNK_LANES, wp * hp - start)
            idx = dr.arange(mi.UInt32, n) + dr.opaque(mi.UInt32, start)
            ray = self._rays(mi.Float(idx % wp), mi.Float(idx // wp))
            si = self.mis.scene.ray_intersect(ray)
            hit = si.is_valid() & mi.has_flag(si.bsdf(ray).flags(), mi.BSDFFlags.Delta)
            mask[start:start + n] = hit.numpy()
            if self.radius and mask[start:start + n].any():
                r = self.proj
                z = (r[6] * si.p.x + r[7] * si.p.y + r[8] * si.p.z + r[11]).numpy()
                z = z[mask[start:start + n]]
                near, far = min(near, float(z.min())), max(far, float(z.max()))
        reach = 1 + int(np.ceil(4.0 * self.psf))
        if self.radius and far > 0:  # the CoC radius (px): largest at one of the extremes
            coc = lens.coc_px(self.lens, self.focal, self.width, np.array([near, far]))
            reach += int(np.ceil(0.5 * float(coc.max())))
        square = np.ones((2 * reach + 1, 2 * reach + 1), np.uint8)
        grown = cv2.dilate(mask.reshape(hp, wp).astype(np.uint8), square,
                           borderType=cv2.BORDER_CONSTANT, borderValue=0)
        return np.flatnonzero(grown)

    def run(self, cam: Camera, pixels: np.ndarray, per_pixel: int, seed: int) -> tuple:
        """(camera pixel int64 (K,), projector pixel int64 (K,), weight float64 (K,)) of the
        camera connections of ``per_pixel`` light paths from each projector pixel of
        ``pixels`` (uniform points of the pixel); a weight is one path's radiance in its
        camera pixel per light path of the whole projector image (the estimate sums them and
        divides by the paths the whole image would send, ``per_pixel`` times its pixels)."""
        mi, dr = self.mi, self.dr
        scene = self.mis.scene
        wp, _ = self.proj_size
        n = len(pixels) * per_pixel
        sampler = mi.load_dict({"type": "independent"})
        sampler.seed(dr.opaque(mi.UInt32, seed), n)
        lane = dr.arange(mi.UInt32, n)
        pixel = dr.gather(mi.UInt32, mi.UInt32(pixels.astype(np.uint32)),
                          lane // dr.opaque(mi.UInt32, per_pixel))
        u = sampler.next_2d()
        col, row = mi.Float(pixel % wp) + u.x - 0.5, mi.Float(pixel // wp) + u.y - 0.5
        if self.psf > 0:  # the PSF moves the image point (Box-Muller: a Gaussian pair)
            g = mi.warp.square_to_std_normal(sampler.next_2d())
            col, row = col + g.x * self.psf, row + g.y * self.psf
        lens_xy = None
        if self.radius > 0:  # a uniform point of the lens's aperture
            disk = mi.warp.square_to_uniform_disk_concentric(sampler.next_2d())
            lens_xy = (disk.x * self.radius, disk.y * self.radius)
        ray = self._rays(col, row, lens_xy)
        active = dr.full(mi.Bool, True, n)
        beta = dr.full(mi.Float, self.power, n)
        ctx = mi.BSDFContext(mi.TransportMode.Importance)
        rot = [dr.opaque(mi.Float, float(v)) for v in cam.R.ravel()]
        tr = [dr.opaque(mi.Float, float(v)) for v in cam.t]
        centre = mi.Point3f(*(dr.opaque(mi.Float, float(v)) for v in cam.center))
        f = dr.opaque(mi.Float, float(cam.f))
        cx, cy = dr.opaque(mi.Float, float(cam.cx)), dr.opaque(mi.Float, float(cam.cy))
        found = []
        for depth in range(self.max_depth - 1):  # segment depth + 1 ends at si
            si = scene.ray_intersect(ray, mi.RayFlags.All, False, active)
            active &= si.is_valid()
            bsdf = si.bsdf(ray)
            if depth:  # after delta bounces only: connect to the camera
                q = si.p
                x = rot[0] * q.x + rot[1] * q.y + rot[2] * q.z + tr[0]
                y = rot[3] * q.x + rot[4] * q.y + rot[5] * q.z + tr[1]
                z = rot[6] * q.x + rot[7] * q.y + rot[8] * q.z + tr[2]
                col = dr.floor(f * x / z + cx + 0.5)
                row = dr.floor(f * y / z + cy + 0.5)
                conn = active & (z > 0) & (col >= 0) & (col < cam.width) & (row >= 0) \
                    & (row < cam.height)
                to_cam = centre - q
                dist2 = dr.squared_norm(to_cam)
                wo = to_cam * dr.rsqrt(dist2)
                conn &= ~scene.ray_test(si.spawn_ray_to(centre), conn)
                value = bsdf.eval(ctx, si, si.to_local(wo), conn)[0]
                cos_c = z * dr.rsqrt(dist2)
                # radiance of the pixel: flux * BSDF cos / (dist^2 * the pixel's solid angle,
                # cos^3 / f^2)
                w = dr.select(conn, beta * value * f * f / (dist2 * cos_c * cos_c * cos_c), 0.0)
                conn &= w > 0
                lanes = dr.compress(conn)
                if dr.width(lanes):
                    cam_px = mi.UInt32(dr.select(conn, row, 0.0)) * cam.width \
                        + mi.UInt32(dr.select(conn, col, 0.0))
                    found.append((dr.gather(mi.UInt32, cam_px, lanes).numpy(),
                                  dr.gather(mi.UInt32, pixel, lanes).numpy(),
                                  dr.gather(mi.Float, w, lanes).numpy()))
            if depth == self.max_depth - 2:
                break
            sample, weight = bsdf.sample(ctx, si, sampler.next_1d(active), sampler.next_2d(active),
                                         active)
            active &= mi.has_flag(sample.sampled_type, mi.BSDFFlags.Delta)
            beta = beta * weight[0]
            active &= beta > 0
            ray = si.spawn_ray(si.to_world(sample.wo))
            lanes = dr.compress(active)  # most light paths end at their first, diffuse, hit
            n_live = dr.width(lanes)
            if not n_live:
                break
            ray = dr.gather(mi.Ray3f, ray, lanes)
            beta = dr.gather(mi.Float, beta, lanes)
            pixel = dr.gather(mi.UInt32, pixel, lanes)
            active = dr.full(mi.Bool, True, n_live)
            sampler = mi.load_dict({"type": "independent"})
            sampler.seed(dr.opaque(mi.UInt32, (seed * 0x9E3779B1 + depth + 1) & 0xFFFFFFFF),
                         n_live)
        if not found:
            return (np.zeros(0, np.int64),) * 2 + (np.zeros(0, np.float64),)
        return tuple(np.concatenate([part[i] for part in found]).astype(dtype)
                     for i, dtype in enumerate((np.int64, np.int64, np.float64)))


def caustic_term(mis: MitsubaScene, rig: Rig, views, flat: np.ndarray, max_depth: int,
                 paths_per_pixel: int, seed: int, *, plens=None,
                 pixels: np.ndarray | None = None,
                 tracer: LightTracer | None = None) -> list[np.ndarray]:
    """[float32 (T, H, W) radiance] of each of ``views`` ('left' / 'right'): the caustic term
    under each pattern of ``flat`` (T, Hp*Wp), from ``paths_per_pixel`` light paths per
    projector pixel (their noise falls as 1 / sqrt of it), paths of up to ``max_depth``
    segments, seeded by ``seed``, through the projector lens ``plens`` (None: a pinhole);
    ``tracer``: a :class:`LightTracer` of these arguments and ``pixels`` its
    :meth:`~LightTracer.delta_pixels`, when known already (the aperture points of one frame
    share them; ``plens`` and ``max_depth`` are then the tracer's)."""
    tracer = LightTracer(mis, rig, max_depth, plens) if tracer is None else tracer
    wp, hp = tracer.proj_size
    pixels = tracer.delta_pixels() if pixels is None else pixels
    n_total = paths_per_pixel * wp * hp  # the light paths a whole image would send
    step = max(1, CHUNK_LANES // paths_per_pixel)
    out = []
    for v, view in enumerate(views):
        cam = view_cameras(rig, view)[0]
        n_px = cam.width * cam.height
        sums = np.zeros((len(flat), n_px), np.float64)
        for chunk, start in enumerate(range(0, len(pixels), step)):
            cam_px, proj_px, w = tracer.run(cam, pixels[start:start + step], paths_per_pixel,
                                            chunk_seed(seed, v, chunk, LIGHT_PATH_STREAM))
            for t in range(len(flat)):
                sums[t] += np.bincount(cam_px, weights=w * flat[t, proj_px], minlength=n_px)
        out.append((sums / n_total).astype(np.float32).reshape(len(flat), cam.height,
                                                                cam.width))
    park_workers()
    return out
