"""The parameters of a point (one configuration of scene, patterns, rig, optics, sensor and
engine): their table (PARAMETERS), check_point, which validates a point and fills in its
defaults without any work, and point_key, its stable id."""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from experiments.harness.point_datasets import check_dataset, dataset_fingerprint, default_cost
from experiments.harness.point_devices import (
    fill_device_defaults,
    optics_of,
    rig_of,
    sensor_of,
)

__all__ = ["Parameter", "PARAMETERS", "check_point", "point_key", "rig_of", "sensor_of",
           "optics_of"]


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
    maximum: float | None = None  # beyond it a value is a typo or hours of work: refused


SPACETIME_DEFAULT_WT = 3


PARAMETERS: dict[str, Parameter] = {p.name: p for p in (
    Parameter("scene", "str", "wall", "built-in scene name or YAML scene file"),
    Parameter("pattern", "str", None, "pattern family: one of activestereo patterns' "
              "families (snb, gray, random, ...: its --help lists them), single-shot (the "
              "SNB in one image) or none (projector off); default snb, or a preset rig's "
              "pattern (with its pattern_options)"),
    Parameter("stripe_px", "int", None, "stripe width in projector px (default 4 at scale 1, "
              "scaled with the projector)", minimum=1),
    Parameter("band_px", "int", None, "single-shot band height in projector px (default 2 at "
              "scale 1, scaled)", minimum=1),
    Parameter("pattern_options", "dict", None, "the family's own parameters, e.g. {steps: 3} "
              "for phase-shift (activestereo patterns FAMILY --help lists them)"),
    Parameter("wt", "int", None, "frames per space-time window (default 3; 1 for spatial "
              "engines, which match one frame)", minimum=1, maximum=1000),
    Parameter("window", "ints", None, "spatial window (x, y) in px (default 5x3 for space-time "
              "engines, 5x5 for spatial ones)", minimum=1, length=2),
    Parameter("cost", "str", None, "matching cost (activestereo match --help lists them; "
              "default sad, census for engine depth-camera, whose chain fixes it)"),
    Parameter("engine", "str", None, "registered engine name, or module:function (default "
              "spacetime, or a preset rig's engine)"),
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
    Parameter("rig", "str", None, "a sensor preset (preset:NAME or preset:FILE.yaml: its "
              "rig, lenses and sensor; activestereo presets lists them) or a rig file "
              "(RIG.yaml, docs/rig.md) instead of the default rig of scale, baseline, "
              "projector_offset and projector_roll_deg"),
    Parameter("scale", "float", 1.0, "rig resolution factor (1 = 640x480 cameras)",
              minimum=0, maximum=8),
    Parameter("baseline", "float", 0.10, "baseline, metres", minimum=0, maximum=100),
    Parameter("projector_offset", "floats", (0.0, 0.0, 0.0), "projector offset from the "
              "baseline midpoint (dx, dy, dz), metres; dy < 0 is above", length=3,
              minimum=-100, maximum=100),
    Parameter("projector_roll_deg", "float", 0.0, "projector turned about its axis, degrees",
              minimum=-360, maximum=360),
    Parameter("wall_slant_deg", "float", None, "scene 'wall' only: turn the wall about the "
              "vertical axis by this angle, degrees (0 = fronto-parallel)"),
    Parameter("wall_distance_m", "float", None, "scene 'wall' only: the wall's depth, metres "
              "(default 1.5), widened to fill a wide view", minimum=0),
    Parameter("spp", "int", 4, "samples per pixel (a perfect square)", minimum=1,
              maximum=1024),
    Parameter("blur", "float", 0.0, "projector defocus, Gaussian sigma in projector px",
              minimum=0),
    Parameter("optics", "str", None, "thin-lens (the rig's lenses: defocus and PSF, "
              "docs/render-model.md 'Optics'; the default) or sharp (ideal pinholes; the "
              "default of a preset rig without lenses)"),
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
              "light only)", minimum=2, maximum=64),
    Parameter("path_spp", "int", 64, "transport path: Monte Carlo paths per pixel", minimum=1,
              maximum=1 << 16),
    Parameter("caustic_paths", "int", 64, "transport path: light paths per projector pixel "
              "of the caustic term (light through glass or off a mirror; 0 = none)",
              minimum=0, maximum=1 << 16),
    Parameter("frames", "int", None, "frames rendered (default: wt for a static scene, the "
              "scene's frames for a moving one)", minimum=1, maximum=10000),
    Parameter("score_from", "int", None, "moving scenes: first scored frame (default wt - 1, "
              "the first with a full window)", minimum=0),
    Parameter("seed", "int", 0, "seed of the sensor noise and of random patterns", minimum=0),
    Parameter("dataset", "str", None, "a dataset folder to match instead of rendering a scene "
              "(activestereo render's, MiddEval3, Middlebury 2014): its frames, calib.txt and "
              "ground truth; the render parameters do not apply"),
    Parameter("start", "int", 0, "dataset points: the first frame matched of a static dataset "
              "(frames start..start+wt-1)", minimum=0),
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
LATER_PARAMETERS = {"depth_bands": None, "optics": "sharp", "dataset": None, "start": 0,
                    "caustic_paths": 64,  # rows of before render format 7 had none: same key
                    "pattern_options": None, "rig": None, "wall_distance_m": None,
                    **{name: None for name in LENS_PARAMETERS}}
#: the parameters that decide a point's capture (the rest decide its matching): none of them
#: applies to a dataset point
RENDER_PARAMETERS = ("scene", "pattern", "stripe_px", "band_px", "pattern_options", "noise",
                     "ambient", "exposure", "rig", "scale", "baseline", "projector_offset",
                     "projector_roll_deg", "wall_slant_deg", "wall_distance_m", "spp", "blur",
                     "optics", *LENS_PARAMETERS, "transport",
                     "max_depth", "path_spp", "caustic_paths", "frames", "seed")
#: deprecated parameter -> what to write instead (still read, with a note, until 0.3.0)
DEPRECATED_PARAMETERS = {"blur": "projector_psf (with optics: sharp, a pinhole projector's "
                                 "PSF; with thin-lens optics blur adds a second blur)"}


def _fail(key: str, expected: str, value) -> ValueError:
    text = repr(value) if not isinstance(value, str) else f"'{value}'"
    return ValueError(f"{key}: expected {expected}, got {text[:80]}")


def _value(p: Parameter, value):
    """``value`` checked against ``p`` (ValueError naming the key), as a JSON-able value."""
    if value is None:
        return None
    kind, key = p.kind, p.name
    low = "" if p.minimum is None else f" >= {p.minimum:g}"
    low += "" if p.maximum is None else f" and <= {p.maximum:g}"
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
        return _number(key, value, integer=kind == "int", minimum=p.minimum, what=low,
                       maximum=p.maximum)
    if kind in ("floats", "ints"):
        if isinstance(value, str) or not hasattr(value, "__len__"):
            raise _fail(key, f"a list of {p.length or 'some'} numbers", value)
        if p.length is not None and len(value) != p.length:
            raise _fail(key, f"a list of {p.length} numbers", value)
        return [_number(key, v, integer=kind == "ints", minimum=p.minimum, what=low,
                        maximum=p.maximum) for v in value]
    raise AssertionError(kind)


def _number(key, value, *, integer: bool, minimum, what: str, maximum=None):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise _fail(key, ("an integer" if integer else "a number") + what, value)
    if integer and float(value) != int(value):
        raise _fail(key, "an integer" + what, value)
    v = int(value) if integer else float(value)
    if not math.isfinite(v) or (minimum is not None and v < minimum) or (
            maximum is not None and v > maximum):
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
    fill_device_defaults(p, params)

    if p["dataset"] is not None:
        check_dataset(p, params, RENDER_PARAMETERS)
    else:
        _check_render(p)
    _check_matching(p)
    _check_decoder(p)
    for axis, size in zip("xy", p["window"], strict=True):
        if size % 2 == 0:
            raise ValueError(f"window: the {axis} size {size} is even; pass odd sizes (a window "
                             "has a centre pixel), e.g. [5, 3]")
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


def _check_render(p: dict) -> None:
    """The checks of a rendered point's render parameters (ValueError naming the key)."""
    from sim.patterns import FAMILIES

    _check_scene(p["scene"])
    from sim.patterns.files import is_pattern_file, pattern_file_path, pattern_files

    if is_pattern_file(p["pattern"]):
        try:  # it exists (its bytes are read by point_key and the render)
            pattern_files(pattern_file_path(p["pattern"]))
        except (ValueError, OSError) as exc:
            raise ValueError(f"pattern: {exc}") from None
        extra = set(p["pattern_options"] or {}) - {"resample"}
        if extra or not isinstance((p["pattern_options"] or {}).get("resample", False), bool):
            raise ValueError("pattern_options: a pattern file has one option, resample: true "
                             "(images of another size than the projector's resampled); leave "
                             "the others out")
    elif p["pattern"] not in FAMILIES:
        raise ValueError(f"pattern: unknown family '{p['pattern']}'; pass one of "
                         f"{', '.join(FAMILIES)} or file:PATH (a PNG, a folder of PNGs, a "
                         ".npy stack)")
    else:
        _check_pattern_options(p)
    if p["optics"] not in ("thin-lens", "sharp"):
        raise ValueError(f"optics: expected thin-lens or sharp, got '{p['optics']}'")
    lens_set = [k for k in LENS_PARAMETERS if p[k] is not None and k != "projector_psf"]
    if p["optics"] == "sharp" and lens_set:
        raise ValueError(f"{lens_set[0]}: applies to optics thin-lens; leave it out with "
                         "optics sharp (ideal pinholes)")
    if p["blur"] and p["projector_psf"] is not None:
        raise ValueError("blur and projector_psf both blur the projector; pass projector_psf "
                         "alone")
    if p["optics"] == "thin-lens":
        optics_of(p)  # a bad lens (f-number 0, focus inside the focal length) fails here
    if p["transport"] not in (None, "direct", "path"):
        raise ValueError(f"transport: expected direct or path, got '{p['transport']}'")
    if p["spp"] != math.isqrt(p["spp"]) ** 2:
        raise ValueError(f"spp: expected a perfect square (1, 4, 9, ...), got {p['spp']}")
    for key in ("wall_slant_deg", "wall_distance_m"):
        if p[key] is not None and p["scene"] != "wall":
            raise ValueError(f"{key}: only for scene 'wall', got scene '{p['scene']}'")
    if p["wall_slant_deg"] is not None and not -80 <= p["wall_slant_deg"] <= 80:
        raise ValueError(f"wall_slant_deg: expected an angle in -80..80 degrees, got "
                         f"{p['wall_slant_deg']:g}")
    if p["wall_distance_m"] is not None and not 0.05 <= p["wall_distance_m"] <= 100:
        raise ValueError(f"wall_distance_m: expected a depth in 0.05..100 metres, got "
                         f"{p['wall_distance_m']:g}")
    width = rig_of(p)[0].left.width
    if p["max_disp"] is not None and p["max_disp"] >= width:
        where = f"of rig {p['rig']}" if p["rig"] else f"at scale {p['scale']:g}"
        raise ValueError(f"max_disp: {p['max_disp']} is not less than the image width {width} "
                         f"{where}; pass max_disp <= {width - 1}")
    if p["start"]:
        raise ValueError("start: applies to dataset points (a render's frames start at 0); "
                         "leave it out or pass a dataset")


def _check_decoder(p: dict) -> None:
    """A decoder engine decodes a whole pattern set of a static scene, from frame 0."""
    from experiments.harness.decode import is_decoder

    if not is_decoder(p["engine"]):
        return
    if p["dataset"] is None:
        import scenes

        if p["wall_slant_deg"] is None and scenes.load_scene(p["scene"]).is_dynamic:
            raise ValueError(f"engine: {p['engine']} decodes a pattern set of many frames, "
                             f"which a moving scene ({p['scene']}) blurs across its motion; "
                             "pass a static scene")
        from sim.patterns.decodable import DECODABLE_FAMILIES

        if p["pattern"] not in DECODABLE_FAMILIES:
            raise ValueError(f"pattern: {p['engine']} decodes {', '.join(DECODABLE_FAMILIES)}, "
                             f"not {p['pattern']}; pass one of them or a stereo engine")


def _check_pattern_options(p: dict) -> None:
    """pattern_options: the family's own parameters, checked as the family checks them."""
    from sim.patterns.families import family_arguments, get_family

    options = dict(p["pattern_options"] or {})
    family = get_family(p["pattern"])
    for key in ("stripe_px", "band_px"):
        if key in options:
            raise ValueError(f"pattern_options: {key} is a parameter of the point; write "
                             f"{key}: ... beside pattern")
    if "seed" in options:  # the pattern's own seed (a device's fixed dots), apart from the noise
        seed = options.pop("seed")
        if "seed" not in family.parameter_names:
            raise ValueError(f"pattern_options: {family.name} has no random bits, so no seed; "
                             "leave seed out")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"pattern_options: seed must be an integer >= 0, got {seed!r}")
    try:
        family_arguments(family, 0, options)
    except ValueError as exc:
        raise ValueError(f"pattern_options: {exc}") from None
    p["pattern_options"] = dict(p["pattern_options"] or {}) or None


