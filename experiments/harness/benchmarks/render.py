"""Suite kind ``render``: our lookup renderer against Mitsuba, per (scene, pattern set) point:
the pattern set (``pattern``, e.g. the 3-pattern SNB set), both cameras, clean radiance and
ground truth, warm, render cache off, at the rig of ``scale`` (1: 640 x 480).

The engines, each timed ``repeats`` times, interleaved, after two warm-up calls (min, median
and every run kept):

- ``lookup``: :func:`sim.render.render_clean` with sharp optics (``optics=None``, as
  Mitsuba's pinhole projector and cameras: the same images; scene loaded once, each view
  traced once, ground truth, every pattern a lookup);
- ``lookup_optics``: the same with the default thin-lens optics (not comparable with
  Mitsuba's images: the cost of the lenses);
- ``reload``: the naive pipeline: for every pattern the Mitsuba scene is rebuilt and
  reloaded with that pattern and both views are rendered (``direct`` integrator, same spp),
  plus the ground truth of both views traced once from one more load;
- ``param_update``: ``RenderSettings(method='mitsuba')``: scene loaded once, pattern swapped
  by parameter update, each pattern rendered by Mitsuba (with the same ground truth);
- ``lookup_only``: the per-pattern marginal cost of the lookup (LightTransport.render);
- ``opencv_stereobm``: OpenCV StereoBM at the camera size, 64 disparities, a machine-speed
  reference.

The references are ``reload``, ``param_update`` and ``opencv_stereobm``: ``lookup``'s
``ratio_min_to.reload`` is 1 / its speed-up over the reload pipeline (kept as
``speedup_vs_reload_min`` too). Points set ``scene``, ``pattern`` and ``scale`` only.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from experiments.harness.benchmarks import Results, checked_cases, fmt, timing
from experiments.harness.pointfile import SweepConfigError

DEFAULT_REPEATS = 9
SETTINGS: dict = {}
ENGINES = ("lookup", "lookup_optics", "reload", "param_update", "lookup_only",
           "opencv_stereobm")
REFERENCES = ("reload", "param_update", "opencv_stereobm")
POINT_PARAMETERS = ("scene", "pattern", "scale")
TIMING_DEFINITION = ("ms per render of the whole pattern set (both cameras, clean radiance "
                     "and ground truth; lookup_only: the lookups alone; opencv_stereobm: one "
                     "map): median / min over the repeats, which interleave the engines, after "
                     "two warm-up calls of each; render cache off")


def prepare(config, suite: dict) -> dict:
    """``points``: [(case, {scene, pattern, scale})], checked (a known scene and pattern
    family, a scale > 0)."""
    points, seen = [], set()
    for case, params in checked_cases(
            config, suite, POINT_PARAMETERS,
            "a render suite's points set scene, pattern and scale (the benchmark picks the "
            "optics and renderers itself)"):
        if case in seen:
            raise SweepConfigError(f"{config.source}: the case {case!r} is named twice")
        seen.add(case)
        points.append((case, params))
    return {"points": points}


def references(suite) -> list[str]:
    return list(REFERENCES)


def describe(suite) -> str:
    return (f"{len(suite['points'])} scene x pattern points x {len(ENGINES)} renderers, "
            f"{suite['repeats']} timed runs each")


def _time(fn, store: list) -> None:
    t = time.perf_counter()
    fn()
    store.append(time.perf_counter() - t)


def run_case(scene_name: str, pattern: str, scale: float, repeats: int) -> tuple[dict, dict]:
    """({engine: [seconds]}, facts) of one point: the timings of :data:`ENGINES` and the
    pattern set's size, the resolution and the two render settings."""
    import cv2

    from scenes import load_scene
    from sim.geometry import Rig
    from sim.patterns import pattern_set
    from sim.render import RenderSettings, render_clean, render_reference, trace_view
    from sim.render.mitsuba_scene import MitsubaScene
    from sim.render.views import trace_views

    rig = Rig.default(scale)
    scene = load_scene(scene_name)
    pats = pattern_set(pattern, width=rig.projector.width, height=rig.projector.height)
    settings = RenderSettings(optics=None)  # sharp: the images Mitsuba renders
    optics_settings = RenderSettings()
    mitsuba_settings = RenderSettings(method="mitsuba")

    def lookup():
        render_clean(scene, rig, pats, settings=settings, cache=False)

    def lookup_optics():
        render_clean(scene, rig, pats, settings=optics_settings, cache=False)

    def reload():
        render_reference(scene, rig, pats, spp=settings.spp, reload_per_pattern=True)
        gt_scene = MitsubaScene(scene)  # ground truth of both views from one more load
        trace_views(gt_scene, rig, ("left",), 1)
        trace_views(gt_scene, rig, ("right",), 1)

    def param_update():
        render_clean(scene, rig, pats, settings=mitsuba_settings, cache=False)

    lts = [trace_view(scene, rig, v, spp=settings.spp)[0] for v in ("left", "right")]

    def lookup_only():
        for lt in lts:
            lt.render(pats.images)

    left = np.random.default_rng(0).integers(0, 255, rig.left.shape, dtype=np.uint8)
    right = np.roll(left, -20, axis=1)
    bm = cv2.StereoBM_create(numDisparities=64, blockSize=5)

    def opencv_stereobm():
        bm.compute(left, right)

    cases = {"lookup": lookup, "lookup_optics": lookup_optics, "reload": reload,
             "param_update": param_update, "lookup_only": lookup_only,
             "opencv_stereobm": opencv_stereobm}
    times = {k: [] for k in cases}
    for fn in cases.values():  # warm: JIT kernels and numba compiled, caches filled
        fn()
        fn()
    for _ in range(repeats):
        for k, fn in cases.items():
            _time(fn, times[k])
    facts = {"n_patterns": int(len(pats.images)), "resolution": list(rig.left.size),
             "projector": [rig.projector.width, rig.projector.height],
             "settings": settings.to_dict(), "optics_settings": optics_settings.to_dict()}
    return times, facts


