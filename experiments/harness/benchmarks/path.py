"""Suite kind ``path``: path transport on one scene (default ``corner``), both cameras, at the
samples per pixel that leave the Monte Carlo noise under a target (1 DN rms), against
Mitsuba's ``path`` integrator; one point per pattern set (``pattern``), with ``scene``,
``scale`` and ``max_depth`` the same for every point.

1. Noise (unless ``settings.spp`` is given): two renders of the first pattern set (SNB when
   it is one of them) with different path seeds at a pilot spp give the rms noise of one
   render, (a - b) / sqrt(2) in DN at the default exposure, over both views and every
   pattern; the spp for ``settings.target_dn`` follows from noise ~ 1 / sqrt(spp), rounded up
   to a multiple of 16, and is checked the same way (doubled until it holds).
2. Speed, in one run, each engine timed ``repeats`` times, interleaved, after a warm-up
   (``settings.warm_up``; min, median and every run kept), ground truth included in both:

   - ``path``: ``RenderSettings(transport='path')``: the exact direct lookup plus the
     path-traced term, traced once per view for all the patterns;
   - ``mitsuba_path``: ``RenderSettings(transport='path', method='mitsuba')``: Mitsuba's
     ``path`` integrator for every pattern and camera, pattern swapped by parameter update,
     the same spp and max_depth (the reference).

   The targets (``settings.targets``): the 3-pattern SNB set at least 3x faster, the
   6-pattern Gray set at least 5x. Mitsuba's own noise at that spp is measured too (it is
   larger: its direct light is sampled, ours exact), so each ``path`` entry also gives the
   speed-up at equal noise. ``settings.timing_spp`` times at another spp than the target's
   (a quicker run; the record says which).

At full size (640 x 480, about 1000 paths per pixel for 1 DN) this takes about an hour on a
2-core machine; ``scale: 0.25``, ``timing_spp: 256``, ``repeats: 2`` a few minutes.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import replace

import numpy as np

from experiments.harness.benchmarks import (
    Results,
    Setting,
    boolean,
    checked_cases,
    fmt,
    integer,
    number,
    numbers_by_name,
    timing,
)
from experiments.harness.pointfile import SweepConfigError

DEFAULT_REPEATS = 3
ENGINES = ("path", "mitsuba_path")
REFERENCES = ("mitsuba_path",)
POINT_PARAMETERS = ("scene", "pattern", "scale", "max_depth")
SHARED = ("scene", "scale", "max_depth")
SETTINGS = {
    "target_dn": Setting(1.0, number(0.0), "the noise target, DN rms"),
    "spp": Setting(None, integer(1, optional=True), "paths per pixel (null: found for "
                   "target_dn)"),
    "timing_spp": Setting(None, integer(1, optional=True), "time at this spp instead of the "
                          "target's (null: the target's)"),
    "pilot_spp": Setting(16, integer(1), "the spp of the first noise measurement"),
    "warm_up": Setting(True, boolean, "an untimed render of each engine before timing"),
    "targets": Setting({"snb": 3.0, "gray": 5.0}, numbers_by_name,
                       "the least speed-up over Mitsuba's path per pattern set"),
}
TIMING_DEFINITION = ("ms per render of the whole pattern set (both cameras, clean radiance "
                     "and ground truth, transport path, at timed_path_spp): median / min over "
                     "the repeats, which interleave the engines; render cache off")


def prepare(config, suite: dict) -> dict:
    """``points``: [(case, {scene, pattern, scale, max_depth})], checked, one per pattern
    set, the shared parameters equal."""
    points, seen = [], set()
    for case, params in checked_cases(
            config, suite, POINT_PARAMETERS,
            "a path suite's points set scene, pattern, scale and max_depth",
            defaults={"scene": "corner"}):
        if points and any(params[k] != points[0][1][k] for k in SHARED):
            raise SweepConfigError(f"{config.source}: case {case!r}: scene, scale and max_depth "
                                   "are the same for every point of a path suite (the spp "
                                   "search is shared); put them in fixed")
        if params["pattern"] in seen:
            raise SweepConfigError(f"{config.source}: case {case!r}: the pattern set "
                                   f"{params['pattern']!r} is named twice")
        seen.add(params["pattern"])
        points.append((case, params))
    return {"points": points}


def references(suite) -> list[str]:
    return list(REFERENCES)


def describe(suite) -> str:
    p = suite["points"][0][1]
    spp = suite["settings"]["spp"]
    return (f"{len(suite['points'])} pattern sets on {p['scene']} at scale {p['scale']:g}, "
            f"path vs Mitsuba's path, {suite['repeats']} timed runs each, "
            + (f"{spp} spp" if spp else f"spp for {suite['settings']['target_dn']:g} DN"))


def noise_dn(scene, rig, pats, settings, seeds=(101, 102)) -> float:
    """rms Monte Carlo noise of one render in DN (default exposure): (a - b) / sqrt(2) of two
    renders that differ only in their path seed, over both views and every pattern."""
    from sim.render import render_clean
    from sim.sensor import SensorModel

    exposure = SensorModel().exposure
    runs = [render_clean(scene, rig, pats, settings=replace(settings, path_seed=s))
            for s in seeds]
    d = np.concatenate([(runs[0].left - runs[1].left).ravel(),
                        (runs[0].right - runs[1].right).ravel()]).astype(np.float64)
    return float(exposure * np.sqrt(np.mean(d ** 2) / 2))


def find_spp(scene, rig, pats, target: float, max_depth: int, pilot: int = 16) -> tuple:
    """(spp, noise DN at it, [(spp, noise)] tried): the smallest multiple of 16 predicted by
    1 / sqrt(spp) scaling from ``pilot`` to leave the noise under ``target`` DN, doubled until
    the measurement agrees."""
    from sim.render import RenderSettings

    tried = []
    base = noise_dn(scene, rig, pats, RenderSettings(transport="path", path_spp=pilot,
                                                     max_depth=max_depth, optics=None))
    tried.append((pilot, base))
    spp = max(16, 16 * math.ceil(pilot * (base / target) ** 2 / 16))
    while True:
        got = noise_dn(scene, rig, pats, RenderSettings(transport="path", path_spp=spp,
                                                        max_depth=max_depth, optics=None))
        tried.append((spp, got))
        if got < target or spp >= 1 << 15:
            return spp, got, tried
        spp *= 2


def run(suite, *, cache=True, progress: bool = True, log=print) -> Results:
    """The noise calibration once, then both engines on every pattern set."""
    from scenes import load_scene
    from sim.geometry import Rig
    from sim.patterns import pattern_set
    from sim.render import RenderSettings, render_clean
    from sim.sensor import SensorModel

    s = suite["settings"]
    first_params = suite["points"][0][1]
    scale, max_depth = first_params["scale"], first_params["max_depth"]
    rig = Rig.default(scale)
    scene = load_scene(first_params["scene"])
    p = rig.projector
    sets = {case: pattern_set(q["pattern"], width=p.width, height=p.height)
            for case, q in suite["points"]}
    family = {case: q["pattern"] for case, q in suite["points"]}
    params_of = dict(suite["points"])
    calib = next((sets[c] for c in sets if family[c] == "snb"), next(iter(sets.values())))
    t0 = time.perf_counter()
    spp = s["spp"]
    if spp is None:
        spp, noise, tried = find_spp(scene, rig, calib, s["target_dn"], max_depth,
                                     pilot=s["pilot_spp"])
    else:
        noise = noise_dn(scene, rig, calib, RenderSettings(transport="path", path_spp=spp,
                                                           max_depth=max_depth, optics=None))
        tried = [(spp, noise)]
    calibration_s = time.perf_counter() - t0
    timed_spp = s["timing_spp"] or spp
    ours = RenderSettings(transport="path", path_spp=timed_spp, max_depth=max_depth,
                          optics=None)  # sharp, as Mitsuba's pinhole projector
    ref = RenderSettings(transport="path", path_spp=timed_spp, max_depth=max_depth,
                         method="mitsuba")
    first = next(iter(sets))
    timed_noise = noise if timed_spp == spp else noise_dn(scene, rig, sets[first], ours)
    ref_noise = noise_dn(scene, rig, sets[first], ref)
    if progress:
        log(f"[bench] {first_params['scene']} {rig.left.size[0]}x{rig.left.size[1]}: {spp} "
            f"paths per pixel for {noise:.2f} DN (target {s['target_dn']:g}); timed at "
            f"{timed_spp}: noise {timed_noise:.2f} DN (Mitsuba's path {ref_noise:.2f} DN)")
    results = []
    for case, pats in sets.items():
        engines = {"path": ours, "mitsuba_path": ref}
        times = {k: [] for k in engines}
        if s["warm_up"]:  # kernels compiled (the noise renders ran both, same size)
            for settings in engines.values():
                render_clean(scene, rig, pats, settings=settings)
        for _ in range(suite["repeats"]):
            for k, settings in engines.items():
                t = time.perf_counter()
                render_clean(scene, rig, pats, settings=settings)
                times[k].append(time.perf_counter() - t)
        low = {k: min(v) for k, v in times.items()}
        med = {k: statistics.median(v) for k, v in times.items()}
        speedup = low["mitsuba_path"] / low["path"]
        target = s["targets"].get(family[case])
        refs = {r: times[r] for r in REFERENCES}
        facts = {"n_patterns": int(len(pats.images))}
        noises = {"path": timed_noise, "mitsuba_path": ref_noise}
        entries = {}
        for k in engines:
            entry = {"case": case, "engine": k,
                     "params": {**params_of[case], "path_spp": timed_spp},
                     "timing": timing(times[k], refs), **facts}
            if case == first:  # the noise is measured on the first pattern set
                entry["metrics"] = {"views": {"noise_dn": noises[k]}}
            entries[k] = entry
        entries["path"].update(
            speedup_min=speedup, speedup_median=med["mitsuba_path"] / med["path"],
            speedup_equal_noise=speedup * (ref_noise / timed_noise) ** 2,
            target=target, met=(speedup >= target if target is not None else None))
        results += entries.values()
        if progress:
            e = entries["path"]
            log(f"[bench]   {case} (T={facts['n_patterns']}): path {low['path']:.2f} s, "
                f"Mitsuba path {low['mitsuba_path']:.2f} s: {speedup:.1f}x (median "
                f"{e['speedup_median']:.1f}x, equal noise {e['speedup_equal_noise']:.1f}x"
                + (f"; target {target:g}x {'met' if e['met'] else 'NOT met'})" if target
                   else ")"))
    extras = {
        "scene": first_params["scene"], "resolution": list(rig.left.size),
        "projector": [p.width, p.height], "max_depth": max_depth,
        "target_noise_dn": s["target_dn"], "path_spp_for_target": spp,
        "noise_dn_at_target_spp": noise, "timed_path_spp": timed_spp, "noise_dn": timed_noise,
        "noise_dn_mitsuba_path": ref_noise, "warm_up_render": s["warm_up"],
        "noise_note": "rms of (a - b) / sqrt(2) over both views and every pattern of two "
                      f"renders of the {family[first]} set with different path seeds, DN at "
                      f"the default exposure ({SensorModel().exposure:g} DN per unit radiance), "
                      "no sensor noise",
        "spp_search": [{"path_spp": a, "noise_dn": n} for a, n in tried],
        "calibration_s": calibration_s, "settings": ours.to_dict(),
    }
    return Results(results, extras)


def summary(record) -> list[str]:
    """The noise line, then one row per pattern set: both times and the speed-ups."""
    lines = [f"{record.get('scene', '?')} "
             f"{'x'.join(map(str, record.get('resolution') or ['?']))}: "
             f"{record.get('path_spp_for_target')} paths per pixel for "
             f"{fmt(record.get('noise_dn_at_target_spp'))} DN (target "
             f"{fmt(record.get('target_noise_dn'), 'g')}); timed at "
             f"{record.get('timed_path_spp')}: noise {fmt(record.get('noise_dn'))} DN "
             f"(Mitsuba's path {fmt(record.get('noise_dn_mitsuba_path'))} DN)", "",
             "| case | T | path s (min) | Mitsuba path s (min) | speed-up (min) | "
             "speed-up (median) | at equal noise | target |",
             "|---|---:|---:|---:|---:|---:|---:|---|"]
    by = {}
    for r in record["results"]:
        by.setdefault(r["case"], {})[r["engine"]] = r
    for case, e in by.items():
        ours, ref = e.get("path", {}), e.get("mitsuba_path", {})

        def s(entry):
            v = entry.get("timing", {}).get("ms_min")
            return fmt(None if v is None else v / 1e3)

        target = ours.get("target")
        verdict = "-" if target is None else (
            f"{target:g}x {'met' if ours.get('met') else 'NOT met'}")
        lines.append(f"| {case} | {ours.get('n_patterns', '-')} | {s(ours)} | {s(ref)} | "
                     f"{fmt(ours.get('speedup_min'), '.1f')} | "
                     f"{fmt(ours.get('speedup_median'), '.1f')} | "
                     f"{fmt(ours.get('speedup_equal_noise'), '.1f')} | {verdict} |")
    return lines
