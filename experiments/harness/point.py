"""One point rendered, matched and scored: the unit of ``bench`` and ``sweep``.

A *point* is a plain dict of the parameters of :mod:`experiments.harness.parameters` (scene,
pattern set, rig, optics, sensor, engine); :func:`run_point` checks it, renders it (through
the render cache), matches it and scores it against the exact ground truth over the regions
of :mod:`experiments.evaluation.regions`. A ``dataset`` point matches a dataset folder's
frames instead of a render. Static scenes are matched on frames ``start`` .. ``start + wt -
1`` (a render's first ``wt``); dynamic scenes on every frame from ``score_from`` on, each over
its trailing ``wt`` frames, and the scores are pooled over those frames.
"""

from __future__ import annotations

import collections
import json
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from experiments.evaluation.regions import score_dataset_maps, score_maps
from experiments.harness.parameters import (
    RENDER_PARAMETERS,
    check_point,
    optics_of,
    point_key,
    rig_of,
    sensor_of,
)

__all__ = ["run_point", "render_point", "match_point", "patterns_for_rig", "to_float",
           "WARM_UP_ROWS"]


#: rows of a warm-up call (taller than any window): the first call of a kernel compiles it
#: (numba) or loads its cache, so timings start with a call on the top rows of the images
WARM_UP_ROWS = 48


# --------------------------------------------------------------------------------------------
# Rendering
# --------------------------------------------------------------------------------------------

def patterns_for_rig(family: str, rig, *, stripe_px: int | None = None,
                     band_px: int | None = None, seed: int = 0, options: dict | None = None):
    """The PatternSet of the registered ``family`` for ``rig``'s projector (None for "none",
    the projector off). Default stripes 4 px and single-shot bands 2 px at a 1024 px wide
    projector, scaled with its width; ``options``: the family's own parameters (a ``seed``
    there is the pattern's own, in place of ``seed``)."""
    from sim.patterns import get_family, pattern_set
    from sim.patterns.files import is_pattern_file, pattern_file_set

    p = rig.projector
    if is_pattern_file(family):  # options: {resample: true} resamples another size
        return pattern_file_set(family, width=p.width, height=p.height,
                                resample=bool((options or {}).get("resample", False)))
    stripe = stripe_px or max(1, round(4 * p.width / 1024))
    extra = {}
    if "band_px" in get_family(family).parameter_names:
        extra["band_px"] = band_px or max(1, round(2 * p.width / 1024))
    extra.update(options or {})
    seed = extra.pop("seed", seed)  # the options' seed is the pattern's own (a device's dots)
    return pattern_set(family, width=p.width, height=p.height, stripe_px=stripe, seed=seed,
                       **extra)


def _scene(p: dict):
    import scenes

    if p["wall_slant_deg"] is not None or p["wall_distance_m"] is not None:
        return scenes.slanted_wall(p["wall_slant_deg"] or 0.0, p["wall_distance_m"])
    return scenes.load_scene(p["scene"], frames=p["frames"])


def render_key(p: dict) -> str:
    """A text naming the capture of the checked point ``p``: points with equal keys render
    the same frames. Without ``frames`` a static scene renders ``wt`` frames, so ``wt`` is part
    of the key then (frame f's noise depends on the seed and f alone: the first frames of a
    longer capture are a shorter one's, :func:`shared_render_key`)."""
    from experiments.harness.decode import is_decoder

    sub = {k: p[k] for k in RENDER_PARAMETERS}
    if sub["frames"] is None:
        sub["frames"] = "every pattern" if is_decoder(p["engine"]) else {"wt": p["wt"]}
    return json.dumps(sub, sort_keys=True)


def shared_render_key(p: dict) -> str:
    """A text naming the captures the checked point ``p`` can match: points with equal keys
    render the same scene, patterns, rig and sensor and differ at most in how many frames a
    static scene renders (``wt``); the capture of the largest ``wt`` serves them all, bit for
    bit (each frame's noise is its own)."""
    return render_key(dict(p, wt=0))


