"""Rendering frames: the public renders, the cache, and the capture record.

A scene is built in Mitsuba once per capture; moving objects are updated in place per frame.
``RenderSettings(method='mitsuba')`` instead renders each pattern with Mitsuba's ``direct``
integrator (``path`` under ``transport='path'``), swapping ``proj.irradiance.data`` without
reloading (same GT); it and :func:`render_reference` are the independent check of the lookup.
``transport='path'`` with the lookup adds the path-traced term of :mod:`sim.render.path`
(traced once per view for all patterns) to the exact direct lookup.
"""

from __future__ import annotations

import numpy as np

from scenes.limits import check_available_memory
from scenes.scene import MATERIAL_CLASSES, Scene
from sim import backend
from sim.cache import cache_key, resolve_cache
from sim.capture import Capture, CleanRender, sensor_frames
from sim.geometry import Rig
from sim.patterns import array_sha256
from sim.render.mitsuba_scene import MitsubaScene
from sim.render.pattern_input import pattern_images, patterns_meta
from sim.render.renderer import FrameRenderer, path_integrator
from sim.render.settings import RENDER_FORMAT, RenderSettings
from sim.render.tuning import park_workers
from sim.sensor import SensorModel, check_frames_memory

__all__ = ["render_clean", "render_capture", "render_reference"]

DEFAULT_SENSOR = SensorModel()
DEFAULT_SETTINGS = RenderSettings()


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
        "rig": rig.fingerprint(), "patterns": array_sha256(pats), "frame": int(frame),
        "settings": settings.to_dict(), "package": _package_version(),
        "variant": backend.variant(), "mitsuba": mi.__version__,
    })


def _check_inputs(scene, rig, frame):
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be a scenes.scene.Scene (use scenes.load_scene(name)), got "
                         f"{type(scene).__name__}")
    if not isinstance(rig, Rig):
        raise ValueError(f"rig must be a sim.geometry.Rig (e.g. Rig.default()), got "
                         f"{type(rig).__name__}")
    if isinstance(frame, bool) or int(frame) != frame or frame < 0:
        raise ValueError(f"frame must be an integer >= 0, got {frame!r}")


def _cached_frame(renderer: FrameRenderer, store, pats, frame, on_step=None) -> CleanRender:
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


# The peak resident memory of a render with the default settings, measured with
# `activestereo render table --no-cache` (maximum resident set; SNB, 3 frames, at --scale 0.5,
# 1, 2, 3, 5: 0.39, 0.61, 1.44, 2.85, 7.45 GB; Gray, 6 frames, at --scale 2: 2.21 GB; samples
# per pixel change nothing): about 340 MB, 270 bytes per camera pixel and 210 more per frame.
# Rounded up: the model is 0 to 8 % above each measurement.
RENDER_BASE_BYTES = 350e6
RENDER_BYTES_PER_PIXEL = 280
RENDER_BYTES_PER_PIXEL_FRAME = 215


def render_peak_bytes(n_frames: int, height: int, width: int) -> float:
    """The estimated peak memory (bytes) of rendering ``n_frames`` frames of ``width`` x
    ``height`` px per camera (the measured model above)."""
    return RENDER_BASE_BYTES + height * width * (RENDER_BYTES_PER_PIXEL
                                                 + RENDER_BYTES_PER_PIXEL_FRAME * n_frames)


