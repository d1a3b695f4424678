"""Path-transport benchmark: pattern sets on ``corner``, both cameras, at the samples per pixel
that leave the Monte Carlo noise under a target (1 DN rms), against Mitsuba's ``path``.

``python -m experiments.harness.bench_path`` writes ``experiments/benchmarks/path.json``.

1. Noise (unless ``--spp`` is given): two renders of the 3-pattern SNB set with different
   path seeds at a pilot spp give the rms noise of one render, (a - b) / sqrt(2) in DN at the
   default exposure, over both views and every pattern; the spp for ``--target-dn`` follows
   from noise ~ 1 / sqrt(spp), rounded up to a multiple of 16, and is checked the same way
   (doubled until it holds).
2. Speed, in one run, each case timed ``--repeat`` times, interleaved, after a warm-up (min
   and median kept), ground truth included in both:

   - ``path``: ``RenderSettings(transport='path')``: the exact direct lookup plus the
     path-traced term, traced once per view for all the patterns;
   - ``mitsuba_path``: ``RenderSettings(transport='path', method='mitsuba')``: Mitsuba's
     ``path`` integrator for every pattern and camera, pattern swapped by parameter update,
     the same spp and max_depth.

   The issue's targets: the 3-pattern SNB set at least 3x faster, the 6-pattern Gray set at
   least 5x. Mitsuba's own noise at that spp is measured too (it is larger: its direct light
   is sampled, ours exact), so the JSON also gives the speed-up at equal noise.

At full size (640 x 480, about 1000 paths per pixel for 1 DN) this takes about an hour on a
2-core machine; ``--scale 0.25 --timing-spp 256 --repeat 2`` takes a few minutes (the spp for
the target is still searched, the timing done at 256 and labelled so).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time
from dataclasses import replace

import numpy as np

from experiments import BENCHMARKS
from scenes import load_scene
from sim import backend
from sim.geometry import Rig
from sim.io import write_json
from sim.patterns import pattern_set
from sim.render import RenderSettings, render_clean
from sim.sensor import SensorModel

OUT = BENCHMARKS / "path.json"
TARGETS = {"snb": 3.0, "gray": 5.0}  # speed-up over Mitsuba's path by parameter update


def _stats(v: list) -> dict:
    return {"min_s": min(v), "median_s": statistics.median(v), "runs": len(v)}


def noise_dn(scene, rig, pats, settings: RenderSettings, seeds=(101, 102)) -> float:
    """rms Monte Carlo noise of one render in DN (default exposure): (a - b) / sqrt(2) of two
    renders that differ only in their path seed, over both views and every pattern."""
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


def run(scale: float, spp: int | None, target: float, repeat: int, families, max_depth: int,
        scene_name: str = "corner", timing_spp: int | None = None, warm_up: bool = True) -> dict:
    rig = Rig.default(scale)
    scene = load_scene(scene_name)
    p = rig.projector
    sets = {f: pattern_set(f, width=p.width, height=p.height) for f in families}
    t0 = time.perf_counter()
    if spp is None:
        spp, noise, tried = find_spp(scene, rig, sets.get("snb", next(iter(sets.values()))),
                                     target, max_depth)
    else:
        noise = noise_dn(scene, rig, sets.get("snb", next(iter(sets.values()))),
                         RenderSettings(transport="path", path_spp=spp, max_depth=max_depth,
                                        optics=None))
        tried = [(spp, noise)]
    calibration_s = time.perf_counter() - t0
    timed_spp = timing_spp or spp
    ours = RenderSettings(transport="path", path_spp=timed_spp, max_depth=max_depth,
                          optics=None)  # sharp, as Mitsuba's pinhole projector
    ref = RenderSettings(transport="path", path_spp=timed_spp, max_depth=max_depth,
                         method="mitsuba")
    first = next(iter(sets.values()))
    timed_noise = noise if timed_spp == spp else noise_dn(scene, rig, first, ours)
    ref_noise = noise_dn(scene, rig, first, ref)
    results = []
    for family, pats in sets.items():
        cases = {"path": ours, "mitsuba_path": ref}
        times = {k: [] for k in cases}
        if warm_up:  # kernels compiled (the noise renders above already ran both, same size)
            for s in cases.values():
                render_clean(scene, rig, pats, settings=s)
        for _ in range(repeat):
            for k, s in cases.items():
                t = time.perf_counter()
                render_clean(scene, rig, pats, settings=s)
                times[k].append(time.perf_counter() - t)
        res = {k: _stats(v) for k, v in times.items()}
        speedup = res["mitsuba_path"]["min_s"] / res["path"]["min_s"]
        results.append({
            "patterns": family, "n_patterns": int(len(pats.images)), "times": res,
            "speedup_min": speedup,
            "speedup_median": res["mitsuba_path"]["median_s"] / res["path"]["median_s"],
            "speedup_equal_noise": speedup * (ref_noise / timed_noise) ** 2,
            "target": TARGETS.get(family), "met": (speedup >= TARGETS[family]
                                                   if family in TARGETS else None)})
    return {
        "task": "pattern sets on corner, both cameras, clean radiance + ground truth, warm, "
                "no cache, transport path",
        "scene": scene_name, "resolution": list(rig.left.size),
        "projector": [p.width, p.height], "max_depth": max_depth,
        "target_noise_dn": target, "path_spp_for_target": spp, "noise_dn_at_target_spp": noise,
        "timed_path_spp": timed_spp, "noise_dn": timed_noise, "warm_up_render": warm_up,
        "noise_dn_mitsuba_path": ref_noise,
        "noise_note": "rms of (a - b) / sqrt(2) over both views and every pattern of two "
                      "renders with different path seeds, DN at the default exposure "
                      f"({SensorModel().exposure:g} DN per unit radiance), no sensor noise",
        "spp_search": [{"path_spp": s, "noise_dn": n} for s, n in tried],
        "calibration_s": calibration_s, "settings": ours.to_dict(),
        "variant": backend.variant(),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                    "python": sys.version.split()[0]},
        "benchmarks": results,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.harness.bench_path", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scale", type=float, default=1.0, help="rig scale (1 = 640 x 480)")
    p.add_argument("--spp", type=int, default=None,
                   help="paths per pixel (default: found for --target-dn)")
    p.add_argument("--target-dn", type=float, default=1.0, help="noise target, DN rms")
    p.add_argument("--timing-spp", type=int, default=None,
                   help="time at this spp instead of the target's (a quicker run; the JSON "
                        "says which)")
    p.add_argument("--max-depth", type=int, default=5)
    p.add_argument("--families", nargs="+", default=["snb", "gray"])
    p.add_argument("--repeat", type=int, default=3, help="timed runs per case (min, median)")
    p.add_argument("--no-warm-up", action="store_true",
                   help="skip the untimed render of each case before timing (the noise "
                        "renders, which run both renderers at the same size, compile the "
                        "kernels; saves a full round at 640 x 480)")
    p.add_argument("--out", default=str(OUT))
    args = p.parse_args(argv)
    r = run(args.scale, args.spp, args.target_dn, args.repeat, args.families, args.max_depth,
            timing_spp=args.timing_spp, warm_up=not args.no_warm_up)
    print(f"corner {r['resolution'][0]}x{r['resolution'][1]}: {r['path_spp_for_target']} paths "
          f"per pixel for {r['noise_dn_at_target_spp']:.2f} DN (target {args.target_dn:g}); "
          f"timed at {r['timed_path_spp']}: noise {r['noise_dn']:.2f} DN (Mitsuba's path "
          f"{r['noise_dn_mitsuba_path']:.2f} DN)")
    for b in r["benchmarks"]:
        t = b["times"]
        print(f"  {b['patterns']} (T={b['n_patterns']}): path {t['path']['min_s']:.2f} s, "
              f"Mitsuba path {t['mitsuba_path']['min_s']:.2f} s: {b['speedup_min']:.1f}x "
              f"(median {b['speedup_median']:.1f}x, equal noise {b['speedup_equal_noise']:.1f}x"
              + (f"; target {b['target']:g}x {'met' if b['met'] else 'NOT met'})"
                 if b["target"] else ")"))
    write_json(args.out, r)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