def render_point(p: dict, *, cache=True):
    """(scene, rig, Capture) of the checked point ``p`` (:func:`check_point`)."""
    from sim.render import RenderSettings, render_capture

    rig = rig_of(p)[0]
    scene = _scene(p)
    images = patterns_for_rig(p["pattern"], rig, stripe_px=p["stripe_px"],
                              band_px=p["band_px"], seed=p["seed"],
                              options=p["pattern_options"])
    sensor = sensor_of(p)
    from experiments.harness.decode import is_decoder

    every = scene.is_dynamic or is_decoder(p["engine"])  # a decoder takes the whole set
    n_frames = p["frames"] or (None if every else p["wt"])
    transport = p["transport"] or ("direct" if scene.is_matte else "path")
    optics = optics_of(p)
    blur = p["blur"] or (p["projector_psf"] or 0.0 if optics is None else 0.0)
    if transport == "path":
        settings = RenderSettings(spp=p["spp"], projector_blur=blur, transport="path",
                                  max_depth=p["max_depth"], path_spp=p["path_spp"],
                                  caustic_paths=p["caustic_paths"],
                                  path_seed=p["seed"] % 2**32, optics=optics)
    else:
        settings = RenderSettings(spp=p["spp"], projector_blur=blur, optics=optics)
    capture = render_capture(scene, rig, images, n_frames=n_frames, sensor=sensor,
                             seed=p["seed"], settings=settings, cache=cache)
    return scene, rig, capture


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


def _frames_of(source) -> tuple[np.ndarray, np.ndarray, dict, int | None, bool]:
    """(left, right float32 (F, H, W) in [0, 1], calib dict, ndisp, dynamic) of what a point
    matches: a :class:`sim.capture.Capture` or a loaded :class:`sim.dataset.Dataset`."""
    if hasattr(source, "rig"):  # a Capture
        return (to_float(source.left), to_float(source.right), source.rig.calib(),
                source.rig.ndisp, bool(source.meta["scene"]["dynamic"]))
    return source.left, source.right, source.calib, source.ndisp, dataset_is_dynamic(source)


def dataset_is_dynamic(ds) -> bool:
    """Whether a loaded dataset holds ground truth per frame (a scene that moves)."""
    return ds.gt_disparity_frames is not None


def _match_frames(p: dict, left: np.ndarray, right: np.ndarray, calib: dict, max_disp: int,
                  frames: list[int], dynamic: bool) -> dict[int, np.ndarray]:
    """{frame: disparity} for ``frames``: a static scene's frame f over frames f..f+wt-1, a
    dynamic scene's over its trailing wt frames (frames 0..wt-1 for the first ones)."""
    call, engine = engine_call(p, calib)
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
        s = max(0, f - wt + 1) if dynamic else f
        out[f] = call(left[s:s + wt], right[s:s + wt], max_disp)
    return out


def scored_frames(p: dict, source) -> list[int]:
    """The frames of ``source`` (a Capture or a Dataset) the checked point ``p`` scores: a
    static scene's ``start`` (0 for a render), else ``score_from`` (default wt - 1) to the
    last."""
    _, _, _, _, dynamic = _frames_of(source)
    n_frames = source.n_frames
    if not dynamic:
        if p["start"] + p["wt"] > n_frames:
            raise ValueError(f"start: frames {p['start']}..{p['start'] + p['wt'] - 1} of a "
                             f"{p['wt']}-frame window, but {p['dataset'] or 'the capture'} has "
                             f"{n_frames} frames; pass a smaller start or wt")
        return [p["start"]]
    first = p["wt"] - 1 if p["score_from"] is None else p["score_from"]
    if first >= n_frames:
        raise ValueError(f"score_from: frame {first} but the capture has {n_frames} "
                         "frames; pass a smaller score_from or more frames")
    return list(range(first, n_frames))


def match_point(p: dict, source, *, rows: int | None = None) -> dict[int, np.ndarray]:
    """{frame: float32 (H, W) disparity, NaN = none} of the checked point ``p`` on ``source``
    (its Capture, or the loaded Dataset of a dataset point), for its :func:`scored_frames`;
    ``rows``: match only the top rows (a warm-up call, which compiles the kernels)."""
    from experiments.harness.decode import is_decoder

    if is_decoder(p["engine"]):
        if rows is not None:  # a warm-up: the whole set on a crop is not a set; decode it all
            return {}
        return decode_point(p, source)[0]
    left, right, calib, ndisp, dynamic = _frames_of(source)
    if rows is not None:
        left, right = (np.ascontiguousarray(a[:, :rows]) for a in (left, right))
    max_disp = p["max_disp"] or ndisp
    if max_disp is None:
        raise ValueError(f"max_disp: {p['dataset']}'s calib.txt has no ndisp; pass max_disp")
    if max_disp >= left.shape[2]:
        raise ValueError(f"max_disp: {max_disp} is not less than the image width "
                         f"{left.shape[2]}; pass max_disp <= {left.shape[2] - 1}")
    return _match_frames(p, left, right, calib, max_disp, scored_frames(p, source), dynamic)