def render_clean(scene: Scene, rig: Rig, patterns, frame: int = 0, *,
                 settings: RenderSettings = DEFAULT_SETTINGS, cache=False) -> CleanRender:
    """Noise-free render of ``scene`` at ``frame`` under every pattern, both cameras.

    Parameters
    ----------
    scene : scenes.scene.Scene.
    rig : sim.geometry.Rig.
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
    return _cached_frame(FrameRenderer(scene, rig, settings), resolve_cache(cache), pats,
                         int(frame))


def render_capture(scene: Scene, rig: Rig, patterns, *, n_frames: int | None = None,
                   sensor: SensorModel = DEFAULT_SENSOR, seed=0,
                   settings: RenderSettings = DEFAULT_SETTINGS, cache=True,
                   progress: bool = False) -> Capture:
    """Render a capture: N frames per camera, frame f lit by pattern f % T, sensor applied.

    Parameters
    ----------
    scene, rig, patterns, settings : as in :func:`render_clean`.
    n_frames : number of frames; default ``scene.n_frames`` for a dynamic scene, else T (one
        frame per pattern). Static scenes repeat the clean render of pattern f % T with fresh
        noise per frame; dynamic scenes move objects to frame f and render its own GT.
    sensor : SensorModel applied to every frame (:func:`sim.sensor.apply_sensor`).
    seed : int or sequence of ints; frame f of the left and right view draws its noise from
        the streams (seed, 0, f) and (seed, 1, f).
    cache : True (default folder), False, a folder or a RenderCache; clean renders are
        cached, the sensor is always re-applied.
    progress : show a tqdm bar on stderr.

    Returns
    -------
    Capture.
    """
    _check_inputs(scene, rig, 0)
    values = pattern_images(patterns, rig, response=False)
    pats = np.ascontiguousarray(rig.projector.response(values))
    n_pat = len(pats)
    dynamic = scene.is_dynamic
    if n_frames is None:
        n_frames = scene.n_frames if dynamic else n_pat
    if isinstance(n_frames, bool) or int(n_frames) != n_frames or n_frames < 1:
        raise ValueError(f"n_frames must be an integer >= 1, got {n_frames!r}")
    n_frames = int(n_frames)
    check_frames_memory(n_frames, rig.left.height, rig.left.width, sensor, dynamic=dynamic)
    check_available_memory(render_peak_bytes(n_frames, rig.left.height, rig.left.width),
                           f"a render of {n_frames} frames of {rig.left.width} x "
                           f"{rig.left.height} px", "pass a smaller --scale or fewer frames")
    store = resolve_cache(cache)
    renderer = FrameRenderer(scene, rig, settings)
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
                  "objects": [{"name": o.name, "albedo": float(o.albedo),
                               "material": o.material_dict()} for o in scene.objects]},
        "materials": {"classes": list(MATERIAL_CLASSES),
                      "objects": [o.material_class for o in scene.objects]},
        "rig": rig.to_dict(),
        "patterns": patterns_meta(patterns, values),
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
                     reload_per_pattern: bool = False, integrator: str = "direct",
                     max_depth: int = 5, seed: int = 0,
                     sampler: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Real Mitsuba renders (projector emitter) of every pattern.

    The independent check of the lookup, and the benchmark's baseline: with
    ``reload_per_pattern`` the Mitsuba scene is rebuilt and reloaded for each pattern.
    ``integrator``: 'direct' (``emitter_samples=1, bsdf_samples=0``) or 'path' (``max_depth``
    segments, no Russian roulette); ``sampler``: 'grid' (default for 'direct': exact sub-pixel
    grid, ``spp`` a perfect square) or 'independent' (default for 'path'), Monte Carlo
    ``seed`` (the same for both cameras and every pattern). The same ``seed`` and sampler
    give both integrators the same first hits, so path - direct is the indirect light alone.
    Returns (left, right) float32 (T, H, W) radiance.
    """
    _check_inputs(scene, rig, frame)
    if integrator not in ("direct", "path"):
        raise ValueError(f"integrator must be 'direct' or 'path', got {integrator!r}")
    sampler = sampler or ("grid" if integrator == "direct" else "independent")
    if sampler not in ("grid", "independent"):
        raise ValueError(f"sampler must be 'grid' or 'independent', got {sampler!r}")
    if sampler == "grid":
        RenderSettings(spp=spp, optics=None).check_for(rig)  # Mitsuba's pinholes
    if integrator == "path":
        RenderSettings(transport="path", max_depth=max_depth, optics=None).check_for(rig)
    integ = path_integrator(max_depth) if integrator == "path" else None
    pats = pattern_images(patterns, rig)
    left, right = [], []
    ref = None
    for img in pats:
        if ref is None or reload_per_pattern:
            ref = MitsubaScene(scene, frame, rig, img, spp, integrator=integ, sampler=sampler)
        else:
            ref.set_pattern(img)
        left.append(ref.render(0, spp, seed))
        right.append(ref.render(1, spp, seed))
    park_workers()  # after the renders, not between them: they share the warm pool
    return np.stack(left), np.stack(right)
