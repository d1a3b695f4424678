"""Suite kind ``engines``: render a fixed set of cases, run every engine on each, score it with
the harness's metrics and time it, with OpenCV's StereoBM / StereoSGBM timed in the same run
as the speed reference.

The suite's points are ``grid: {case: [bundles], engine: [bundles]}`` (with ``fixed``): a
case bundle says what is rendered (scene, patterns, rig, sensor), an engine bundle how it is
matched (engine, window, cost, options). A spatial engine bundle that sets no ``wt`` matches
frame 0 of the case's capture (wt 1), even when its case sets ``wt``; engines whose points
render alike share one capture, the spatial and the space-time ones too: each frame's noise
is its own, so the first frame of a longer capture is the one-frame capture. Times exclude
the first call (numba compile or cache load), which runs on the top rows of the images. The
engines ``opencv-bm`` and ``opencv-sgbm`` must be engines of the suite.

Settings: ``busy`` (processes that spin beside the timed rounds, as on a shared machine),
``one_thread`` (each of our engines is also timed on one numba thread in the same rounds: its
``ratio_to["one-thread"]``; OpenCV's threads are its own) and ``quiet_rounds`` (with
``busy``: each round also times every engine with the busy processes stopped, into
``timing["quiet"]``, and ``timing["worsening_to"]`` is each ratio to OpenCV beside them over
the same ratio quiet, both from the same rounds). A case may be a ``dataset`` (a
folder, or ``real:motorcycle``) instead of a render. Each timing records the fewest cores free
while it ran (``free_cores``), which :mod:`experiments.harness.compare` checks before it
compares speed.
The test hook ``ACTIVESTEREO_BENCH_SLOWDOWN=NAME=K`` runs engine NAME's timed matching K
times (a real K-fold slowdown, for testing the gate).
"""

from __future__ import annotations

import os
import signal
import time

from experiments.evaluation import regions
from experiments.harness import parameters
from experiments.harness import point as runner
from experiments.harness.benchmarks import Results, Setting, beside_busy_processes, boolean, fmt
from experiments.harness.benchmarks import integer as integer_setting
from experiments.harness.plan import check_names, expand_labelled
from experiments.harness.pointfile import Bundle, SweepConfigError

DEFAULT_REPEATS = 5
SETTINGS = {
    "busy": Setting(0, integer_setting(0), "processes that spin beside the timed rounds (a "
                    "machine that other jobs share)"),
    "one_thread": Setting(False, boolean, "also time every engine on one numba thread in the "
                          "same rounds (ratio_to one-thread)"),
    "quiet_rounds": Setting(False, boolean, "with busy: also time every engine in the same "
                            "rounds with the busy processes stopped (timing quiet and "
                            "worsening_to)"),
}
ONE_THREAD = "one-thread"
SLOWDOWN_ENV = "ACTIVESTEREO_BENCH_SLOWDOWN"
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
    slowdown()  # a malformed test hook is refused before any work
    if suite["settings"]["quiet_rounds"] and not suite["settings"]["busy"]:
        raise SweepConfigError(f"{src}: settings: quiet_rounds times the engines with the busy "
                               "processes stopped; set busy: 1 (or more) with it, or leave it "
                               "out")
    if suite["settings"]["quiet_rounds"] and not hasattr(signal, "SIGSTOP"):
        raise SweepConfigError(f"{src}: settings: quiet_rounds stops the busy processes with "
                               "SIGSTOP, which this platform does not have; leave it out")
    for ref in REFERENCES:
        if not any(p["engine"] == ref for p in points.values()):
            raise SweepConfigError(f"{src}: grid: engine: no {ref} entry; add {{name: {ref}, "
                                   f"engine: {ref}, window: [5, 5]}}: OpenCV is timed in every "
                                   "run as the speed reference")
    return {"cases": [b.to_dict() for b in grid["case"]],
            "engines": [b.to_dict() for b in grid["engine"]], "points": points}


def only_cases(suite, names) -> dict:
    """The checked ``suite`` cut to the cases ``names`` (every engine of each), for a re-timing
    of those cases alone (:func:`experiments.harness.bench.retime`)."""
    keep = set(names)
    return {**suite, "cases": [c for c in suite["cases"] if c["name"] in keep]}


def references(suite) -> list[str]:
    return list(REFERENCES)