def decode_point(p: dict, source) -> tuple[dict[int, np.ndarray], dict]:
    """({0: disparity} of the decoder point ``p`` on ``source``, {"all", "nonocc": the left
    view's correspondence scores against the exact projector columns})."""
    from experiments.evaluation.correspondence import correspondence_regions
    from experiments.harness.decode import decode_layout, decode_source, decoder_disparity

    if p["start"]:
        raise ValueError(f"start: a decoder reads frames 0..T-1 of the set; leave start out "
                         f"for {p['engine']}")
    found = decode_source(source, max_disp=p["max_disp"], **p["engine_options"])
    _, layout = decode_layout(source.meta)
    stripe_px = None if "phase" in layout else layout["columns"]["stripe_px"]
    if hasattr(source, "rig"):  # a Capture
        gt, mask = source.gt_left[0].proj_col, source.gt_left[0].mask()
    else:
        gt, mask = source.proj_col, source.mask
    scores = {} if gt is None else correspondence_regions(found.column[0], gt, mask=mask,
                                                          stripe_px=stripe_px)
    return {0: decoder_disparity(p["engine"], found)}, scores


def warm_up_rows(p: dict, height: int) -> int:
    """Rows of a warm-up call: :data:`WARM_UP_ROWS`, or more for a taller window."""
    return min(height, max(WARM_UP_ROWS, p["window"][1] + 8))


#: the datasets this process loaded last, {(folder, its files' sizes and times): Dataset}, so
#: that a sweep of settings on one folder reads it once (at most this many are kept)
_LOADED: collections.OrderedDict = collections.OrderedDict()
LOADED_DATASETS = 2


def _files_stamp(folder: Path) -> tuple:
    """(relative path, size, mtime_ns) of every file below ``folder``, sorted."""
    return tuple(sorted((str(f.relative_to(folder)), st.st_size, st.st_mtime_ns)
                        for f in folder.rglob("*") if f.is_file() and (st := f.stat())))


def load_point_dataset(p: dict):
    """The Dataset of the checked dataset point ``p``, every frame with its ground truth (a
    dynamic dataset is matched up to its last frame); its arrays are read-only. A folder this
    process loaded before is read again (and checked again) when any of its files changed."""
    from sim.dataset import load_dataset

    folder = Path(p["dataset"]).resolve()
    key = (str(folder), _files_stamp(folder))
    ds = _LOADED.pop(key, None)
    if ds is None:
        ds = load_dataset(p["dataset"], require_gt=True)
        for value in vars(ds).values():
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
    _LOADED[key] = ds
    while len(_LOADED) > LOADED_DATASETS:
        _LOADED.popitem(last=False)
    return ds


def run_point(params: Mapping, *, cache=True, warm_up: bool = False,
              maps: dict | None = None) -> dict:
    """Render (or, for a ``dataset`` point, load), match and score one point. Returns a
    JSON-able row: ``{"key", "params" (filled in), "metrics": {region: scores}, "frames"
    (scored), "timing": {"render_s", "match_s"}, "status": "ok"}``; rates are fractions,
    errors px, depth m. ``warm_up``: match the top rows first, so that ``match_s`` leaves out
    numba's compile; ``maps``: a dict that receives {frame: disparity} of the scored frames.
    Raises ValueError for a point that cannot work."""
    p = check_point(params)
    t0 = time.perf_counter()
    if p["dataset"] is not None:
        source = load_point_dataset(p)
    else:
        _, _, source = render_point(p, cache=cache)
    t1 = time.perf_counter()
    from experiments.harness.decode import is_decoder

    if warm_up:
        match_point(p, source, rows=warm_up_rows(p, source.left.shape[1]))
        t1 = time.perf_counter()
    correspondence = None
    if is_decoder(p["engine"]):
        found, correspondence = decode_point(p, source)
    else:
        found = match_point(p, source)
    t2 = time.perf_counter()
    if p["dataset"] is not None:
        scores = score_dataset_maps(source, found, p["wt"], p["depth_bands"])
    else:
        scores = score_maps(source, found, p["wt"], p["depth_bands"])
    if maps is not None:
        maps.update(found)
    row = {"key": point_key(p), "params": p, "metrics": scores,
           "frames": sorted(found), "timing": {"render_s": t1 - t0, "match_s": t2 - t1},
           "status": "ok"}
    if correspondence is not None:
        row["correspondence"] = correspondence
    return row
