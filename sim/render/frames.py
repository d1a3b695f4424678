"""Rendering frames: the public renders, the cache, and the capture record.

A scene is built in Mitsuba once per capture; moving objects are updated in place per frame.
``RenderSettings(method='mitsuba')`` instead renders each pattern with Mitsuba's ``direct``
integrator, swapping ``proj.irradiance.data`` without reloading (same GT); it and
:func:`render_reference` are the independent check of the lookup.
"""

from __future__ import annotations

import numpy as np

from scenes.scene import Scene
from sim import backend
from sim.cache import cache_key, resolve_cache
from sim.capture import Capture, CleanRender, sensor_frames
from sim.patterns import array_sha256
from sim.render.mitsuba_scene import MitsubaScene
from sim.render.pattern_input import (
    binary_planes,
    blurred,
    pattern_images,
    patterns_meta,
)
from sim.render.settings import RENDER_FORMAT, RenderSettings
from sim.render.tuning import keep_freed_memory, park_workers
from sim.render.views import trace_views
from sim.rig import Rig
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
        raise ValueError(f"rig must be a sim.rig.Rig (e.g. Rig.default()), got "
                         f"{type(rig).__name__}")
    if isinstance(frame, bool) or int(frame) != frame or frame < 0:
        raise ValueError(f"frame must be an integer >= 0, got {frame!r}")


class _FrameRenderer:
    """Renders frames of one scene, building the Mitsuba scene only when first needed."""

    def __init__(self, scene: Scene, rig: Rig, settings: RenderSettings):
        settings.check_for(rig)
        keep_freed_memory()
        self.scene, self.rig, self.settings = scene, rig, settings
        self.mis = None
        self.ref = None

    def render(self, pats: np.ndarray, frame: int, on_step=None) -> CleanRender:
        s = self.settings
        src = blurred(pats, s.projector_blur)
        if s.method == "lookup":  # packed while the patterns are still in cache
            flat = np.ascontiguousarray(src.reshape(len(src), -1))
            planes = binary_planes(flat)  # once for both views
        if self.mis is None:
            if s.method == "mitsuba":  # one scene with cameras and projector serves both
                self.ref = self.mis = MitsubaScene(self.scene, frame, self.rig, src[0], s.spp)
            else:
                self.mis = MitsubaScene(self.scene, frame)
        self.mis.set_frame(frame)
        views = dict(zip(("left", "right"),
                         trace_views(self.mis, self.rig, ("left", "right"), s.spp),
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
            park_workers()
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
                 settings: RenderSettings = DEFAULT_SETTINGS, cache=False) -> CleanRender:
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
    check_frames_memory(n_frames, rig.left.height, rig.left.width, sensor, dynamic=dynamic)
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
        "patterns": patterns_meta(patterns, pats),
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
    RenderSettings(spp=spp).check_for(rig)
    pats = pattern_images(patterns, rig)
    left, right = [], []
    ref = None
    for img in pats:
        if ref is None or reload_per_pattern:
            ref = MitsubaScene(scene, frame, rig, img, spp)
        else:
            ref.set_pattern(img)
        left.append(ref.render(0, spp))
        right.append(ref.render(1, spp))
    park_workers()  # after the renders, not between them: they share the warm pool
    return np.stack(left), np.stack(right)