def describe(suite) -> str:
    s = suite["settings"]
    return (f"{len(suite['cases'])} cases x {len(suite['engines'])} engines, "
            f"{suite['repeats']} timed runs each"
            + (f", beside {s['busy']} busy process(es)" if s["busy"] else "")
            + (", and on one thread" if s["one_thread"] else "")
            + (", and with them stopped" if s["quiet_rounds"] else ""))


def slowdown() -> tuple[str | None, int]:
    """The test hook :data:`SLOWDOWN_ENV` (``NAME=K``): (engine name, K), or (None, 1)."""
    raw = os.environ.get(SLOWDOWN_ENV, "").strip()
    if not raw:
        return None, 1
    name, sep, k = raw.rpartition("=")
    if not sep or not name or not k.isdigit() or int(k) < 1:
        raise ValueError(f"{SLOWDOWN_ENV}={raw!r}: pass ENGINE_NAME=K (K a whole number >= 1)")
    return name, int(k)


def run(suite, *, cache=True, progress: bool = True, log=print) -> Results:
    """Every (case, engine) of the checked ``suite``: params, metrics per region, timing in ms
    with min / median / all runs, hypotheses per second and the ratios of the median and of
    the minimum time to each OpenCV reference's on the same case, and the scored frames; with
    ``quiet_rounds``, the timing of the same rounds with the busy processes stopped
    (``quiet``) and ``worsening_to``."""
    from experiments.harness.benchmarks import timing as timing_of
    from stereo.numba_policy import free_cores

    results = []
    engines = [e["name"] for e in suite["engines"]]
    for ci, case in enumerate(suite["cases"]):
        points = {e: suite["points"][case["name"], e] for e in engines}
        captures, render_s = {}, 0.0  # engines whose points render alike share one capture
        for e in sorted(engines, key=lambda e: -points[e]["wt"]):  # the longest window first
            key = _source_key(points[e])
            if key not in captures:
                t0 = time.perf_counter()
                captures[key] = _source(points[e], cache)
                render_s += time.perf_counter() - t0
        capture_of = {e: captures[_source_key(points[e])] for e in engines}
        if progress:
            shape = next(iter(captures.values())).shape
            done = "loaded" if points[engines[0]]["dataset"] else "rendered"
            log(f"[bench] case {ci + 1}/{len(suite['cases'])} {case['name']}: {done} "
                f"{len(captures)} capture(s) {shape[1]}x{shape[0]} in {render_s:.1f} s")
        maps, times = {}, {e: [] for e in engines}
        single, free = {e: [] for e in engines}, {e: [] for e in engines}
        quiet = {e: [] for e in engines}  # quiet_rounds: the same rounds, spinners stopped
        for e in engines:  # the first call compiles (numba) or loads caches: not timed
            cap = capture_of[e]
            runner.match_point(points[e], cap, rows=min(cap.shape[0], runner.WARM_UP_ROWS))
        slow_name, slow_k = slowdown()
        repeat = {e: slow_k if e == slow_name else 1 for e in engines}
        settings = suite["settings"]
        with beside_busy_processes(settings["busy"]) as spinners:
            for r in range(suite["repeats"]):  # rounds interleave the engines
                # quiet_rounds: the quiet half first in even rounds, last in odd ones
                halves = ("busy",)
                if settings["quiet_rounds"]:
                    halves = ("quiet", "busy") if r % 2 == 0 else ("busy", "quiet")
                for half in halves:
                    if half == "quiet":
                        spinners.pause()
                        for e in engines:
                            quiet[e].append(_time_point(points[e], capture_of[e], repeat[e])[0])
                        spinners.resume()
                        continue
                    for e in engines:
                        free[e].append(free_cores())
                        seconds, maps[e] = _time_point(points[e], capture_of[e], repeat[e])
                        times[e].append(seconds)
                        if settings["one_thread"] and points[e]["engine"] not in REFERENCES:
                            single[e].append(_one_thread_time(points[e], capture_of[e]))
        # each reference engine's first entry (the suite may name it as it likes)
        ref_entry = {r: next(e for e in engines if points[e]["engine"] == r) for r in REFERENCES}
        for e in engines:
            p, capture = points[e], capture_of[e]
            h, w = capture.shape
            n_disp = p["max_disp"] or (capture.ndisp if p["dataset"] else capture.rig.ndisp)
            refs = {r: times[ref_entry[r]] for r in REFERENCES}
            if single[e]:
                refs[ONE_THREAD] = single[e]
            timing = timing_of(times[e], refs, hypotheses=w * h * n_disp * p["wt"],
                               free_cores=min(free[e]))
            if quiet[e]:
                timing["quiet"] = timing_of(quiet[e], {r: quiet[ref_entry[r]] for r in REFERENCES},
                                            hypotheses=w * h * n_disp * p["wt"])
                timing["worsening_to"] = {r: timing["ratio_to"][r] / timing["quiet"]["ratio_to"][r]
                                          for r in REFERENCES}
            results.append({"case": case["name"], "engine": e, "params": p, "timing": timing,
                            "metrics": _scores(p, capture, maps[e]), "frames": sorted(maps[e])})
            if progress:
                scored = results[-1]["metrics"]
                nonocc = scored.get("nonocc") or scored["all"]
                log(f"[bench]   {e}: correct {100 * nonocc['correct']:.1f} %, bad-1 "
                    f"{100 * nonocc['bad_1_0']:.1f} %, coverage {100 * nonocc['coverage']:.1f} "
                    f"%, {timing['ms_median']:.1f} ms")
    return Results(results)


