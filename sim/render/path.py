"""The path-traced term of ``transport='path'``: global illumination for every pattern at once.

A view's image under ``transport='path'`` is the exact direct lookup of its matte surfaces
(:mod:`sim.render.transport`) plus this term: Monte Carlo paths from the camera through
Mitsuba's scene and BSDFs, with the projector (a delta light) connected at every path vertex
but the first on a matte surface (the lookup's part). A connection lands on exactly one
projector pixel, so each vertex adds ``weight * pattern[pixel]``, with a weight that does
not depend on the pattern: one set of paths serves all T patterns, whose images are formed
while the paths are traced (a sparse transport matrix applied on the fly, never stored).
The estimator is Mitsuba's ``path`` integrator's for a delta light (BSDF-sampled bounces,
no Russian roulette, paths of up to ``max_depth`` segments); its noise is seeded.

What it leaves out (``docs/render-model.md``): light from the projector that reaches a
surface through glass or by a mirror reflection (camera paths cannot connect a delta light
through a delta BSDF): :mod:`sim.render.caustics` traces it from the projector. The camera's
lens is applied by :mod:`sim.render.renderer` (each aperture point's pinhole camera is traced
here).
Units: radiance as in :mod:`sim.render` (per unit pattern value).
"""

from __future__ import annotations

import math

import numpy as np

from sim.geometry import Camera, Rig
from sim.render.mitsuba_scene import MitsubaScene
from sim.render.tuning import park_workers

__all__ = ["CHUNK_LANES", "chunk_seed", "lattice_generator", "bounce_multiplier", "path_term",
           "projector_constants", "projector_pixel"]

#: Paths traced per Mitsuba call (each lane keeps T float32 sums: T * 8 MB of results).
CHUNK_LANES = 1 << 21
def _coprime_near(n: int, target: float) -> int:
    """The integer in [1, n) nearest ``target`` that is coprime with n (1 when n is 1)."""
    g0 = max(1, round(target))
    for d in range(n):
        for g in (g0 + d, g0 - d):
            if 1 <= g < max(n, 2) and math.gcd(g, n) == 1:
                return g
    return 1


def lattice_generator(n: int) -> int:
    """Generator g of the n-point rank-1 lattice {(s / n, frac(s g / n))}: the integer nearest
    n / golden ratio that is coprime with n (a Fibonacci lattice when n is a Fibonacci
    number), so that both coordinates take every value k / n once."""
    return _coprime_near(n, n / 1.618033988749895)


def bounce_multiplier(n: int) -> int:
    """m such that a pixel's path k takes lattice point k of its camera ray's position and
    point k m mod n of its first bounce: the integer nearest 0.7549 n (R2's plastic-number
    constant) coprime with n, so that the two 2-D lattices are not the same points paired
    with themselves (measured on the glossy spheres under stripes at 256 paths: copper 0.89 DN
    against 1.11 with m = 1, plastic 0.61 against 0.77; ``docs/render-model.md``)."""
    return _coprime_near(n, 0.7548776662466927 * n)


def chunk_seed(path_seed: int, view: int, chunk: int, *stream: int) -> int:
    """uint32 seed of the sampler of one chunk of one view (independent streams; ``stream``:
    a tag that sets another term's streams apart, none for the camera paths)."""
    return int(np.random.SeedSequence([path_seed, view, chunk, *stream])
               .generate_state(1)[0])


def projector_constants(mi, projector) -> list:
    """The projector's pose and pinhole (R row-major, t, focal px, centre px) as opaque drjit
    Floats, for :func:`projector_pixel`."""
    import drjit as dr

    p = projector
    return [dr.opaque(mi.Float, float(v)) for v in
            (*p.R.ravel(), *p.t, p.focal, (p.width - 1) / 2, (p.height - 1) / 2)]


def projector_pixel(mi, proj: list, size: tuple[int, int], q):
    """(inside Bool, flat pixel UInt32) of the projector pixel (nearest, as the lookup) that
    lights world point ``q``; ``proj`` from :func:`projector_constants`, ``size`` (width,
    height)."""
    import drjit as dr

    r = proj
    x = r[0] * q.x + r[1] * q.y + r[2] * q.z + r[9]
    y = r[3] * q.x + r[4] * q.y + r[5] * q.z + r[10]
    z = r[6] * q.x + r[7] * q.y + r[8] * q.z + r[11]
    col = dr.floor(r[12] * x / z + r[13] + 0.5)
    row = dr.floor(r[12] * y / z + r[14] + 0.5)
    w, h = size
    inside = (z > 0) & (col >= 0) & (col < w) & (row >= 0) & (row < h)
    ci = mi.UInt32(dr.select(inside, col, 0.0))
    ri = mi.UInt32(dr.select(inside, row, 0.0))
    return inside, ri * w + ci