def run(suite, *, cache=True, progress: bool = True, log=print) -> Results:
    """Every point's six entries; the speed-ups of the old benchmark as extras of the
    ``lookup``, ``lookup_optics`` and ``lookup_only`` entries."""
    results, extras = [], {}
    for case, p in suite["points"]:
        times, facts = run_case(p["scene"], p["pattern"], p["scale"], suite["repeats"])
        extras.setdefault("settings", facts.pop("settings"))
        extras.setdefault("optics_settings", facts.pop("optics_settings"))
        refs = {r: times[r] for r in REFERENCES}
        entries = {e: {"case": case, "engine": e, "params": dict(p),
                       "timing": timing(times[e], refs), **facts} for e in ENGINES}
        low = {e: min(v) for e, v in times.items()}
        med = {e: statistics.median(v) for e, v in times.items()}
        entries["lookup"].update(
            speedup_vs_reload_min=low["reload"] / low["lookup"],
            speedup_vs_reload_median=med["reload"] / med["lookup"],
            speedup_vs_param_update_min=low["param_update"] / low["lookup"])
        entries["lookup_optics"]["optics_cost_ratio_min"] = low["lookup_optics"] / low["lookup"]
        entries["lookup_only"]["lookup_per_pattern_per_view_s"] = (
            low["lookup_only"] / (2 * facts["n_patterns"]))
        results += entries.values()
        if progress:
            lk = entries["lookup"]
            log(f"[bench] {case} (T={facts['n_patterns']}): lookup {1e3 * low['lookup']:.1f} ms "
                f"(median {1e3 * med['lookup']:.1f}), reload {1e3 * low['reload']:.1f} ms, "
                f"param update {1e3 * low['param_update']:.1f} ms, speed-up vs reload "
                f"{lk['speedup_vs_reload_min']:.1f}x (median "
                f"{lk['speedup_vs_reload_median']:.1f}x); StereoBM "
                f"{1e3 * low['opencv_stereobm']:.1f} ms")
    return Results(results, extras)


def summary(record) -> list[str]:
    """One row per point: the lookup's time and its speed-ups, the reference times."""
    lines = ["| case | T | lookup ms (min) | lookup ms (median) | reload ms | param update ms | "
             "x reload (min) | x reload (median) | x param update | optics cost | "
             "StereoBM ms |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    by = {}
    for r in record["results"]:
        by.setdefault(r["case"], {})[r["engine"]] = r
    for case, e in by.items():
        lk = e.get("lookup", {})

        def ms(name, key="ms_min", e=e):
            return fmt(e.get(name, {}).get("timing", {}).get(key), ".1f")

        optics = e.get("lookup_optics", {}).get("optics_cost_ratio_min")
        lines.append(f"| {case} | {lk.get('n_patterns', '-')} | {ms('lookup')} | "
                     f"{ms('lookup', 'ms_median')} | {ms('reload')} | {ms('param_update')} | "
                     f"{fmt(lk.get('speedup_vs_reload_min'), '.1f')} | "
                     f"{fmt(lk.get('speedup_vs_reload_median'), '.1f')} | "
                     f"{fmt(lk.get('speedup_vs_param_update_min'), '.1f')} | "
                     f"{fmt(optics, '.1f')} | {ms('opencv_stereobm')} |")
    return lines