def _source_key(point) -> str:
    """Points of one key match one source: a dataset, or a render that serves every ``wt``
    up to the one it was rendered for (the largest: rendered first)."""
    if point["dataset"]:
        return f"dataset:{point['dataset']}"
    return runner.shared_render_key(point)


def _source(point, cache):
    """What a point matches: its render's Capture, or a dataset point's loaded Dataset."""
    if point["dataset"]:
        return runner.load_point_dataset(point)
    return runner.render_point(point, cache=cache)[2]


def _scores(point, source, maps) -> dict:
    if point["dataset"]:
        return regions.score_dataset_maps(source, maps, point["wt"], point["depth_bands"])
    return regions.score_maps(source, maps, point["wt"])


def _time_point(point, capture, repeat: int = 1):
    """(seconds per map, the maps) of matching ``capture`` ``repeat`` times (the test hook's
    slowdown; 1 otherwise)."""
    t = time.perf_counter()
    for _ in range(repeat):
        maps = runner.match_point(point, capture)
    return (time.perf_counter() - t) / len(maps), maps


def _one_thread_time(point, capture) -> float:
    """Seconds per map of one matching of ``capture`` on one numba thread."""
    import numba

    asked = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        return _time_point(point, capture)[0]
    finally:
        numba.set_num_threads(asked)


def summary(record) -> list[str]:
    """One row per (case, engine): accuracy (nonocc, else all), ms per map, the ratio to SGBM
    and, for a suite timed on one thread too, to the same engine on one thread, and for one
    timed quiet too, the ms per map quiet and how much the ratio to SGBM worsened."""
    one = any(ONE_THREAD in r["timing"].get("ratio_to", {}) for r in record["results"])
    quiet = any("quiet" in r["timing"] for r in record["results"])
    lines = ["| case | engine | correct % | bad-1 % | coverage % | rms px | ms/map | x SGBM |"
             + (" x 1 thread |" if one else "")
             + (" ms/map quiet | x SGBM quiet | worsening |" if quiet else ""),
             "|---|---|---:|---:|---:|---:|---:|---:|" + ("---:|" if one else "")
             + ("---:|---:|---:|" if quiet else "")]
    for r in record["results"]:
        metrics, t = r.get("metrics", {}), r["timing"]
        m = metrics.get("nonocc") or metrics.get("all") or {}

        def pct(key, m=m):
            v = m.get(key)
            return fmt(None if v is None else 100 * v)

        ratios = t.get("ratio_to", {})
        lines.append(f"| {r['case']} | {r['engine']} | {pct('correct')} | {pct('bad_1_0')} | "
                     f"{pct('coverage')} | {fmt(m.get('rms'), '.3f')} | "
                     f"{fmt(t.get('ms_median'))} | {fmt(ratios.get('opencv-sgbm'))} |"
                     + (f" {fmt(ratios.get(ONE_THREAD))} |" if one else "")
                     + (f" {fmt(t.get('quiet', {}).get('ms_median'))} | "
                        f"{fmt(t.get('quiet', {}).get('ratio_to', {}).get('opencv-sgbm'))} | "
                        f"{fmt(t.get('worsening_to', {}).get('opencv-sgbm'))} |"
                        if quiet else ""))
    return lines
