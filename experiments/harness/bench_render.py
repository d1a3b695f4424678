"""Render benchmark: the 3-pattern SNB set, both cameras, 640 x 480, sharp optics, warm.

``python -m experiments.harness.bench_render`` writes ``experiments/benchmarks/render.json``.

Compared in the same run (each timed ``--repeat`` times, interleaved; min and median kept):

- ``lookup``: :func:`sim.render.render_clean` with sharp optics (``optics=None``, as Mitsuba's
  pinhole projector and cameras: the same images; scene loaded once, each view traced once,
  ground truth, every pattern a lookup), cache off.
- ``lookup_optics``: the same with the default thin-lens optics (not comparable with Mitsuba's
  images: the cost of the lenses).
- ``reload``: the naive pipeline: for every pattern the Mitsuba scene is rebuilt and reloaded
  with that pattern and both views are rendered (``direct`` integrator, same spp), plus the
  ground truth of both views traced once from one more load (so both produce the same
  outputs).
- ``param_update``: ``RenderSettings(method='mitsuba')``: scene loaded once, pattern swapped by
  parameter update, each pattern rendered by Mitsuba (with the same ground truth).
- ``lookup_only``: the per-pattern marginal cost of the lookup (LightTransport.render).
- OpenCV StereoBM 640 x 480, 64 disparities, as a machine-speed reference.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time

import numpy as np

from experiments import BENCHMARKS
from scenes import load_scene
from sim import backend
from sim.geometry import Rig
from sim.io import write_json
from sim.patterns import pattern_set
from sim.render import RenderSettings, render_clean, render_reference, trace_view
from sim.render.mitsuba_scene import MitsubaScene
from sim.render.views import trace_views

OUT = BENCHMARKS / "render.json"


def _time(fn, store: list) -> None:
    t = time.perf_counter()
    fn()
    store.append(time.perf_counter() - t)


def _stats(v: list) -> dict:
    return {"min_s": min(v), "median_s": statistics.median(v), "runs": len(v)}


def run(scene_name: str = "table", scale: float = 1.0, repeat: int = 9,
        family: str = "snb") -> dict:
    import cv2

    rig = Rig.default(scale)
    scene = load_scene(scene_name)
    pats = pattern_set(family, width=rig.projector.width, height=rig.projector.height)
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

    def opencv_bm():
        bm.compute(left, right)

    cases = {"lookup": lookup, "lookup_optics": lookup_optics, "reload": reload,
             "param_update": param_update, "lookup_only": lookup_only,
             "opencv_stereobm": opencv_bm}
    times = {k: [] for k in cases}
    for fn in cases.values():  # warm: JIT kernels and numba compiled, caches filled
        fn()
        fn()
    for _ in range(repeat):
        for k, fn in cases.items():
            _time(fn, times[k])
    res = {k: _stats(v) for k, v in times.items()}
    ratio_min = res["reload"]["min_s"] / res["lookup"]["min_s"]
    ratio_med = res["reload"]["median_s"] / res["lookup"]["median_s"]
    return {
        "task": f"{len(pats.images)}-pattern {family} set, both cameras, clean radiance + ground "
                "truth, warm, no cache",
        "scene": scene_name,
        "patterns": family,
        "resolution": list(rig.left.size),
        "projector": [rig.projector.width, rig.projector.height],
        "n_patterns": int(len(pats.images)),
        "settings": settings.to_dict(),
        "optics_settings": optics_settings.to_dict(),
        "variant": backend.variant(),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                    "python": sys.version.split()[0]},
        "times": res,
        "speedup_vs_reload_min": ratio_min,
        "speedup_vs_reload_median": ratio_med,
        "speedup_vs_param_update_min": res["param_update"]["min_s"] / res["lookup"]["min_s"],
        "lookup_per_pattern_per_view_s": res["lookup_only"]["min_s"] / (2 * len(pats.images)),
        "optics_cost_ratio_min": res["lookup_optics"]["min_s"] / res["lookup"]["min_s"],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.harness.bench_render", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenes", nargs="+", default=["table", "wall"])
    p.add_argument("--families", nargs="+", default=["snb", "gray"],
                   help="pattern families (snb: the 3-pattern set the issue asks for)")
    p.add_argument("--scale", type=float, default=1.0)
    p.add_argument("--repeat", type=int, default=9, help="timed runs per case (min, median kept)")
    p.add_argument("--out", default=str(OUT))
    args = p.parse_args(argv)
    results = []
    for name in args.scenes:
        for family in args.families:
            r = run(name, args.scale, args.repeat, family)
            results.append(r)
            t = r["times"]
            print(f"{name} {family} (T={r['n_patterns']}): lookup {t['lookup']['min_s'] * 1e3:.1f} "
                  f"ms (median {t['lookup']['median_s'] * 1e3:.1f}), reload "
                  f"{t['reload']['min_s'] * 1e3:.1f} ms, param update "
                  f"{t['param_update']['min_s'] * 1e3:.1f} ms, speed-up vs reload "
                  f"{r['speedup_vs_reload_min']:.1f}x (median {r['speedup_vs_reload_median']:.1f}x)"
                  f"; StereoBM {t['opencv_stereobm']['min_s'] * 1e3:.1f} ms")
    write_json(args.out, {"benchmarks": results})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
