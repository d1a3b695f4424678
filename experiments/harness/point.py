"""One point rendered, matched and scored: the unit of ``bench`` and ``sweep``.

A *point* is a plain dict of the parameters of :mod:`experiments.harness.parameters` (scene,
pattern set, rig, optics, sensor, engine); :func:`run_point` checks it, renders it (through
the render cache), matches it and scores it against the exact ground truth over the regions
of :mod:`experiments.evaluation.regions`. Static scenes are matched on their first ``wt``
frames; dynamic scenes on every frame from ``score_from`` on, each over its trailing ``wt``
frames, and the scores are pooled over those frames.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping

import numpy as np

from experiments.evaluation.regions import score_maps
from experiments.harness.parameters import LENS_PARAMETERS, check_point, optics_of, point_key

__all__ = ["run_point", "patterns_for_rig", "to_float"]


#: rows of a warm-up call (taller than any window): the first call of a kernel compiles it
#: (numba) or loads its cache, so timings start with a call on the top rows of the images
WARM_UP_ROWS = 48


# --------------------------------------------------------------------------------------------
# Rendering
# --------------------------------------------------------------------------------------------

def patterns_for_rig(family: str, rig, *, stripe_px: int | None = None,
                     band_px: int | None = None, seed: int = 0):
    """The PatternSet ``family`` for ``rig``'s projector (None for "none"; "single-shot" is
    the one-image SNB of Fig. 6c). Default stripes 4 px and bands 2 px at a 1024 px wide
    projector, scaled with its width."""
    from sim import patterns as pattern_lib

    if family == "none":
        return None
    p = rig.projector
    stripe = stripe_px or max(1, round(4 * p.width / 1024))
    if family == "single-shot":
        band = band_px or max(1, round(2 * p.width / 1024))
        return pattern_lib.single_shot_snb(width=p.width, height=p.height, stripe_px=stripe,
                                           band_px=band)
    return pattern_lib.pattern_set(family, width=p.width, height=p.height, stripe_px=stripe,
                                   seed=seed)


def _scene(p: dict):
    import scenes

    if p["wall_slant_deg"] is not None:
        return scenes.slanted_wall(p["wall_slant_deg"])
    return scenes.load_scene(p["scene"], frames=p["frames"])


def _rig(p: dict):
    from sim.geometry import Rig

    return Rig.default(p["scale"], baseline=p["baseline"],
                       projector_offset=tuple(p["projector_offset"]),
                       projector_roll_deg=p["projector_roll_deg"])


#: the parameters that decide a point's capture (the rest decide its matching)
RENDER_PARAMETERS = ("scene", "pattern", "stripe_px", "band_px", "noise", "ambient", "exposure",
                     "scale", "baseline", "projector_offset", "projector_roll_deg",
                     "wall_slant_deg", "spp", "blur", "optics", *LENS_PARAMETERS, "transport",
                     "max_depth", "path_spp", "frames", "seed")


def render_key(p: dict) -> str:
    """A text naming the capture of the checked point ``p``: points with equal keys render
    the same frames. Without ``frames`` a static scene renders ``wt`` frames (and the sensor
    noise of each frame depends on how many are drawn), so ``wt`` is part of the key then."""
    sub = {k: p[k] for k in RENDER_PARAMETERS}
    if sub["frames"] is None:
        sub["frames"] = {"wt": p["wt"]}
    return json.dumps(sub, sort_keys=True)


def render_point(p: dict, *, cache=True):
    """(scene, rig, Capture) of the checked point ``p`` (:func:`check_point`)."""
    from dataclasses import replace

    from sim.render import RenderSettings, render_capture
    from sim.sensor import SensorModel

    rig = _rig(p)
    scene = _scene(p)
    images = patterns_for_rig(p["pattern"], rig, stripe_px=p["stripe_px"],
                              band_px=p["band_px"], seed=p["seed"])
    d = SensorModel()
    sensor = replace(d, noise=p["noise"],
                     ambient=d.ambient if p["ambient"] is None else p["ambient"],
                     exposure=d.exposure if p["exposure"] is None else p["exposure"])
    n_frames = p["frames"] or (None if scene.is_dynamic else p["wt"])
    transport = p["transport"] or ("direct" if scene.is_matte else "path")
    optics = optics_of(p)
    if transport == "path":
        settings = RenderSettings(spp=p["spp"], projector_blur=p["blur"], transport="path",
                                  max_depth=p["max_depth"], path_spp=p["path_spp"],
                                  path_seed=p["seed"] % 2**32, optics=optics)
    else:
        settings = RenderSettings(spp=p["spp"], projector_blur=p["blur"], optics=optics)
    capture = render_capture(scene, rig, images, n_frames=n_frames, sensor=sensor,
                             seed=p["seed"], settings=settings, cache=cache)
    return scene, rig, capture


# --------------------------------------------------------------------------------------------
# Masks and scores
# --------------------------------------------------------------------------------------------

def to_float(images: np.ndarray) -> np.ndarray:
    """Sensor DN (uint8 / uint16) -> float32 in [0, 1]."""
    scale = 255.0 if images.dtype == np.uint8 else 65535.0
    return images.astype(np.float32) / np.float32(scale)


# --------------------------------------------------------------------------------------------
# Matching
# --------------------------------------------------------------------------------------------

def engine_call(p: dict, calib: dict | None = None):
    """(function(left, right, max_disp) -> float32 (H, W) disparity NaN = invalid, the
    :class:`~experiments.harness.engines.EngineHandle`) for the checked point ``p``; left /
    right are float32 (T, H, W) stacks of ``wt`` frames; ``calib`` goes to a command's
    ``{calib}``."""
    from experiments.harness.engines import resolve_engine

    engine = resolve_engine(p["engine"], calib=calib)
    wx, wy = p["window"]
    window = (wx, wy, p["wt"]) if engine.spacetime or (engine.spacetime is None
                                                       and p["wt"] > 1) else (wx, wy)
    options = dict(window=window, cost=p["cost"], lr_check=p["lr_check"],
                   lr_tolerance=p["lr_tolerance"], subpixel=p["subpixel"],
                   **p["engine_options"])

    def call(left, right, max_disp):
        return engine.run(left, right, max_disp=max_disp, **options)

    return call, engine


def _match_frames(p: dict, capture, max_disp: int, frames: list[int], rows: int | None = None
                  ) -> dict[int, np.ndarray]:
    """{frame: disparity} for ``frames``, each over its trailing wt frames (frames 0..wt-1
    for the first ones); only the top ``rows`` image rows when given."""
    crop = slice(None) if rows is None else slice(0, rows)
    left, right = to_float(capture.left[:, crop]), to_float(capture.right[:, crop])
    call, engine = engine_call(p, capture.rig.calib())
    wt = p["wt"]
    if engine.name == "spacetime" and len(frames) > 1:  # one pass shares the windows' work
        from stereo import spacetime_sequence

        wx, wy = p["window"]
        seq = spacetime_sequence(left[:frames[-1] + 1], right[:frames[-1] + 1], max_disp,
                                 window=(wx, wy, wt), cost=p["cost"], lr_check=p["lr_check"],
                                 lr_tolerance=p["lr_tolerance"], subpixel=p["subpixel"],
                                 **p["engine_options"])
        return {f: seq[f] for f in frames}
    out = {}
    for f in frames:
        s = max(0, f - wt + 1)
        out[f] = call(left[s:s + wt], right[s:s + wt], max_disp)
    return out


def scored_frames(p: dict, capture) -> list[int]:
    """The frames of ``capture`` the checked point ``p`` scores: [0] for a static scene, else
    ``score_from`` (default wt - 1) to the last."""
    if not capture.meta["scene"]["dynamic"]:
        return [0]
    first = p["wt"] - 1 if p["score_from"] is None else p["score_from"]
    if first >= capture.n_frames:
        raise ValueError(f"score_from: frame {first} but the capture has {capture.n_frames} "
                         "frames; pass a smaller score_from or more frames")
    return list(range(first, capture.n_frames))


def match_point(p: dict, capture, *, rows: int | None = None) -> dict[int, np.ndarray]:
    """{frame: float32 (H, W) disparity, NaN = none} of the checked point ``p`` on
    ``capture``, for its :func:`scored_frames`; ``rows``: match only the top rows (a warm-up
    call)."""
    max_disp = p["max_disp"] or capture.rig.ndisp
    return _match_frames(p, capture, max_disp, scored_frames(p, capture), rows)


def run_point(params: Mapping, *, cache=True) -> dict:
    """Render, match and score one point. Returns a JSON-able row:
    ``{"key", "params" (filled in), "metrics": {region: scores}, "frames" (scored),
    "timing": {"render_s", "match_s"}, "status": "ok"}``; rates are fractions, errors px,
    depth m. Raises ValueError for a point that cannot work."""
    p = check_point(params)
    t0 = time.perf_counter()
    _, _, capture = render_point(p, cache=cache)
    t1 = time.perf_counter()
    maps = match_point(p, capture)
    t2 = time.perf_counter()
    scores = score_maps(capture, maps, p["wt"], p["depth_bands"])
    return {"key": point_key(p), "params": p, "metrics": scores,
            "frames": sorted(maps), "timing": {"render_s": t1 - t0, "match_s": t2 - t1},
            "status": "ok"}
