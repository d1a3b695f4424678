"""The renderer of one scene's frames: the views traced (through every point of the camera's
aperture when its defocus is wide), the projector's defocus levels looked up, the path-traced
term added, then the camera's blur (:class:`FrameRenderer`; the public renders and the cache
are :mod:`sim.render.frames`)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from scenes.scene import Scene
from sim.capture import CleanRender
from sim.geometry import Rig
from sim.render import lens
from sim.render.caustics import LightTracer, caustic_term, has_delta_bsdf
from sim.render.mitsuba_scene import MitsubaScene
from sim.render.optics import SMOOTH_UPSAMPLE, view_cameras
from sim.render.path import path_term
from sim.render.pattern_input import binary_planes, blurred, upsampled
from sim.render.settings import RenderSettings
from sim.render.stripes import rows_alike, stripe_defocus, stripe_levels
from sim.render.tuning import keep_freed_memory, park_workers
from sim.render.views import trace_views

__all__ = ["FrameRenderer", "projector_levels", "projector_defocus", "path_integrator"]


class FrameRenderer:
    """Renders frames of one scene, building the Mitsuba scene only when first needed."""

    def __init__(self, scene: Scene, rig: Rig, settings: RenderSettings):
        settings.check_for(rig)
        settings.check_scene(scene)
        keep_freed_memory()
        self.scene, self.rig, self.settings = scene, rig, settings
        self.mis = None
        self.ref = None

    def render(self, pats: np.ndarray, frame: int, on_step=None) -> CleanRender:
        s = self.settings
        src = blurred(pats, s.projector_blur)
        flat = planes = None
        if s.method == "lookup":  # packed while the patterns are still in cache
            flat = np.ascontiguousarray(src.reshape(len(src), -1))
            planes = binary_planes(flat)  # once for both views
        path = s.transport == "path"
        if self.mis is None:
            if s.method == "mitsuba" and path:  # Mitsuba's path integrator, Monte Carlo
                self.ref = self.mis = MitsubaScene(
                    self.scene, frame, self.rig, src[0], s.path_spp,
                    integrator=path_integrator(s.max_depth),
                    sampler="independent")
            elif s.method == "mitsuba":  # one scene with cameras and projector serves both
                self.ref = self.mis = MitsubaScene(self.scene, frame, self.rig, src[0], s.spp)
            elif path:  # the path tracer connects to a white projector
                white = np.ones(src.shape[1:], np.float32)
                self.mis = MitsubaScene(self.scene, frame, self.rig, white, 1)
            else:
                self.mis = MitsubaScene(self.scene, frame)
        self.mis.set_frame(frame)
        views = self._trace(self.rig)
        if on_step:
            on_step()
            on_step()
        cam_lens = s.optics.camera if s.optics is not None else None
        diam = {}
        if cam_lens is not None:
            diam = {v: lens.camera_diameters(cam_lens, view_cameras(self.rig, v)[0],
                                             views[v][1].depth) for v in views}
            for v, d in diam.items():
                cam = view_cameras(self.rig, v)[0]
                lens.check_defocus(cam_lens, d, views[v][1].depth, "camera", cam.width,
                                   cam.height)
        seen = [d[np.isfinite(views[v][1].depth)] for v, d in diam.items()]  # empty: no light
        largest = max((float(np.nanmax(d, initial=0.0)) for d in seen), default=0.0)
        if largest >= lens.APERTURE_MIN_COC:  # the aperture sampled: a pinhole render per point
            views = {v: (None, views[v][1]) for v in views}  # the centre's GT alone is kept
            rad, ambient = self._aperture_light(views, pats, src, flat, planes, largest)
        else:
            rad, ambient = self._light(views, self.rig, pats, src, flat, planes,
                                       s.path_spp, s.path_seed)
        if cam_lens is not None:  # the camera lens blurs everything it sees
            for v in views:
                if largest < lens.APERTURE_MIN_COC:
                    rad[v] = lens.small_disk_blur(rad[v], diam[v])
                    ambient[v] = lens.small_disk_blur(ambient[v][None], diam[v])[0]
                rad[v] = lens.blur_images(rad[v], 0.0, cam_lens.psf_px)
                ambient[v] = lens.blur_images(ambient[v][None], 0.0, cam_lens.psf_px)[0]
        return CleanRender(left=rad["left"], right=rad["right"],
                           ambient_left=ambient["left"], ambient_right=ambient["right"],
                           gt_left=views["left"][1], gt_right=views["right"][1], frame=frame)

    def _trace(self, rig: Rig, seed: int | None = None, path_spp: int | None = None) -> dict:
        """{view: (transport, ground truth)} of both views of ``rig``, the lookup with
        :meth:`RenderSettings.lookup_spp` samples (``path_spp``: the paths per pixel, default
        the settings'); under ``transport='path'``, a Monte Carlo render like its paths,
        every sub-sample is jittered at random in its grid cell, seeded by ``seed`` (default
        the ``path_seed``; :func:`~sim.render.optics.cell_jitter`)."""
        s = self.settings
        if s.transport == "path":
            seed = s.path_seed if seed is None else seed
        else:
            seed = None
        return dict(zip(("left", "right"),
                        trace_views(self.mis, rig, ("left", "right"),
                                    s.lookup_spp(path_spp, rig.left.shape), seed),
                        strict=True))

    def _projector_lens(self):
        """The projector's lens when the lookup blurs the patterns (thin-lens optics or
        ``projector_blur``), else None."""
        s = self.settings
        if s.method == "lookup" and (s.optics is not None or s.projector_blur > 0):
            return s.optics.projector if s.optics is not None else SHARP_PROJECTOR
        return None

    def _caustics(self, caustic_paths: int) -> bool:
        """Whether the render adds the caustic term: transport path by lookup, light paths
        asked for, and a surface with a delta lobe in the scene."""
        s = self.settings
        return (s.transport == "path" and s.method == "lookup" and bool(caustic_paths)
                and has_delta_bsdf(self.mis))

    def _aperture_light(self, views, pats, src, flat, planes, largest: float):
        """(radiance, ambient) per view through the camera lens: the mean of pinhole renders
        from :func:`~sim.render.lens.aperture_count` points of its aperture
        (:func:`~sim.render.lens.aperture_camera`), so that a depth edge is seen from every
        point of the lens; the path-traced and caustic terms spread their paths over the
        points (each point traces at least one per pixel: a ``path_spp`` below the points'
        count traces more paths than asked). ``views``: the lens centre's, whose projector
        depths set the projector's defocus levels. Sums in float64."""
        s = self.settings
        points = lens.aperture_points(lens.aperture_count(largest))
        path_spp = max(1, -(-s.path_spp // len(points)))
        caustic_paths = -(-s.caustic_paths // len(points))
        rad, ambient, stack = {}, {}, {}
        plens = self._projector_lens()
        if plens is not None:  # the levels of the lens centre's views, blurred once
            diam = _projector_diameters(views, self.rig, plens)
            if _stripes(pats, s.projector_blur):
                stack["stripe levels"] = _stripe_levels(diam, pats, plens)
            else:
                stack["levels"] = _level_patterns(diam, pats, s.projector_blur, plens)
        if self._caustics(caustic_paths):  # the light tracer and its projector pixels: once
            tracer = LightTracer(self.mis, self.rig, s.max_depth, plens)
            stack["light tracer"] = tracer, tracer.delta_pixels()
        for k, point in enumerate(points):
            sub = replace(self.rig, **{v: lens.aperture_camera(getattr(self.rig, v),
                                                               s.optics.camera, point)
                                       for v in ("left", "right")})
            seed = s.path_seed if k == 0 else int(np.random.SeedSequence(
                [s.path_seed, k, 0xA7]).generate_state(1)[0])
            r_k, a_k = self._light(self._trace(sub, seed, path_spp), sub, pats, src, flat,
                                   planes, path_spp, seed, stack, caustic_paths)
            for v in r_k:
                if v in rad:
                    rad[v] += r_k[v]
                    ambient[v] += a_k[v]
                else:
                    rad[v], ambient[v] = r_k[v].astype(np.float64), a_k[v].astype(np.float64)
        return ({v: (r / len(points)).astype(np.float32) for v, r in rad.items()},
                {v: (a / len(points)).astype(np.float32) for v, a in ambient.items()})

    def _light(self, views, rig, pats, src, flat, planes, path_spp, path_seed, stack=None,
               caustic_paths=None):
        """(radiance float32 (T, H, W), ambient float32 (H, W)) per view of the traced
        ``views`` of ``rig`` under every pattern, before the camera lens (``stack``: the
        projector levels shared by the aperture points, :func:`projector_levels`;
        ``caustic_paths``: per projector pixel, default the settings')."""
        s = self.settings
        path = s.transport == "path"
        ambient = {v: views[v][0].ambient for v in views}
        if self._projector_lens() is not None:
            rad = projector_defocus(views, rig, pats, s.projector_blur, self._projector_lens(),
                                     stack)
        elif s.method == "lookup":
            rad = {v: views[v][0]._render(flat, planes) for v in views}
        else:
            rad = {"left": [], "right": []}
            spp = s.path_spp if path else s.spp
            for img in src:
                self.ref.set_pattern(img)
                for i, v in enumerate(("left", "right")):
                    seed = (2 * s.path_seed + i) % 2**32 if path else 0
                    rad[v].append(self.ref.render(i, spp, seed))
            park_workers()
            rad = {v: np.stack(r) for v, r in rad.items()}
        if path:  # the path-traced term (lookup), and the ambient of non-matte surfaces
            if s.method != "lookup":
                flat = np.zeros((1, src[0].size), np.float32)
                planes = flat[0, :0].astype(np.uint32)
            terms = path_term(self.mis, rig, tuple(views), flat, planes, s.max_depth,
                              path_spp, path_seed)
            for v, (extra, amb, odd) in zip(views, terms, strict=True):
                if s.method == "lookup":
                    rad[v] = rad[v] + extra
                if odd.any():  # pixels that see a non-matte surface: the paths' ambient
                    ambient[v] = np.where(odd, amb, ambient[v])
            caustic_paths = s.caustic_paths if caustic_paths is None else caustic_paths
            if self._caustics(caustic_paths):
                tracer, pixels = (stack or {}).get("light tracer", (None, None))
                terms = caustic_term(self.mis, rig, tuple(views), flat, s.max_depth,
                                     caustic_paths, path_seed, plens=self._projector_lens(),
                                     pixels=pixels, tracer=tracer)
                for v, extra in zip(views, terms, strict=True):
                    rad[v] = rad[v] + extra
        return rad, ambient


#: the projector lens of sharp optics (``projector_blur`` alone blurs its patterns)
SHARP_PROJECTOR = lens.Lens(f_number=math.inf)


def projector_levels(views: dict, rig: Rig, pats: np.ndarray, blur: float, plens,
                     stack: dict | None = None):
    """What the projector defocus blends: (levels, the CoC diameters (K,) px of
    :func:`~sim.render.lens.defocus_levels`; weights, {view: [float32 (H, W) weight of each
    level]}; fine_src, the patterns after ``blur`` on the grid :data:`SMOOTH_UPSAMPLE` times
    finer; fine_psf, those after the lens PSF (convolutions commute: once for every level)).
    ``stack``: a dict shared by renders of one frame from several aperture points; the first
    fills it with its levels and fine patterns, the others reuse them (their pixels' weights
    clamp to its levels)."""
    diam = _projector_diameters(views, rig, plens)
    if stack and "levels" in stack:
        levels, fine_src, fine_psf = stack["levels"]
    else:
        levels, fine_src, fine_psf = _level_patterns(diam, pats, blur, plens)
        if stack is not None:
            stack["levels"] = levels, fine_src, fine_psf
    weights = {}
    for v in views:
        k, t = lens.level_weights(diam[v], levels)
        weights[v] = [lens.level_weight(k, t, j) for j in range(len(levels))]
    return levels, weights, fine_src, fine_psf


def _projector_diameters(views: dict, rig: Rig, plens) -> dict:
    """{view: float64 (H, W) projector CoC diameter (projector px) of the surface point at
    each pixel centre of the traced ``views``' ground truth}; ValueError where it is wider
    than the projector's image (:func:`~sim.render.lens.check_defocus`)."""
    p = rig.projector
    diam = {}
    for v in views:
        depth = lens.projector_depths(view_cameras(rig, v)[0], p, views[v][1].depth)
        diam[v] = lens.coc_px(plens, p.focal, p.width, depth)
        lens.check_defocus(plens, diam[v], depth, "projector", p.width, p.height)
    return diam


def _level_patterns(diam: dict, pats: np.ndarray, blur: float, plens) -> tuple:
    """(levels, fine_src, fine_psf) of :func:`projector_levels` for the diameters ``diam``."""
    up = SMOOTH_UPSAMPLE
    levels = lens.defocus_levels(np.concatenate([d.ravel() for d in diam.values()]))
    fine_src = blurred(upsampled(pats, up), up * blur)
    return levels, fine_src, lens.blur_images(fine_src, 0.0, up * plens.psf_px)


def _stripes(pats: np.ndarray, blur: float) -> bool:
    """Whether the defocus levels of ``pats`` are one row each (:mod:`sim.render.stripes`):
    stripe patterns, no Gaussian ``blur`` before the lens (a full-image blur)."""
    return blur <= 0 and rows_alike(pats)


def _stripe_levels(diam: dict, pats: np.ndarray, plens) -> tuple:
    """(levels, profiles, sharp) of stripe patterns for the projector CoC diameters ``diam``
    (:func:`~sim.render.stripes.stripe_levels`)."""
    levels = lens.defocus_levels(np.concatenate([d.ravel() for d in diam.values()]))
    return (levels, *stripe_levels(pats, levels, plens, SMOOTH_UPSAMPLE))


def projector_defocus(views: dict, rig: Rig, pats: np.ndarray, blur: float, plens,
                       stack: dict | None = None) -> dict:
    """float32 (T, H, W) lookup radiance per view under a thin-lens projector ``plens``: the
    patterns ``pats`` (after ``blur``, RenderSettings.projector_blur) convolved with the CoC
    disk (and PSF) of each level of projector depth on a grid :data:`SMOOTH_UPSAMPLE` times
    finer than the projector's, every level looked up (interpolated), each pixel blending the
    two levels around the projector depth of its centre's surface point. A level with no blur
    at all is the sharp pattern, looked up exactly. Stripe patterns take
    :mod:`sim.render.stripes` (one row per level, one pass per view: the same bytes).
    ``stack``: see :func:`projector_levels` (it also keeps each level's patterns)."""
    up = SMOOTH_UPSAMPLE
    if stack is not None and ("stripe levels" in stack or "levels" in stack):
        stripes = "stripe levels" in stack  # decided once for the frame's aperture points
    else:
        stripes = _stripes(pats, blur)
    if stripes:  # every level one row: one pass per view, the same bytes
        diam = _projector_diameters(views, rig, plens)
        if stack and "stripe levels" in stack:
            levels, profiles, sharp = stack["stripe levels"]
        else:
            levels, profiles, sharp = _stripe_levels(diam, pats, plens)
        return {v: stripe_defocus(views[v][0], profiles, sharp, up,
                                  *lens.level_weights(diam[v], levels)) for v in views}
    levels, level_w, fine_src, fine_psf = projector_levels(views, rig, pats, blur, plens, stack)
    keep = stack is not None  # aperture points share the levels; a lone render frees each
    stack = {} if stack is None else stack
    # levels whose disk falls inside one fine pixel blur nothing: their images are fine_psf's
    # values, looked up once per view (per way of looking up: "sharp", the patterns exactly,
    # or "psf", fine_psf interpolated) for the pixels any of them weighs. The same bytes as a
    # lookup per level: a pixel's lookup does not depend on which others are skipped, and
    # convolving with a delta returns its input bit for bit. None: a disk of its own.
    kernels = [lens.disk_kernel(up * d) for d in levels]
    exact = fine_psf is fine_src and blur <= 0
    group = ["sharp" if k.shape == (1, 1) and exact else "psf" if k.max() == 1.0 else None
             for k in kernels]
    rad, shared = {}, {}
    for j, d in enumerate(levels):
        if ("level", j) in stack:
            flat, planes, level_up = stack["level", j]
        elif group[j] == "sharp":
            flat = np.ascontiguousarray(pats.reshape(len(pats), -1))
            planes, level_up = binary_planes(flat), 0
        else:
            fine = fine_psf if group[j] else lens.blur_images(fine_psf, up * d, 0.0)
            flat = np.ascontiguousarray(fine.reshape(len(fine), -1))
            planes, level_up = np.zeros(0, np.uint32), up
        if keep:
            stack["level", j] = flat, planes, level_up
        for v in views:
            w = level_w[v][j]
            if len(levels) > 1 and not w.any():
                continue
            if group[j] is None:
                img = views[v][0]._render(flat, planes, level_up, skip=w == 0)
            elif (v, group[j]) in shared:
                img = shared[v, group[j]]
            else:
                used = np.logical_or.reduce([level_w[v][i] != 0 for i in range(len(levels))
                                             if group[i] == group[j]])
                img = shared[v, group[j]] = views[v][0]._render(flat, planes, level_up,
                                                                skip=~used)
            rad[v] = img * w if v not in rad else rad[v] + img * w
            if len(levels) == 1:
                rad[v] = img
    return rad


def path_integrator(max_depth: int) -> dict:
    """Mitsuba's ``path`` integrator as the reference uses it: ``max_depth`` segments, no
    Russian roulette (like :mod:`sim.render.path`); Mitsuba picks its passes."""
    return {"type": "path", "max_depth": int(max_depth), "rr_depth": int(max_depth)}