#: the point defaults of engines that fix their cost and window (the depth camera's chain)
ENGINE_POINT_DEFAULTS = {"depth-camera": {"cost": "census", "window": [7, 7]}}
#: the built-in engines whose cost is not ours to choose (OpenCV's is fixed, the depth camera's
#: chain is census)
FIXED_COST_ENGINES = ("opencv-bm", "opencv-sgbm", "depth-camera")


def _check_matching(p: dict) -> None:
    """The checks of a point's matching parameters (ValueError naming the key)."""
    from stereo import COSTS, ENGINES

    own = ENGINE_POINT_DEFAULTS.get(p["engine"], {})
    if p["cost"] is None:
        free = p["engine"] in ENGINES and p["engine"] not in FIXED_COST_ENGINES
        p["cost"] = own.get("cost", default_cost(p.get("dataset")) if free else "sad")
    elif "cost" in own and p["cost"] != own["cost"]:
        raise ValueError(f"cost: engine {p['engine']}'s chain fixes cost {own['cost']}; leave "
                         "cost out, or use engine sgm")
    if p["window"] is None and "window" in own:
        p["window"] = list(own["window"])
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


def point_key(params: Mapping) -> str:
    """A stable 16-hex-digit id of the point: sha256 of its filled-in parameters (with
    thin-lens optics the lenses themselves, defaults resolved, so a lens default that changes
    is a new point), for a scene file of the file's name and bytes (an edited scene file is
    a new point; the same file elsewhere, on another machine, is the same point) and for a
    dataset of its content (:func:`dataset_fingerprint`); an external
    engine's code and the renderer's version are not part of the key."""
    import scenes

    p = check_point(params)
    keyed = dict(p)
    if keyed["optics"] == "thin-lens":  # keyed by the lenses themselves, defaults resolved
        keyed["lenses"] = optics_of(p).to_dict()
        for name in LENS_PARAMETERS:
            del keyed[name]
    elif keyed["optics"] == "sharp" and keyed["projector_psf"] is not None:
        keyed["blur"], keyed["projector_psf"] = keyed["projector_psf"], None  # blur's key
    for name, before in LATER_PARAMETERS.items():  # points of before them keep their keys
        if name in keyed and keyed[name] == before:
            del keyed[name]
    if p["dataset"] is not None:
        keyed["dataset_sha256"] = dataset_fingerprint(p["dataset"])
    elif p["scene"] not in scenes.builtin_names():  # by the file's name and bytes, not where
        keyed["scene"] = os.path.basename(p["scene"])  # it is: the same on every machine
        keyed["scene_file_sha256"] = hashlib.sha256(open(p["scene"], "rb").read()).hexdigest()
    from sim.patterns.files import is_pattern_file, pattern_file_sha256

    if p["dataset"] is None and p["rig"] is not None:  # likewise a preset or rig file
        from sim.presets import is_preset, preset_path

        path = preset_path(p["rig"]) if is_preset(p["rig"]) else Path(p["rig"])
        keyed["rig"] = ("preset:" if is_preset(p["rig"]) else "") + path.name
        keyed["rig_file_sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    if p["dataset"] is None and is_pattern_file(p["pattern"]):  # likewise a pattern file
        path = p["pattern"][len("file:"):]
        keyed["pattern"] = "file:" + os.path.basename(os.path.normpath(path))
        keyed["pattern_file_sha256"] = pattern_file_sha256(path)
    text = json.dumps(keyed, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]
