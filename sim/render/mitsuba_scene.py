"""The Mitsuba scene adapter: a :class:`scenes.scene.Scene` in Mitsuba, its ray casts, and its
float64 triangle tables.

With a rig it also holds the cameras and the projector emitter for real renders (the
``direct`` integrator, the lookup's independent check, or ``path``). Matte objects are
Mitsuba's ``diffuse``; the others are the Mitsuba BSDF their :class:`~scenes.scene.Material`
names (:func:`bsdf_dict`). Conventions it relies on are in
``docs/render-model.md`` (Mitsuba's camera frame flips x and y against OpenCV's; the
projector's ``fov`` is along x; pixel centres at integer coordinates). Every Mitsuba scene,
ray cast and render goes through this module.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from scenes.scene import Scene
from sim import backend
from sim.geometry import Camera, Rig
from sim.render.tuning import park_workers

__all__ = ["MitsubaScene", "RayHits", "Triangles", "bsdf_dict", "sensor_dict", "to_world",
           "ambient_albedo", "AIR_IOR"]

AIR_IOR = 1.000277  # Mitsuba's default exterior index of refraction


class RayHits(NamedTuple):
    """Mitsuba's hits of M rays: px, py, pz float32 (M,) hit points (world, m); oid int32 object
    index (-1 = no hit); prim int32 triangle index within the object; albedo float32 albedo
    seen; occ tuple of bool (M,), one per shadow target: something lies between the hit and
    the target."""

    px: np.ndarray
    py: np.ndarray
    pz: np.ndarray
    oid: np.ndarray
    prim: np.ndarray
    albedo: np.ndarray
    occ: tuple

    @classmethod
    def of(cls, px, py, pz, oid, prim, albedo, occ) -> RayHits:
        """Hits with the dtypes and contiguity the kernels take."""
        return cls(px, py, pz, np.ascontiguousarray(oid, np.int32),
                   np.ascontiguousarray(prim, np.int32), np.ascontiguousarray(albedo, np.float32),
                   tuple(occ))

    def part(self, lo: int, hi: int) -> RayHits:
        """The hits of rays lo..hi-1."""
        return RayHits(*(v[lo:hi] for v in self[:6]), tuple(o[lo:hi] for o in self.occ))


class Triangles(NamedTuple):
    """Every triangle of a scene frame, objects in order, in float64 (world, m): corners
    (F, 3, 3), unit normals (F, 3), plane offsets (F,) (n . p = plane), first (O,) int64 index
    of each object's first triangle, albedo (F,) float32 of each triangle's object."""

    corners: np.ndarray
    normals: np.ndarray
    plane: np.ndarray
    first: np.ndarray
    albedo: np.ndarray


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


def to_world(mi, R: np.ndarray, t: np.ndarray):
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = R, t
    return mi.ScalarTransform4f(np.linalg.inv(m) @ np.diag([-1.0, -1.0, 1.0, 1.0]))


def sensor_dict(cam: Camera, spp: int, sampler: str = "grid", lens=None) -> dict:
    """Mitsuba ``perspective`` sensor of ``cam`` (OpenCV axes and principal point) with ``spp``
    samples per pixel: ``sampler`` 'grid' (``stratified`` without jitter: exact sub-pixel
    grid positions, the lookup's; biased for ``path``, whose bounce directions it also puts
    on a grid) or 'independent' (Mitsuba's default Monte Carlo sampler). With ``lens`` (a
    :class:`sim.render.lens.Lens`) a ``thinlens`` sensor of its aperture and focus instead
    (centred principal point only; the optics' independent check)."""
    if cam.dist is not None:
        raise ValueError(f"{cam.name} camera has lens distortion: Mitsuba's perspective sensor "
                         f"cannot render it; use RenderSettings(method='lookup')")
    mi = backend.mitsuba()
    w, h = cam.width, cam.height
    if lens is not None:
        d = sensor_dict(cam, spp, sampler)
        if d.pop("principal_point_offset_x") or d.pop("principal_point_offset_y"):
            raise ValueError(f"{cam.name} camera's principal point is off centre: Mitsuba's "
                             f"thinlens sensor cannot render it; centre it")
        s, big_f = lens.focus_m, lens.focal_m(cam.f, w)
        # the CoC of sim.render.lens.coc_px: diameter A s / (s - F) on the lens plane
        d.update(type="thinlens", focus_distance=s,
                 aperture_radius=0.5 * lens.aperture_m(cam.f, w) * s / (s - big_f))
        return d
    return {
        "type": "perspective",
        "fov": math.degrees(2 * math.atan(w / (2 * cam.f))),
        "fov_axis": "x",
        "principal_point_offset_x": ((w - 1) / 2 - cam.cx) / w,
        "principal_point_offset_y": ((h - 1) / 2 - cam.cy) / h,
        "near_clip": 1e-3,
        "far_clip": 1e4,
        "to_world": to_world(mi, cam.R, cam.t),
        "sampler": ({"type": "stratified", "sample_count": spp, "jitter": False}
                    if sampler == "grid" else {"type": "independent", "sample_count": spp}),
        "film": {"type": "hdrfilm", "width": w, "height": h, "rfilter": {"type": "box"},
                 "pixel_format": "luminance", "sample_border": False},
    }


def bsdf_dict(mi, obj) -> dict:
    """Mitsuba BSDF of scene object ``obj``: matte (``diffuse``) with its albedo, or its albedo
    texture scaled by the albedo (bilinear, repeating); else the plugin its material names
    (``roughplastic``, ``roughconductor``, ``dielectric``, ``thindielectric``, ``principled``;
    microfacets are GGX, the exterior is air). The lookup kernels' counterpart of the matte
    BSDF is :func:`sim.render.optics.surface_response`."""
    if obj.material is not None:
        return _material_dict(obj.material)
    albedo = float(obj.albedo)
    if obj.texture is not None and obj.uv is not None:
        tex = (albedo * np.asarray(obj.texture, np.float32))[..., None]
        refl = {"type": "bitmap", "data": mi.TensorXf(np.ascontiguousarray(tex)),
                "raw": True, "filter_type": "bilinear", "wrap_mode": "repeat"}
    else:
        refl = {"type": "uniform", "value": albedo}
    return {"type": "diffuse", "reflectance": refl}


def _uniform(value: float) -> dict:
    return {"type": "uniform", "value": float(value)}


def _material_dict(m) -> dict:
    """The Mitsuba BSDF dict of a :class:`~scenes.scene.Material` (keys: ``scenes.spec``)."""
    p = dict(m.params)
    if m.type == "roughplastic":
        return {"type": "roughplastic", "distribution": "ggx", "alpha": p["roughness"],
                "int_ior": p["ior"], "ext_ior": AIR_IOR, "nonlinear": False,
                "diffuse_reflectance": _uniform(p["albedo"]),
                "specular_reflectance": _uniform(p["specular"])}
    if m.type == "roughconductor":
        d = {"type": "roughconductor", "distribution": "ggx", "alpha": p["roughness"]}
        if "metal" in p:
            d["material"] = p["metal"]
        else:
            d["eta"], d["k"] = _uniform(p["eta"]), _uniform(p["k"])
        return d
    if m.type in ("dielectric", "thindielectric"):
        return {"type": m.type, "int_ior": p["ior"], "ext_ior": AIR_IOR}
    if m.type == "principled":
        d = {"type": "principled", "base_color": _uniform(p["base_color"])}
        for key in ("metallic", "roughness", "specular", "spec_tint", "spec_trans", "sheen",
                    "clearcoat", "clearcoat_gloss"):
            d[key] = float(p[key])
        if "ior" in p:
            d["eta"] = float(p["ior"])
        return d
    raise ValueError(f"no Mitsuba BSDF for material type {m.type!r}")


def ambient_albedo(mi, bsdf) -> float:
    """Directional albedo of ``bsdf`` seen head-on: the radiance it returns towards a viewer
    along its normal under uniform unit light from every direction (transmission included:
    glass in a uniform room shows the room: the transmitted share is counted without the
    radiance scaling of one interface, which a closed object's second interface undoes).
    From Mitsuba's own BSDF sampling on a fixed 128 x 128 stratified grid (no randomness), to
    about 1e-3."""
    import drjit as dr

    n = 128
    i = dr.arange(mi.UInt32, n * n)
    u2 = mi.Point2f((mi.Float(i % n) + 0.5) / n, (mi.Float(i // n) + 0.5) / n)
    u1 = dr.fma(mi.Float(i), 0.6180339887498949, 0.5)
    u1 = u1 - dr.floor(u1)
    si = dr.zeros(mi.SurfaceInteraction3f, n * n)
    si.n = mi.Normal3f(0, 0, 1)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    si.wi = mi.Vector3f(0, 0, 1)
    _, weight = bsdf.sample(mi.BSDFContext(mi.TransportMode.Importance), si, u1, u2)
    value = float(dr.mean(mi.Float(weight[0]))[0] if dr.width(weight[0]) else 0.0)
    park_workers()
    return value


class MitsubaScene:
    """A Scene in Mitsuba (optionally with the rig's cameras and projector for real renders)."""

    def __init__(self, scene: Scene, frame: int = 0, rig: Rig | None = None,
                 pattern: np.ndarray | None = None, spp: int = 1, integrator: dict | None = None,
                 sampler: str = "grid", camera_lens=None):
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
        # the lookup's albedo: a non-matte object's light all comes from the path tracer
        self.albedo = np.array([float(o.albedo) if o.is_matte else 0.0
                                for o in scene.objects], np.float32)
        self.matte = np.array([o.is_matte for o in scene.objects], bool)
        self.textured = np.array([o.texture is not None and o.uv is not None
                                  for o in scene.objects], bool)
        d = {"type": "scene"}
        for i, m in enumerate(self.meshes):
            d[f"obj{i}"] = m
        if rig is not None:
            d["cam0"] = sensor_dict(rig.left, spp, sampler, camera_lens)
            d["cam1"] = sensor_dict(rig.right, spp, sampler, camera_lens)
            p = rig.projector
            d["proj"] = {
                "type": "projector",
                "irradiance": {"type": "bitmap", "data": mi.TensorXf(pattern[..., None]),
                               "raw": True, "filter_type": "nearest", "wrap_mode": "clamp"},
                "scale": p.brightness,
                "fov": p.fov_x,
                "fov_axis": "x",
                "to_world": to_world(mi, p.R, p.t),
            }
            d["integrator"] = integrator or {"type": "direct", "emitter_samples": 1,
                                             "bsdf_samples": 0}
        self.scene = mi.load_dict(d, optimize=False)
        self.jit = not mi.variant().startswith("scalar")
        self._ambient = None
        self.frame = None
        self._set_triangles(frame, verts)

    def ambient_albedos(self) -> np.ndarray:
        """float32 (O,) per object: its albedo when matte, else :func:`ambient_albedo` of its
        BSDF (computed once)."""
        if self._ambient is None:
            self._ambient = np.array(
                [float(o.albedo) if o.is_matte else ambient_albedo(self.mi, m.bsdf())
                 for o, m in zip(self.scene_data.objects, self.meshes, strict=True)],
                np.float32)
        return self._ambient

    def _mesh(self, i, obj, verts):
        mi = self.mi
        faces = np.asarray(obj.faces)
        if verts.ndim != 2 or verts.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(f"object {obj.name!r}: vertices must be (V, 3) and faces (F, 3)")
        if len(faces) == 0 or faces.min() < 0 or faces.max() >= len(verts):
            raise ValueError(f"object {obj.name!r}: faces must index its {len(verts)} vertices")
        props = mi.Properties()
        props["bsdf"] = mi.load_dict(bsdf_dict(mi, obj))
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
        """The float64 :class:`Triangles` of the objects with vertices ``verts`` at ``frame``."""
        objs = self.scene_data.objects
        n_faces = [len(o.faces) for o in objs]
        v_off = np.cumsum([0] + [len(v) for v in verts[:-1]])
        faces = np.concatenate([np.asarray(o.faces, np.int64) + off
                                for o, off in zip(objs, v_off, strict=True)])
        corners = np.empty((len(faces), 3, 3))
        normals = np.empty((len(faces), 3))
        _triangle_normals(np.concatenate(verts).astype(np.float64), faces, corners, normals)
        self.triangles = Triangles(
            corners=corners, normals=normals,
            plane=np.ascontiguousarray(np.einsum("ij,ij->i", normals, corners[:, 0])),
            first=np.cumsum([0] + n_faces[:-1]).astype(np.int64),
            albedo=np.repeat(self.albedo, n_faces))  # of each triangle's object
        self.frame = frame

    def set_pattern(self, pattern: np.ndarray) -> None:
        params = self.mi.traverse(self.scene)
        params["proj.irradiance.data"] = self.mi.TensorXf(np.ascontiguousarray(pattern[..., None]))
        params.update()

    def render(self, sensor: int, spp: int, seed: int = 0) -> np.ndarray:
        """float32 (H, W) radiance of camera ``sensor`` (0 left, 1 right) with the scene's
        integrator at ``spp`` samples per pixel, Monte Carlo ``seed``."""
        img = self.mi.render(self.scene, sensor=sensor, spp=spp, seed=seed)
        return np.array(img, dtype=np.float32).reshape(img.shape[0], img.shape[1], -1)[..., 0]

    # ---- ray casts -------------------------------------------------------------------------

    def trace(self, origin, targets, dirs=None, pinhole=None) -> RayHits:
        """Cast rays from ``origin``: float32 unit ``dirs`` (M, 3), or every pixel centre of
        ``pinhole`` = (width, height, f, cx, cy, R world->camera). Each hit is shadow-tested
        towards every point of ``targets``.

        Returns :class:`RayHits`.
        """
        return self.trace_many([(origin, targets, dirs, pinhole)])[0]

    def trace_many(self, jobs) -> list[RayHits]:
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
        res = RayHits.of(p.x.numpy(), p.y.numpy(), p.z.numpy(), oid.numpy(), prim.numpy(),
                         alb.numpy(), [o_.numpy() for o_ in occ])
        park_workers()
        if len(jobs) == 1:
            return [res]
        return [res.part(lo, hi) for lo, hi in zip(offs[:-1], offs[1:], strict=True)]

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
        out = RayHits.of(np.zeros(n, np.float32), np.zeros(n, np.float32),
                         np.zeros(n, np.float32), np.full(n, -1, np.int32), np.zeros(n, np.int32),
                         np.zeros(n, np.float32), [np.zeros(n, bool) for _ in targets])
        ids = {m.id(): i for i, m in enumerate(self.meshes)}
        o = mi.Point3f(*(float(v) for v in origin))
        tgts = [mi.Point3f(*(float(v) for v in t)) for t in targets]
        import drjit as dr

        for i in range(n):
            d = mi.Vector3f(*(float(v) for v in dirs[i]))
            si = self.scene.ray_intersect(mi.Ray3f(o, d))
            if not si.is_valid():
                continue
            out.px[i], out.py[i], out.pz[i] = si.p
            out.oid[i] = ids.get(si.shape.id(), -1)
            out.prim[i] = int(si.prim_index)
            out.albedo[i] = float(si.bsdf().eval_diffuse_reflectance(si)[0])
            start = o + d * (si.t * (1.0 - 1e-5))
            for k, t in enumerate(tgts):
                to = t - start
                dist = dr.norm(to)
                out.occ[k][i] = bool(self.scene.ray_test(
                    mi.Ray3f(start, to / dist, dist * (1.0 - 1e-5))))
        return out