class _Kernel:
    """The path tracer of one Mitsuba scene (cameras and a white projector in it): scene
    constants as drjit arrays, every per-call value opaque, so one compiled kernel serves
    every chunk, both views and every frame."""

    def __init__(self, mis: MitsubaScene, rig: Rig, max_depth: int):
        mi = mis.mi
        import drjit as dr

        self.mi, self.dr, self.mis, self.rig = mi, dr, mis, rig
        self.max_depth = max_depth
        self.emitter = mis.scene.emitters()[0]
        lut, _ = mis._oid_table()
        self.oid_lut = lut
        self.matte = mi.Bool(mis.matte)
        self.all_matte = bool(mis.matte.all())
        self.ambient = mi.Float(mis.ambient_albedos())
        self.proj = projector_constants(mi, rig.projector)
        self.proj_size = (rig.projector.width, rig.projector.height)

    def _object(self, si):
        """Object index (Int32, -1 = none) of each interaction."""
        mi, dr = self.mi, self.dr
        valid = si.is_valid()
        sid = dr.select(valid, dr.reinterpret_array(mi.UInt32, si.shape), 0)
        return dr.gather(mi.Int32, self.oid_lut, sid, valid & (sid < dr.width(self.oid_lut))) - 1

    def run(self, cam: Camera, p0: int, n_px: int, spp: int, seed: int, patterns) -> tuple:
        """(radiance sums float32 (T, n_px * spp), ambient float32 (n_px * spp,), bool
        (n_px * spp,) the first hit is not matte) of the ``spp`` paths of each of the pixels
        p0 .. p0 + n_px - 1 of pinhole ``cam`` (flat, row-major). ``patterns``: ('bits',
        UInt32 planes, T) or ('float', [Float], T). The ambient of a matte first hit is its
        albedo (texture included) where it faces the camera, as in the lookup."""
        mi, dr = self.mi, self.dr
        kind, table, n_t = patterns
        si, pix, lane = self._first_hits(cam, p0, n_px, spp, seed)
        k = lane % dr.opaque(mi.UInt32, spp)
        n = n_px * spp
        sampler = mi.load_dict({"type": "independent"})
        sampler.seed(dr.opaque(mi.UInt32, (seed ^ 0x5BD1E995) & 0xFFFFFFFF), n)
        sums = [mi.Float(0.0) for _ in range(n_t)]
        throughput = mi.Float(1.0)
        active = si.is_valid()
        oid = self._object(si)
        ctx = mi.BSDFContext()
        first_matte = dr.gather(mi.Bool, self.matte, oid, active)
        ambient = dr.gather(mi.Float, self.ambient, oid, active)
        ambient = dr.select(first_matte, dr.select(mi.Frame3f.cos_theta(si.wi) > 0,
                                                   si.bsdf().eval_diffuse_reflectance(
                                                       si, active)[0], 0.0), ambient)
        odd = active & ~first_matte
        ray = None
        for depth in range(self.max_depth - 1 if n_t else 0):
            if depth:
                si = self.mis.scene.ray_intersect(ray, mi.RayFlags.All, False, active)
                active &= si.is_valid()
            bsdf = si.bsdf()
            connect = mi.Bool(active)
            if depth == 0:  # the exact lookup holds a matte surface's direct light
                connect &= ~first_matte
            if depth or not self.all_matte:
                ds, em = self.emitter.sample_direction(si, mi.Point2f(0.5, 0.5), connect)
                inside, pixel = projector_pixel(mi, self.proj, self.proj_size, si.p)
                connect &= (ds.pdf != 0) & inside
                connect &= ~self.mis.scene.ray_test(si.spawn_ray_to(ds.p), connect)
                value = bsdf.eval(ctx, si, si.to_local(ds.d), connect)
                weight = dr.select(connect, throughput * value[0] * em[0], 0.0)
                if kind == "bits":
                    bits = dr.gather(mi.UInt32, table, pixel, connect)
                    for t in range(n_t):
                        sums[t] += dr.select((bits & (1 << t)) != 0, weight, 0.0)
                else:
                    for t in range(n_t):
                        sums[t] += weight * dr.gather(mi.Float, table[t], pixel, connect)
            if depth == self.max_depth - 2:
                break
            u2 = sampler.next_2d(active)
            if depth == 0:  # the first bounce: a randomly shifted lattice over each pixel
                k_bounce = (k * dr.opaque(mi.UInt32, bounce_multiplier(spp))) \
                    % dr.opaque(mi.UInt32, spp)
                u2 = self._lattice(k_bounce, spp, pix, seed ^ 0x85EBCA6B)
            sample, bsdf_weight = bsdf.sample(ctx, si, sampler.next_1d(active), u2, active)
            throughput = throughput * bsdf_weight[0]
            active &= throughput != 0
            ray = si.spawn_ray(si.to_world(sample.wo))
        dr.eval(ambient, odd, *sums)
        out = np.empty((n_t, n), np.float32)
        for t, total in enumerate(sums):
            out[t] = total.numpy()
        return out, ambient.numpy(), odd.numpy()

    def _first_hits(self, cam: Camera, p0: int, n_px: int, spp: int, seed: int):
        """(SurfaceInteraction3f, pixel UInt32, lane UInt32) of the n_px * spp lanes: one
        camera ray per path through point k of a randomly shifted rank-1 lattice over its
        pixel (:meth:`_lattice`; each point uniform in the pixel; paths that shared a first
        hit had twice the noise on glossy surfaces under stripes: their direct light, the
        pattern at the hit, was drawn once for all of them)."""
        mi, dr = self.mi, self.dr
        lane = dr.arange(mi.UInt32, n_px * spp)
        pix = lane // dr.opaque(mi.UInt32, spp) + dr.opaque(mi.UInt32, p0)
        u = self._lattice(lane % dr.opaque(mi.UInt32, spp), spp, pix, seed ^ 0x27D4EB2F)
        width = dr.opaque(mi.UInt32, cam.width)
        f = dr.opaque(mi.Float, float(cam.f))
        a = (mi.Float(pix % width) + u.x - 0.5 - dr.opaque(mi.Float, float(cam.cx))) / f
        b = (mi.Float(pix // width) + u.y - 0.5 - dr.opaque(mi.Float, float(cam.cy))) / f
        rot = [dr.opaque(mi.Float, float(v)) for v in cam.R.ravel()]  # camera rows: R^T d
        d = dr.normalize(mi.Vector3f(rot[0] * a + rot[3] * b + rot[6],
                                     rot[1] * a + rot[4] * b + rot[7],
                                     rot[2] * a + rot[5] * b + rot[8]))
        o = mi.Point3f(*(dr.opaque(mi.Float, float(v)) for v in cam.center))
        return self.mis.scene.ray_intersect(mi.Ray3f(o, d), mi.RayFlags.All, True), pix, lane

    def _lattice(self, k, spp: int, pix, key: int):
        """Point2f: point k of the ``spp``-point rank-1 lattice (:func:`lattice_generator`),
        shifted by a uniform random vector per pixel drawn from ``key`` (so each point is
        uniform: unbiased)."""
        mi, dr = self.mi, self.dr
        nn = dr.opaque(mi.UInt32, spp)
        g = dr.opaque(mi.UInt32, lattice_generator(spp))
        key = dr.opaque(mi.UInt32, key & 0xFFFFFFFF)
        x = mi.Float(k) / spp + mi.sample_tea_float32(pix, key)
        y = mi.Float((k * g) % nn) / spp + mi.sample_tea_float32(pix, key ^ 0x9E3779B9)
        return mi.Point2f(x - dr.floor(x), y - dr.floor(y))


def path_term(mis: MitsubaScene, rig: Rig, views, flat: np.ndarray, planes: np.ndarray,
              max_depth: int, spp: int, seed: int) -> list[tuple]:
    """The path-traced term of each of ``views`` ('left' / 'right') of the frame ``mis``
    holds (built with the rig and a white projector): [(radiance float32 (T, H, W), ambient
    float32 (H, W), odd bool (H, W))], radiance per unit pattern value for the patterns
    ``flat`` (T, Hp*Wp) with their :func:`~sim.render.pattern_input.binary_planes`
    ``planes``; ambient the mean over the paths' first hits of their ambient albedo
    (:meth:`MitsubaScene.ambient_albedos`), which replaces the lookup's where ``odd``: some
    path sees a non-matte surface first (the lookup's ambient has 0 there).
    ``spp`` paths per pixel, ``max_depth`` segments at most, sampler streams from ``seed``."""
    mi = mis.mi
    kernel = _Kernel(mis, rig, max_depth)
    n_t = len(flat) if flat.any() else 0  # no light: only the ambient of the first hits
    if n_t and len(planes):
        patterns = ("bits", mi.UInt32(planes), n_t)
    else:
        patterns = ("float", [mi.Float(np.ascontiguousarray(f)) for f in flat[:n_t]], n_t)
    chunk_px = max(1, CHUNK_LANES // spp)
    results = []
    for v, view in enumerate(views):
        cam = rig.left if view == "left" else rig.right
        h, w = cam.shape
        rad = np.zeros((len(flat), h * w), np.float32)
        amb = np.zeros(h * w, np.float32)
        odd = np.zeros(h * w, bool)
        for c, p0 in enumerate(range(0, h * w, chunk_px)):
            n_px = min(chunk_px, h * w - p0)
            sums, ambient, hits = kernel.run(cam, p0, n_px, spp, chunk_seed(seed, v, c),
                                             patterns)
            if n_t:
                rad[:, p0:p0 + n_px] = (sums.reshape(n_t, n_px, spp).sum(axis=2, dtype=np.float64)
                                        / spp)
            amb[p0:p0 + n_px] = ambient.reshape(n_px, spp).sum(axis=1, dtype=np.float64) / spp
            odd[p0:p0 + n_px] = hits.reshape(n_px, spp).any(axis=1)
        results.append((rad.reshape(len(flat), h, w), amb.reshape(h, w), odd.reshape(h, w)))
    park_workers()
    return results
