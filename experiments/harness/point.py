"""One configuration of the rig, rendered, matched and scored: the unit of ``bench`` and
``sweep``.

A *point* is a plain dict of the parameters in :data:`PARAMETERS` (scene, pattern set, rig,
sensor, engine); :func:`check_point` validates one and fills in its defaults without any work,
:func:`run_point` renders it (through the render cache), matches it and scores it against
the exact ground truth. Static scenes are matched on their first ``wt`` frames; dynamic scenes
on every frame from ``score_from`` on, each over its trailing ``wt`` frames, and the scores are
pooled over those frames. Regions scored: ``nonocc`` (the evaluated mask, docs/evaluation.md),
``all`` (every pixel with GT), ``moving`` (dynamic scenes: where the GT changes within the
max(wt, score_from + 1) frames ending at a scored frame, :func:`score_maps`),
``sideways`` (surfaces facing sideways, |n_x| > 0.8, where the scene has some) and
``material:<class>`` (each material class, where the scene shows more than one) and, with
``depth_bands``, ``depth:<lo>-<hi>`` (the evaluated pixels whose GT camera-z depth lies in
[lo, hi) metres).
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["Parameter", "PARAMETERS", "REGION_KEYS", "check_point", "point_key", "run_point",
           "patterns_for_rig", "moving_mask", "sideways_mask", "depth_band_masks",
           "to_float"]


@dataclass(frozen=True)
class Parameter:
    """One parameter of a point: ``kind`` is "int", "float", "bool", "str", "floats" (a list
    of numbers), "ints" or "dict"; ``default`` None means "derived" (``help`` says how)."""

    name: str
    kind: str
    default: object
    help: str
    minimum: float | None = None
    length: int | None = None  # "floats" / "ints": the number of values, or None for any


SPACETIME_DEFAULT_WT = 3
#: rows of a warm-up call (taller than any window): the first call of a kernel compiles it
#: (numba) or loads its cache, so timings start with a call on the top rows of the images
WARM_UP_ROWS = 48

PARAMETERS: dict[str, Parameter] = {p.name: p for p in (
    Parameter("scene", "str", "wall", "built-in scene name or YAML scene file"),
    Parameter("pattern", "str", "snb", "pattern family (activestereo patterns --list), "
              "single-shot (the SNB in one image) or none (projector off)"),
    Parameter("stripe_px", "int", None, "stripe width in projector px (default 4 at scale 1, "
              "scaled with the projector)", minimum=1),
    Parameter("band_px", "int", None, "single-shot band height in projector px (default 2 at "
              "scale 1, scaled)", minimum=1),
    Parameter("wt", "int", None, "frames per space-time window (default 3; 1 for spatial "
              "engines, which match one frame)", minimum=1),
    Parameter("window", "ints", None, "spatial window (x, y) in px (default 5x3 for space-time "
              "engines, 5x5 for spatial ones)", minimum=1, length=2),
    Parameter("cost", "str", "sad", "matching cost (activestereo match --help lists them)"),
    Parameter("engine", "str", "spacetime", "registered engine name, or module:function"),
    Parameter("engine_options", "dict", None, "extra keyword options of the engine"),
    Parameter("lr_check", "bool", True, "left/right consistency check"),
    Parameter("lr_tolerance", "float", 1.0, "left/right check tolerance, px", minimum=0),
    Parameter("subpixel", "bool", True, "sub-pixel refinement"),
    Parameter("max_disp", "int", None, "disparities d < max_disp are searched (default the "
              "rig's ndisp)", minimum=1),
    Parameter("noise", "bool", True, "photon and read noise"),
    Parameter("ambient", "float", None, "ambient light, DN per unit albedo (default the "
              "sensor's)", minimum=0),
    Parameter("exposure", "float", None, "DN per unit radiance (default the sensor's)",
              minimum=0),
    Parameter("scale", "float", 1.0, "rig resolution factor (1 = 640x480 cameras)",
              minimum=0),
    Parameter("baseline", "float", 0.10, "baseline, metres", minimum=0),
    Parameter("projector_offset", "floats", (0.0, 0.0, 0.0), "projector offset from the "
              "baseline midpoint (dx, dy, dz), metres; dy < 0 is above", length=3),
    Parameter("projector_roll_deg", "float", 0.0, "projector turned about its axis, degrees"),
    Parameter("wall_slant_deg", "float", None, "scene 'wall' only: turn the wall about the "
              "vertical axis by this angle, degrees (0 = fronto-parallel)"),
    Parameter("spp", "int", 4, "samples per pixel (a perfect square)", minimum=1),
    Parameter("blur", "float", 0.0, "projector defocus, Gaussian sigma in projector px",
              minimum=0),
    Parameter("optics", "str", "thin-lens", "thin-lens (the rig's lenses: defocus and PSF, "
              "docs/render-model.md 'Optics') or sharp (ideal pinholes)"),
    Parameter("camera_psf", "float", None, "optics thin-lens: camera PSF, Gaussian sigma in "
              "camera px (default the Optics default's)", minimum=0),
    Parameter("projector_psf", "float", None, "optics thin-lens: projector PSF, Gaussian sigma "
              "in projector px (default the Optics default's)", minimum=0),
    Parameter("camera_f_number", "float", None, "optics thin-lens: the cameras' f-number, > 0 "
              "(default the Optics default's)", minimum=0),
    Parameter("projector_f_number", "float", None, "optics thin-lens: the projector's "
              "f-number, > 0 (default the Optics default's)", minimum=0),
    Parameter("focus_m", "float", None, "optics thin-lens: focus distance of the cameras and "
              "the projector, metres (default the Optics default's)", minimum=0),
    Parameter("transport", "str", None, "light transport: direct or path (default: direct "
              "for a matte scene, path for one with other materials)"),
    Parameter("max_depth", "int", 5, "transport path: longest path in segments (2 = direct "
              "light only)", minimum=2),
    Parameter("path_spp", "int", 64, "transport path: Monte Carlo paths per pixel", minimum=1),
    Parameter("frames", "int", None, "frames rendered (default: wt for a static scene, the "
              "scene's frames for a moving one)", minimum=1),
    Parameter("score_from", "int", None, "moving scenes: first scored frame (default wt - 1, "
              "the first with a full window)", minimum=0),
    Parameter("seed", "int", 0, "seed of the sensor noise and of random patterns", minimum=0),
    Parameter("depth_bands", "floats", None, "band edges in metres (camera z, increasing): "
              "also score regions depth:<lo>-<hi> over [lo, hi) (default none)", minimum=0),
)}

#: the lens parameters of ``optics: thin-lens`` (None = the Optics default's value): the
#: settings of :meth:`sim.render.lens.Optics.adjusted`
LENS_PARAMETERS = ("camera_psf", "projector_psf", "camera_f_number", "projector_f_number",
                   "focus_m")
#: parameters added after sweep rows were first written, with the value every older row had:
#: a row without them was computed so (sweep rows are read with them filled in), and a point
#: at these values keeps the key it had before they existed (:func:`point_key`)
LATER_PARAMETERS = {"depth_bands": None, "optics": "sharp",
                    **{name: None for name in LENS_PARAMETERS}}

#: the numbers kept per region (ETH3D / Middlebury metrics of experiments.evaluation.metrics)
REGION_KEYS = ("coverage", "rms", "avgerr", "bias", "bad_0_5", "bad_1_0", "bad_2_0", "bad_4_0",
               "invalid", "totbad_1_0", "a90", "d1", "depth_rms_m", "n_evaluated",
               "n_estimated")


def _fail(key: str, expected: str, value) -> ValueError:
    text = repr(value) if not isinstance(value, str) else f"'{value}'"
    return ValueError(f"{key}: expected {expected}, got {text[:80]}")


def _value(p: Parameter, value):
    """``value`` checked against ``p`` (ValueError naming the key), as a JSON-able value."""
    if value is None:
        return None
    kind, key = p.kind, p.name
    low = "" if p.minimum is None else f" >= {p.minimum:g}"
    if kind == "bool":
        if not isinstance(value, bool):
            raise _fail(key, "true or false", value)
        return value
    if kind == "str":
        if not isinstance(value, str) or not value:
            raise _fail(key, "a non-empty string", value)
        return value
    if kind == "dict":
        if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
            raise _fail(key, "a mapping of option names to values", value)
        return {k: value[k] for k in sorted(value)}
    if kind in ("int", "float"):
        return _number(key, value, integer=kind == "int", minimum=p.minimum, what=low)
    if kind in ("floats", "ints"):
        if isinstance(value, str) or not hasattr(value, "__len__"):
            raise _fail(key, f"a list of {p.length or 'some'} numbers", value)
        if p.length is not None and len(value) != p.length:
            raise _fail(key, f"a list of {p.length} numbers", value)
        return [_number(key, v, integer=kind == "ints", minimum=p.minimum, what=low)
                for v in value]
    raise AssertionError(kind)


def _number(key, value, *, integer: bool, minimum, what: str):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise _fail(key, ("an integer" if integer else "a number") + what, value)
    if integer and float(value) != int(value):
        raise _fail(key, "an integer" + what, value)
    v = int(value) if integer else float(value)
    if not math.isfinite(v) or (minimum is not None and v < minimum):
        raise _fail(key, ("an integer" if integer else "a finite number") + what, value)
    if minimum == 0 and key in ("scale", "baseline") and v == 0:
        raise _fail(key, "a number > 0", value)
    return v


def _engine_record(name: str):
    """(spacetime: True / False / None for an external engine, option names or None)."""
    from experiments.harness.engines import resolve_engine

    try:
        engine = resolve_engine(name)
    except ValueError as exc:
        raise ValueError(str(exc) if str(exc).startswith("engine") else f"engine: {exc}") \
            from None
    return engine.spacetime, engine.options


def _check_scene(name: str) -> None:
    """ValueError unless ``name`` is a built-in scene or a scene file that exists (its
    contents are checked when it is loaded)."""
    import os

    import scenes

    if name in scenes.builtin_names():
        return
    if name.endswith((".yaml", ".yml")) or os.sep in name:
        if not os.path.isfile(name):
            raise ValueError(f"scene: no scene file {name!r}; pass a built-in scene "
                             f"({', '.join(scenes.builtin_names())}) or a YAML file")
        return
    raise ValueError(f"scene: unknown scene {name!r}; pass one of "
                     f"{', '.join(scenes.builtin_names())} or a YAML scene file")


def check_point(params: Mapping) -> dict:
    """A validated copy of ``params`` with every parameter filled in (derived defaults
    resolved), in :data:`PARAMETERS` order. ValueError with one line naming the key. No
    rendering; fast."""
    if not isinstance(params, Mapping):
        raise ValueError(f"a point must be a mapping of parameters, got "
                         f"{type(params).__name__}")
    unknown = [k for k in params if k not in PARAMETERS]
    if unknown:
        raise ValueError(f"unknown parameter '{unknown[0]}'; known: {', '.join(PARAMETERS)}")
    p = {name: _value(spec, params.get(name, spec.default))
         for name, spec in PARAMETERS.items()}
    from sim.patterns import FAMILIES
    from stereo import COSTS

    _check_scene(p["scene"])
    if p["pattern"] not in (*FAMILIES, "single-shot", "none"):
        raise ValueError(f"pattern: unknown family '{p['pattern']}'; pass one of "
                         f"{', '.join((*FAMILIES, 'single-shot', 'none'))}")
    if p["cost"] not in COSTS:
        raise ValueError(f"cost: unknown cost '{p['cost']}'; pass one of {', '.join(COSTS)}")
    spacetime, options = _engine_record(p["engine"])
    if p["wt"] is None:
        p["wt"] = SPACETIME_DEFAULT_WT if spacetime else 1
    elif spacetime is False and p["wt"] != 1:
        raise ValueError(f"wt: engine '{p['engine']}' matches one frame; pass wt: 1 or a "
                         f"space-time engine")
    if p["window"] is None:
        p["window"] = [5, 3] if spacetime else [5, 5]
    p["engine_options"] = p["engine_options"] or {}
    if options is not None:
        from experiments.harness.engines import POINT_OPTIONS

        for key in p["engine_options"]:
            if key not in options or key in POINT_OPTIONS:
                raise ValueError(f"engine_options: engine '{p['engine']}' has no extra option "
                                 f"'{key}' (window, cost, lr_check, lr_tolerance and subpixel "
                                 f"are parameters of the point); it takes "
                                 f"{', '.join(o for o in options if o not in POINT_OPTIONS)}")
    if p["optics"] not in ("thin-lens", "sharp"):
        raise ValueError(f"optics: expected thin-lens or sharp, got '{p['optics']}'")
    lens_set = [k for k in LENS_PARAMETERS if p[k] is not None]
    if p["optics"] == "sharp" and lens_set:
        raise ValueError(f"{lens_set[0]}: applies to optics thin-lens; leave it out with "
                         "optics sharp (ideal pinholes)")
    if p["optics"] == "thin-lens":
        optics_of(p)  # a bad lens (f-number 0, focus inside the focal length) fails here
    if p["transport"] not in (None, "direct", "path"):
        raise ValueError(f"transport: expected direct or path, got '{p['transport']}'")
    if p["spp"] != math.isqrt(p["spp"]) ** 2:
        raise ValueError(f"spp: expected a perfect square (1, 4, 9, ...), got {p['spp']}")
    if p["wall_slant_deg"] is not None:
        if p["scene"] != "wall":
            raise ValueError(f"wall_slant_deg: only for scene 'wall', got scene "
                             f"'{p['scene']}'")
        if not -80 <= p["wall_slant_deg"] <= 80:
            raise ValueError(f"wall_slant_deg: expected an angle in -80..80 degrees, got "
                             f"{p['wall_slant_deg']:g}")
    for axis, size in zip("xy", p["window"], strict=True):
        if size % 2 == 0:
            raise ValueError(f"window: the {axis} size {size} is even; pass odd sizes (a window "
                             "has a centre pixel), e.g. [5, 3]")
    width = round(640 * p["scale"])
    if p["max_disp"] is not None and p["max_disp"] >= width:
        raise ValueError(f"max_disp: {p['max_disp']} is not less than the image width {width} "
                         f"at scale {p['scale']:g}; pass max_disp <= {width - 1}")
    if p["frames"] is not None and p["score_from"] is not None \
            and p["score_from"] >= p["frames"]:
        raise ValueError(f"score_from: frame {p['score_from']} but only {p['frames']} frames "
                         f"are rendered; pass score_from <= {p['frames'] - 1}")
    bands = p["depth_bands"]
    if bands is not None and (len(bands) < 2 or bands[0] <= 0
                              or any(b <= a for a, b in zip(bands, bands[1:], strict=False))):
        raise ValueError(f"depth_bands: expected at least 2 increasing depths > 0 m (band "
                         f"edges), e.g. [1.0, 1.4, 1.8], got {bands}")
    if p["frames"] is not None and p["frames"] < p["wt"]:
        raise ValueError(f"frames: {p['frames']} frames cannot fill a window of wt = "
                         f"{p['wt']}; pass frames >= wt")
    return p



def point_key(params: Mapping) -> str:
    """A stable 16-hex-digit id of the point: sha256 of its filled-in parameters (with
    thin-lens optics the lenses themselves, defaults resolved, so a lens default that changes
    is a new point) and, for a scene file, of the file's bytes (an edited scene file is a new
    point; an external engine's code and the renderer's version are not part of the key)."""
    import scenes

    p = check_point(params)
    keyed = dict(p)
    if keyed["optics"] == "thin-lens":  # keyed by the lenses themselves, defaults resolved
        keyed["lenses"] = optics_of(p).to_dict()
        for name in LENS_PARAMETERS:
            del keyed[name]
    for name, before in LATER_PARAMETERS.items():  # points of before them keep their keys
        if name in keyed and keyed[name] == before:
            del keyed[name]
    if p["scene"] not in scenes.builtin_names():
        keyed["scene_file_sha256"] = hashlib.sha256(open(p["scene"], "rb").read()).hexdigest()
    text = json.dumps(keyed, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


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


def slanted_wall(slant_deg: float):
    """The built-in ``wall`` turned by ``slant_deg`` about the vertical through its centre
    (x = 0.137 m, z = 1.5 m; positive turns its right side towards the cameras), widened to
    fill both views."""
    from scenes.builtin import builtin_spec
    from scenes.spec import scene_from_spec

    spec = builtin_spec("wall")
    stretch = 1.0 / max(math.cos(math.radians(slant_deg)), 0.2)
    wall = spec["objects"][0]
    wall["plane"]["size"] = [4.0 * stretch, 3.0]
    wall["pose"]["rotation_deg"] = [0, slant_deg, 0]
    spec["name"] = f"wall-slant{slant_deg:g}"
    spec["description"] = f"the wall at 1.5 m turned {slant_deg:g} degrees about the vertical"
    return scene_from_spec(spec, source=f"wall_slant_deg {slant_deg:g}")


def _scene(p: dict):
    import scenes

    if p["wall_slant_deg"] is not None:
        return slanted_wall(p["wall_slant_deg"])
    return scenes.load_scene(p["scene"], frames=p["frames"])


def optics_of(p: dict):
    """The :class:`sim.render.lens.Optics` of the checked point ``p`` (None for optics sharp):
    the default lenses with the point's lens parameters put in. ValueError (one line, naming
    the key) for a lens that cannot work."""
    from sim.geometry import Rig
    from sim.render.lens import Optics

    if p["optics"] == "sharp":
        return None
    optics = Optics().adjusted(**{k: p[k] for k in LENS_PARAMETERS})
    try:
        optics.check_for(Rig.default(p["scale"]))
    except ValueError as exc:  # only a focus distance can be wrong for the rig
        raise ValueError(f"focus_m: {exc}") from None
    return optics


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


def gt_arrays(capture, frame: int) -> tuple[np.ndarray, np.ndarray]:
    """(left GT disparity float32, px, NaN = none; mask uint8, 255 = evaluated) of ``frame``."""
    g = capture.gt_left[frame]
    disp = np.where(np.isfinite(g.disparity), g.disparity, np.nan).astype(np.float32)
    return disp, g.mask()


def moving_mask(capture, frame: int, span: int) -> np.ndarray:
    """Mask (255 = scored) of evaluated pixels of ``frame`` whose GT disparity differs by more
    than 0.5 px (or appears / disappears) in any of the ``span`` frames ending at ``frame``:
    where a temporal window of that length sees the scene move."""
    gt, mask = gt_arrays(capture, frame)
    changed = np.zeros(gt.shape, bool)
    for g in range(max(0, frame - span + 1), frame):
        other, _ = gt_arrays(capture, g)
        both = np.isfinite(gt) & np.isfinite(other)
        changed |= (np.isfinite(gt) != np.isfinite(other))
        changed[both] |= np.abs(gt[both] - other[both]) > 0.5
    return np.where((mask == 255) & changed, 255, 0).astype(np.uint8)


def sideways_mask(capture, frame: int = 0) -> np.ndarray:
    """Mask (255 = evaluated) of the pixels on surfaces facing sideways (|n_x| > 0.8)."""
    g = capture.gt_left[frame]
    side = np.abs(g.normals[..., 0]) > 0.8
    return np.where(g.evaluated & side, 255, 0).astype(np.uint8)


def region_scores(result: Mapping) -> dict:
    """The :data:`REGION_KEYS` of one mask's result, plus ``correct`` (fraction within 1 px,
    holes wrong: :func:`experiments.evaluation.metrics.correct_fraction`)."""
    from experiments.evaluation.metrics import correct_fraction

    out = {k: result[k] for k in REGION_KEYS if k in result}
    out["correct"] = correct_fraction(result) if result["n_evaluated"] else float("nan")
    return out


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


def score_maps(capture, maps: Mapping[int, np.ndarray], wt: int = 1,
               depth_bands=None) -> dict:
    """{region: scores} of the disparity maps ``maps`` ({frame: float32 (H, W), NaN = none})
    against ``capture``'s ground truth, pooled over the frames (:func:`region_scores`). The
    ``moving`` region of a dynamic capture: where the GT changes within the ``max(wt, first
    scored frame + 1)`` frames ending at each scored frame (with the default ``score_from``,
    the frames its window sees; with a later one, the same span for every wt, as in
    ``reproduce``). ``depth_bands`` (edges in metres) adds the :func:`depth_band_masks`
    regions."""
    from experiments.evaluation import metrics

    frames = sorted(maps)
    est = np.stack([maps[f] for f in frames])
    gts, masks = zip(*(gt_arrays(capture, f) for f in frames), strict=True)
    gts, masks = np.stack(gts), np.stack(masks)
    calib = capture.rig.calib()
    pooled = metrics.evaluate_frames(est, gts, masks, calib=calib)
    regions = {"nonocc": region_scores(pooled["nonocc"]), "all": region_scores(pooled["all"])}
    if capture.meta["scene"]["dynamic"]:
        span = max(wt, frames[0] + 1)
        moving = np.stack([moving_mask(capture, f, span) for f in frames])
        regions["moving"] = region_scores(
            metrics.evaluate_frames(est, gts, moving, calib=calib)["nonocc"])
    side = np.stack([sideways_mask(capture, f) for f in frames])
    if side.any():
        regions["sideways"] = region_scores(
            metrics.evaluate_frames(est, gts, side, calib=calib)["nonocc"])
    regions.update(_material_regions(capture, frames, est, gts, masks, calib))
    if depth_bands is not None:
        depth = np.stack([capture.gt_left[f].depth for f in frames])
        for name, mask in depth_band_masks(depth, masks, depth_bands).items():
            regions[name] = region_scores(
                metrics.evaluate_frames(est, gts, mask, calib=calib)["nonocc"])
    return regions


def depth_band_masks(depth: np.ndarray, masks: np.ndarray, edges) -> dict:
    """{"depth:<lo>-<hi>": uint8 mask (255 = scored)} of the evaluated pixels (``masks`` ==
    255) whose GT camera-z ``depth`` (metres, inf = none) lies in [lo, hi), for consecutive
    ``edges``."""
    out = {}
    for lo, hi in zip(edges, edges[1:], strict=False):
        inside = (masks == 255) & (depth >= lo) & (depth < hi)
        out[f"depth:{lo:g}-{hi:g}"] = np.where(inside, 255, 0).astype(np.uint8)
    return out


def _material_regions(capture, frames, est, gts, masks, calib) -> dict:
    """{"material:<class>": scores} over the evaluated pixels of each material class, for a
    capture whose evaluated pixels show more than one class (else {})."""
    from experiments.evaluation import metrics
    from sim.dataset.writer import material_map

    classes = (capture.meta.get("materials") or {}).get("classes")
    if not classes:
        return {}
    maps = [material_map(capture, capture.gt_left[f]) for f in frames]
    if any(m is None for m in maps):
        return {}
    ids = np.stack(maps)
    present = sorted(set(np.unique(ids[masks == 255]).tolist()) - {0})
    if len(present) < 2:
        return {}
    out = {}
    for cid in present:
        mask = np.where((masks == 255) & (ids == cid), 255, 0).astype(np.uint8)
        out[f"material:{classes[cid]}"] = region_scores(
            metrics.evaluate_frames(est, gts, mask, calib=calib)["nonocc"])
    return out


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
