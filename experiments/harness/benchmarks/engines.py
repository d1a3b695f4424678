"""Suite kind ``engines``: render a fixed set of cases, run every engine on each, score it with
the harness's metrics and time it, with OpenCV's StereoBM / StereoSGBM timed in the same run
as the speed reference.

The suite's points are ``grid: {case: [bundles], engine: [bundles]}`` (with ``fixed``): a
case bundle says what is rendered (scene, patterns, rig, sensor), an engine bundle how it is
matched (engine, window, cost, options). A spatial engine bundle that sets no ``wt`` matches
frame 0 of a capture of one frame (wt 1), even when its case sets ``wt``; engines whose points
render alike share one capture (through the render cache). Times exclude the first call
(numba compile or cache load), which runs on the top rows of the images. The engines
``opencv-bm`` and ``opencv-sgbm`` must be engines of the suite.
"""

from __future__ import annotations

import time

from experiments.evaluation import regions
from experiments.harness import parameters
from experiments.harness import point as runner
from experiments.harness.benchmarks import Results, fmt
from experiments.harness.plan import check_names, expand_labelled
from experiments.harness.pointfile import Bundle, SweepConfigError

DEFAULT_REPEATS = 5
SETTINGS: dict = {}
#: engine names timed as the speed reference
REFERENCES = ("opencv-bm", "opencv-sgbm")
TIMING_DEFINITION = ("ms per disparity map: the median / min over the repeats of one engine's "
                     "matching of a case, divided by the maps it makes; runs interleave the "
                     "engines; the first (compiling) call is excluded; hypotheses = W * H * "
                     "disparities * frames per window")


def _grid_of(config) -> dict:
    src = config.source
    grids = [g for g in config.grids if g]
    ok = (len(grids) == 1 and not config.points and set(grids[0]) == {"case", "engine"}
          and all(isinstance(v[0], Bundle) for v in grids[0].values()))
    if not ok:
        got = ("listed points" if config.points else
               f"grid axes {', '.join(k for g in grids for k in g) or 'none'}")
        raise SweepConfigError(f"{src}: a suite of kind engines has fixed and grid: {{case: "
                               "[{name: ..., scene: ...}, ...], engine: [{name: ..., engine: "
                               "...}, ...]} (bundles with a name), and nothing else; got "
                               f"{got}")
    return grids[0]


def engine_point(raw: dict, engine_params: dict) -> dict:
    """The checked point of an engine bundle (its parameters ``engine_params``) on a case
    (``raw``: everything merged): a spatial engine matches one frame unless its bundle sets
    ``wt``."""
    merged = dict(raw)
    spacetime, _ = parameters._engine_record(merged.get("engine", "spacetime"))
    if spacetime is False and "wt" not in engine_params:
        merged["wt"] = 1
    return parameters.check_point(merged)


def prepare(config, suite: dict) -> dict:
    """``cases`` and ``engines`` (the bundles as mappings with their name) and ``points``
    ({(case, engine): checked point}), every point checked before any work."""
    grid = _grid_of(config)
    src = config.source
    check_names(config, list(parameters.PARAMETERS))
    engines = {b.name: b for b in grid["engine"]}
    points = {}
    for raw, labels in expand_labelled(config):
        case, engine = labels["case"], labels["engine"]
        try:
            points[case, engine] = engine_point(raw, engines[engine].params)
        except ValueError as exc:
            raise SweepConfigError(f"{src}: case {case!r}, engine {engine!r}: "
                                   f"{' '.join(str(exc).split())}") from None
    for ref in REFERENCES:
        if not any(p["engine"] == ref for p in points.values()):
            raise SweepConfigError(f"{src}: grid: engine: no {ref} entry; add {{name: {ref}, "
                                   f"engine: {ref}, window: [5, 5]}}: OpenCV is timed in every "
                                   "run as the speed reference")
    return {"cases": [b.to_dict() for b in grid["case"]],
            "engines": [b.to_dict() for b in grid["engine"]], "points": points}


def references(suite) -> list[str]:
    return list(REFERENCES)


def describe(suite) -> str:
    return (f"{len(suite['cases'])} cases x {len(suite['engines'])} engines, "
            f"{suite['repeats']} timed runs each")


def run(suite, *, cache=True, progress: bool = True, log=print) -> Results:
    """Every (case, engine) of the checked ``suite``: params, metrics per region, timing in ms
    with min / median / all runs, hypotheses per second and the ratios of the median and of
    the minimum time to each OpenCV reference's on the same case, and the scored frames."""
    from experiments.harness.benchmarks import timing as timing_of

    results = []
    engines = [e["name"] for e in suite["engines"]]
    for ci, case in enumerate(suite["cases"]):
        points = {e: suite["points"][case["name"], e] for e in engines}
        captures, render_s = {}, 0.0  # engines whose points render alike share one capture
        for e in engines:
            key = runner.render_key(points[e])
            if key not in captures:
                t0 = time.perf_counter()
                captures[key] = runner.render_point(points[e], cache=cache)[2]
                render_s += time.perf_counter() - t0
        capture_of = {e: captures[runner.render_key(points[e])] for e in engines}
        if progress:
            shape = next(iter(captures.values())).shape
            log(f"[bench] case {ci + 1}/{len(suite['cases'])} {case['name']}: rendered "
                f"{len(captures)} capture(s) {shape[1]}x{shape[0]} in {render_s:.1f} s")
        maps, times = {}, {e: [] for e in engines}
        for e in engines:  # the first call compiles (numba) or loads caches: not timed
            cap = capture_of[e]
            runner.match_point(points[e], cap, rows=min(cap.shape[0], runner.WARM_UP_ROWS))
        for _ in range(suite["repeats"]):  # rounds interleave the engines
            for e in engines:
                t = time.perf_counter()
                maps[e] = runner.match_point(points[e], capture_of[e])
                times[e].append((time.perf_counter() - t) / len(maps[e]))
        # each reference engine's first entry (the suite may name it as it likes)
        ref_entry = {r: next(e for e in engines if points[e]["engine"] == r) for r in REFERENCES}
        for e in engines:
            p, capture = points[e], capture_of[e]
            h, w = capture.shape
            n_disp = p["max_disp"] or capture.rig.ndisp
            timing = timing_of(times[e], {r: times[ref_entry[r]] for r in REFERENCES},
                               hypotheses=w * h * n_disp * p["wt"])
            results.append({"case": case["name"], "engine": e, "params": p, "timing": timing,
                            "metrics": regions.score_maps(capture, maps[e], p["wt"]),
                            "frames": sorted(maps[e])})
            if progress:
                nonocc = results[-1]["metrics"]["nonocc"]
                log(f"[bench]   {e}: correct {100 * nonocc['correct']:.1f} %, bad-1 "
                    f"{100 * nonocc['bad_1_0']:.1f} %, coverage {100 * nonocc['coverage']:.1f} "
                    f"%, {timing['ms_median']:.1f} ms")
    return Results(results)


def summary(record) -> list[str]:
    """One row per (case, engine): nonocc accuracy, ms per map and the ratio to SGBM."""
    lines = ["| case | engine | correct % | bad-1 % | coverage % | rms px | ms/map | x SGBM |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in record["results"]:
        m, t = r.get("metrics", {}).get("nonocc", {}), r["timing"]

        def pct(key, m=m):
            v = m.get(key)
            return fmt(None if v is None else 100 * v)

        sgbm = t.get("ratio_to", {}).get("opencv-sgbm")
        lines.append(f"| {r['case']} | {r['engine']} | {pct('correct')} | {pct('bad_1_0')} | "
                     f"{pct('coverage')} | {fmt(m.get('rms'), '.3f')} | "
                     f"{fmt(t.get('ms_median'))} | {fmt(sgbm)} |")
    return lines
