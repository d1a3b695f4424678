"""Suite kind ``stereo``: the speed of the stereo engines against OpenCV, in the same run, on a
synthetic textured pair (default 640 x 480, 64 disparities).

Every engine of :data:`TABLE` runs once per round, rounds (the suite's ``repeats``)
interleave the engines (so a noisy machine slows all of them alike), the first call (numba
compile / cache load) is excluded, and the median and minimum over rounds are reported with
hypotheses per second (W * H * ndisp / time: a space-time window's frames are not counted)
and the ratios to cv2.StereoBM and the three cv2.StereoSGBM modes of the same rounds (the
references). A sequence's time is per distinct window (F - wt + 1 of them: the first wt
frames share one). Accuracy: the share of estimates more than 1 px off (``bad_1_0``) and the
coverage over the pixels right of the strip whose matches leave the right image (x >= 70 at
640 px). Peak memory (``settings.memory``) is measured at 640 x 480 x 128 disparities, each
engine in a fresh interpreter, as the growth of the peak resident set (``/proc/self/status``
VmHWM) over the resident set before the call (inputs made, numba warm).

Settings: ``width``, ``height``, ``ndisp``, ``frames`` (of the sequences), ``engines`` (a
selection of the table's names; the references always run), ``memory``, ``memory_width``,
``memory_height``, ``memory_ndisp``.
"""

from __future__ import annotations

import ctypes
import json
import math
import statistics
import subprocess
import sys
import time

import numpy as np

from experiments.harness.benchmarks import (
    Results,
    Setting,
    boolean,
    fmt,
    integer,
    names,
    refuse_points,
    timing,
)
from experiments.harness.pointfile import SweepConfigError

DEFAULT_REPEATS = 7
BM, SGBM5, SGBM8, SGBM4 = ("cv2.StereoBM 5x5", "cv2.StereoSGBM 5x5 (5 dirs)",
                           "cv2.StereoSGBM 5x5 (8 dirs, HH)", "cv2.StereoSGBM 5x5 (4 dirs, HH4)")
#: the references: every other engine's times are divided by theirs
REFERENCES = (BM, SGBM5, SGBM8, SGBM4)
TARGETS = {  # engine: (baseline, largest allowed ratio of median times)
    "block_match sad 5x5 lr+sub": (BM, 1.5),
    "spacetime_match sad 5x3x3 lr+sub": (BM, 2.5),
    "sgm 5 paths sad 5x5": (SGBM5, 1.5),
}
SCENE = "random 8-bit texture, piecewise-planar disparity 8..58"
#: what one core can do at best: an int16 SIMD SAD, 16 lanes at about 3 GHz and a few
#: instructions per (pixel, disparity), is about 1e10 hypotheses a second (the
#: ``hypotheses_per_s_per_thread`` of an entry are measured against it)
HYPOTHESIS_BOUND_PER_CORE = 1e10
WIDTH, BAD_X0 = 640, 70  # at 640 px; both scale with the width
TIMING_DEFINITION = ("ms per disparity map (per distinct window for a sequence): the median / "
                     "min over the rounds, which interleave the engines; the first call is "
                     "excluded; hypotheses = W * H * ndisp per map")


def _call(name, baseline, wt, fn, sequence=False):
    return {"name": name, "baseline": baseline, "wt": wt, "fn": fn, "sequence": sequence}


def _table():
    """(name, baseline, wt, call(context) -> output, sequence) of every engine; a
    sequence's name has ``{frames}`` for the frames it is given."""
    from stereo import (
        block_match,
        opencv_bm,
        opencv_sgbm,
        scanline_dp,
        sgm,
        spacetime_match,
        spacetime_sequence,
    )

    return [
        _call(BM, None, 1, lambda c: c.bm.compute(c.lu, c.ru)),
        _call(SGBM5, None, 1, lambda c: c.sg5.compute(c.lu, c.ru)),
        _call(SGBM8, None, 1, lambda c: c.sg8.compute(c.lu, c.ru)),
        _call(SGBM4, None, 1, lambda c: c.sg4.compute(c.lu, c.ru)),
        _call("block_match sad 5x5 lr+sub", BM, 1,
              lambda c: block_match(c.l0, c.r0, c.nd, (5, 5))),
        _call("block_match sad 5x5 plain", BM, 1,
              lambda c: block_match(c.l0, c.r0, c.nd, (5, 5), lr_check=False, subpixel=False)),
        _call("block_match sad 5x5 lr+sub, non-8-bit floats", BM, 1,
              lambda c: block_match(c.lf, c.rf, c.nd, (5, 5))),
        _call("block_match ssd 5x5 lr+sub", BM, 1,
              lambda c: block_match(c.l0, c.r0, c.nd, (5, 5), cost="ssd")),
        _call("block_match zncc 5x5 lr+sub", BM, 1,
              lambda c: block_match(c.l0, c.r0, c.nd, (5, 5), cost="zncc")),
        _call("block_match census 5x5 lr+sub", BM, 1,
              lambda c: block_match(c.l0, c.r0, c.nd, (5, 5), cost="census")),
        _call("spacetime_match sad 5x3x3 lr+sub", BM, 3,
              lambda c: spacetime_match(c.left[:3], c.right[:3], c.nd, (5, 3, 3))),
        _call("spacetime_match sad 5x3x7 lr+sub", BM, 7,
              lambda c: spacetime_match(c.left[:7], c.right[:7], c.nd, (5, 3, 7))),
        _call("spacetime_sequence sad 5x3x3, {frames} frames, per window", BM, 3,
              lambda c: spacetime_sequence(c.left, c.right, c.nd, (5, 3, 3)), True),
        _call("spacetime_sequence sad 5x3x7, {frames} frames, per window", BM, 7,
              lambda c: spacetime_sequence(c.left, c.right, c.nd, (5, 3, 7)), True),
        _call("sgm 5 paths sad 5x5", SGBM5, 1, lambda c: sgm(c.l0, c.r0, c.nd, (5, 5), paths=5)),
        _call("sgm 8 paths sad 5x5", SGBM8, 1, lambda c: sgm(c.l0, c.r0, c.nd, (5, 5), paths=8)),
        _call("sgm 4 paths sad 5x5", SGBM4, 1, lambda c: sgm(c.l0, c.r0, c.nd, (5, 5), paths=4)),
        _call("space-time sgm 5 paths sad 5x3x3", SGBM5, 3,
              lambda c: sgm(c.left[:3], c.right[:3], c.nd, (5, 3, 3), paths=5)),
        _call("scanline_dp l1 sad 5x5", SGBM5, 1, lambda c: scanline_dp(c.l0, c.r0, c.nd, (5, 5))),
        _call("scanline_dp potts sad 5x5", SGBM5, 1,
              lambda c: scanline_dp(c.l0, c.r0, c.nd, (5, 5), smoothness="potts")),
        _call("opencv_bm adapter (float32 in)", BM, 1, lambda c: opencv_bm(c.l0, c.r0, c.nd, 5)),
        _call("opencv_sgbm adapter (float32 in)", SGBM5, 1,
              lambda c: opencv_sgbm(c.l0, c.r0, c.nd, 5)),
    ]


def engine_names(frames: int = 16) -> list[str]:
    """The names of :func:`_table`'s engines (as ``settings.engines`` names them), the
    sequences given ``frames`` frames."""
    return [e["name"].format(frames=frames) for e in _table()]


MEMORY_CASES = ("block_match sad 5x5 lr+sub", "spacetime_match sad 5x3x3 lr+sub",
                "spacetime_sequence sad 5x3x3 (3 frames)", "sgm 5 paths sad 5x5",
                "sgm 8 paths sad 5x5", "scanline_dp l1 sad 5x5", "opencv_sgbm adapter")

SETTINGS = {
    "width": Setting(WIDTH, integer(16), "image width, px"),
    "height": Setting(480, integer(8), "image height, px"),
    "ndisp": Setting(64, integer(1), "disparities searched (less than the width)"),
    "frames": Setting(16, integer(7), "frames of the sequences (>= 7, the longest window)"),
    "engines": Setting(None, names(), "the engines timed, by name (null: every one; the "
                       "OpenCV references always run)"),
    "memory": Setting(True, boolean, "measure peak memory, each engine in a subprocess"),
    "memory_width": Setting(640, integer(160), "image width of the memory runs"),
    "memory_height": Setting(480, integer(64), "image height of the memory runs"),
    "memory_ndisp": Setting(128, integer(33), "disparities of the memory runs"),
}


def make_scene(seed=0, frames=16, h=480, w=WIDTH):
    """Random 8-bit textures (one per frame) seen with a piecewise-planar disparity 8..60 px
    at 640 px (scaled with the width ``w``).

    Returns float32 left, right stacks (frames, h, w) in [0, 1] and the disparity (h, w).
    """
    rng = np.random.default_rng(seed)
    s = w / WIDTH
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    disp = (8.0 + 30.0 * x / w + 10.0 * y / h) * s  # slanted plane
    box = (np.abs(x - 0.6 * w) < 0.15 * w) & (np.abs(y - 0.5 * h) < 0.2 * h)
    disp = np.where(box, 58.0 * s, disp)
    big = rng.integers(0, 256, (frames, h, w + 64)).astype(np.float64)
    xs = x + 64 - disp
    x0 = np.floor(xs).astype(int)
    a = xs - x0
    rows = np.arange(h)[:, None]
    left = np.stack([big[t][rows, x0] * (1 - a) + big[t][rows, x0 + 1] * a
                     for t in range(frames)])
    right = big[:, :, 64:]
    q = lambda v: (np.rint(v) / 255.0).astype(np.float32)  # noqa: E731 - 8-bit levels
    return q(left), q(right), disp.astype(np.float32)


class _Context:
    """The inputs every engine call reads: the stacks, frame 0 as float32 and as uint8, a
    non-8-bit float pair, the OpenCV matchers."""

    def __init__(self, left, right, ndisp: int):
        import cv2

        self.left, self.right, self.nd = left, right, ndisp
        self.l0, self.r0 = left[0], right[0]
        self.lu, self.ru = (np.rint(v * 255).astype(np.uint8) for v in (self.l0, self.r0))
        rng = np.random.default_rng(1)
        self.lf = np.clip(self.l0 + rng.normal(0, 1e-3, self.l0.shape), 0, 1).astype(np.float32)
        self.rf = np.clip(self.r0 + rng.normal(0, 1e-3, self.r0.shape), 0, 1).astype(np.float32)
        self.bm = cv2.StereoBM_create(numDisparities=ndisp, blockSize=5)
        self.sg5, self.sg8, self.sg4 = (
            cv2.StereoSGBM_create(0, ndisp, 5, P1=8 * 25, P2=32 * 25, mode=mode)
            for mode in (cv2.STEREO_SGBM_MODE_SGBM, cv2.STEREO_SGBM_MODE_HH,
                         cv2.STEREO_SGBM_MODE_HH4))


def _status_kb(field: str) -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return 0


def peak_memory_mb(fn) -> float | None:
    """Growth of the peak resident set while ``fn`` runs (MB), or None off Linux."""
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)  # hand freed heap back: new use must fault in
    except (OSError, AttributeError):
        pass
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")  # reset VmHWM to the current RSS
    except OSError:
        return None
    base = _status_kb("VmRSS")
    fn()
    return (_status_kb("VmHWM") - base) / 1024.0


def _memory_call(name: str):
    from stereo import block_match, opencv_sgbm, scanline_dp, sgm, spacetime_match
    from stereo import spacetime_sequence as seq

    return {
        "block_match sad 5x5 lr+sub": lambda ml, mr, nd: block_match(ml[0], mr[0], nd, (5, 5)),
        "spacetime_match sad 5x3x3 lr+sub":
            lambda ml, mr, nd: spacetime_match(ml, mr, nd, (5, 3, 3)),
        "spacetime_sequence sad 5x3x3 (3 frames)": lambda ml, mr, nd: seq(ml, mr, nd, (5, 3, 3)),
        "sgm 5 paths sad 5x5": lambda ml, mr, nd: sgm(ml[0], mr[0], nd, (5, 5), paths=5),
        "sgm 8 paths sad 5x5": lambda ml, mr, nd: sgm(ml[0], mr[0], nd, (5, 5), paths=8),
        "scanline_dp l1 sad 5x5": lambda ml, mr, nd: scanline_dp(ml[0], mr[0], nd, (5, 5)),
        "opencv_sgbm adapter": lambda ml, mr, nd: opencv_sgbm(ml[0], mr[0], nd, 5),
    }[name]


def memory_case(name: str, width: int = 640, height: int = 480, ndisp: int = 128
                ) -> float | None:
    """Peak memory (MB) of one :data:`MEMORY_CASES` entry at width x height x ndisp, in this
    process: growth of VmHWM over the resident set after the inputs exist and numba is
    warm."""
    fn = _memory_call(name)
    ml, mr, _ = make_scene(seed=2, frames=3, h=height, w=width)
    small_l, small_r = ml[:, :64, :160].copy(), mr[:, :64, :160].copy()
    fn(small_l, small_r, 32)  # compile or load the cache, small
    return peak_memory_mb(lambda: fn(ml, mr, ndisp))


def memory_in_subprocess(name: str, width: int = 640, height: int = 480, ndisp: int = 128
                         ) -> float | None:
    """:func:`memory_case` in a fresh interpreter (no allocator caches from other runs)."""
    code = ("import json, sys; from experiments.harness.benchmarks.stereo import memory_case; "
            "print(json.dumps(memory_case(sys.argv[1], *map(int, sys.argv[2:]))))")
    done = subprocess.run([sys.executable, "-c", code, name, str(width), str(height),
                           str(ndisp)], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        return None
    return json.loads(done.stdout.strip().splitlines()[-1])


def bad_pixels(d, gt, x0=BAD_X0):
    """Share of estimated pixels (x >= x0) more than 1 px off, and coverage there."""
    est = np.isfinite(d[:, x0:])
    if not est.any():
        return 1.0, 0.0
    err = np.abs(d[:, x0:][est] - gt[:, x0:][est])
    return float(np.mean(err > 1.0)), float(est.mean())


def prepare(config, suite: dict) -> dict:
    """Nothing to expand: the engines are :data:`TABLE`'s (``settings.engines`` selects)."""
    refuse_points(config, "stereo", "it times the engines of experiments.harness.benchmarks"
                  ".stereo on a synthetic pair", "select engines with settings: "
                  "{engines: [...]} and sizes with settings: {width: ..., ...}")
    s = suite["settings"]
    if s["ndisp"] >= s["width"]:
        raise SweepConfigError(f"{config.source}: settings: ndisp {s['ndisp']} is not less than "
                               f"the width {s['width']}; pass ndisp <= {s['width'] - 1}")
    if s["memory"] and s["memory_ndisp"] >= s["memory_width"]:
        raise SweepConfigError(f"{config.source}: settings: memory_ndisp is not less than "
                               "memory_width")
    known = engine_names(s["frames"])
    chosen = s["engines"]
    for name in chosen or ():
        if name not in known:
            raise SweepConfigError(f"{config.source}: settings: engines: unknown engine "
                                   f"{name!r}; known: {', '.join(known)}")
    table = [n for n in known if chosen is None or n in chosen or n in REFERENCES]
    return {"engines": table}


def references(suite) -> list[str]:
    return list(REFERENCES)


def describe(suite) -> str:
    s = suite["settings"]
    return (f"{len(suite['engines'])} engines on a {s['width']}x{s['height']} pair, "
            f"{s['ndisp']} disparities, {suite['repeats']} rounds"
            + (", peak memory" if s["memory"] else ""))


def _disparity(name: str, out) -> np.ndarray:
    d = np.asarray(out)
    if name.startswith("cv2."):
        d = d.astype(np.float32) / 16
        d[d < 0] = np.nan
    if d.ndim == 3:
        d = d[-1]
    return d


def run(suite, *, cache=True, progress: bool = True, log=print) -> Results:
    """Every engine of the suite: timing, accuracy (bad-1, coverage) and its target."""
    s = suite["settings"]
    w, h, nd, frames = s["width"], s["height"], s["ndisp"], s["frames"]
    left, right, gt = make_scene(frames=frames, h=h, w=w)
    ctx = _Context(left, right, nd)
    table = [e for e in _table() if e["name"].format(frames=frames) in suite["engines"]]
    x0 = math.ceil(BAD_X0 * w / WIDTH)
    say = log if progress else (lambda *a: None)
    say(f"[bench] warming up {len(table)} engines (numba compile or cache load) ...")
    quality = {}
    for e in table:
        quality[e["name"]] = bad_pixels(_disparity(e["name"], e["fn"](ctx)), gt, x0)
    per = {e["name"]: (frames - e["wt"] + 1 if e["sequence"] else 1) for e in table}
    times = {e["name"]: [] for e in table}
    for r in range(suite["repeats"]):
        for e in table:
            t = time.perf_counter()
            e["fn"](ctx)
            times[e["name"]].append((time.perf_counter() - t) / per[e["name"]])
        say(f"[bench] round {r + 1}/{suite['repeats']} done")
    import cv2
    import numba

    results = []
    refs = {r: times[r] for r in REFERENCES}
    for e in table:
        name = e["name"]
        hyp = w * h * nd
        # the threads it may run on: OpenCV's pool for cv2's matchers and our adapters of them
        # (StereoSGBM's 5- and 8-direction modes use one of them), numba's for ours
        threads = (cv2.getNumThreads() if name.startswith(("cv2.", "opencv_"))
                   else numba.get_num_threads())
        bad, coverage = quality[name]
        entry = {"case": f"textured-{w}x{h}", "engine": name.format(frames=frames),
                 "params": {"width": w, "height": h, "ndisp": nd, "wt": e["wt"]},
                 "timing": timing(times[name], refs, hypotheses=hyp),
                 "metrics": {"scored": {"bad_1_0": bad, "coverage": coverage}},
                 "s_per_gd": statistics.median(times[name]) / (hyp * 1e-9),
                 "threads": threads,
                 "hypotheses_per_s_per_thread": hyp / statistics.median(times[name]) / threads,
                 "maps_per_call": per[name]}
        if e["baseline"] is not None:
            entry["baseline"] = e["baseline"]
        if name in TARGETS:
            base, limit = TARGETS[name]
            entry["target_ratio"] = limit
            entry["target_met"] = bool(entry["timing"]["ratio_to"][base] <= limit)
        results.append(entry)
    memory = {}
    if s["memory"]:
        size = (s["memory_width"], s["memory_height"], s["memory_ndisp"])
        for name in MEMORY_CASES:
            say(f"[bench] peak memory of {name} at {'x'.join(map(str, size))} ...")
            memory[name] = memory_in_subprocess(name, *size)
    extras = {
        "image": {"width": w, "height": h, "ndisp": nd, "frames": frames, "scene": SCENE},
        "scored_region": f"x >= {x0} px (the strip whose matches leave the right image is "
                         "left out)",
        "targets": {k: {"baseline": b, "max_ratio": r} for k, (b, r) in TARGETS.items()},
        "hypothesis_bound_per_core": HYPOTHESIS_BOUND_PER_CORE,
        "numba_threading_layer": numba.threading_layer(),
    }
    if s["memory"]:
        extras["peak_memory_mb"] = memory
        extras["peak_memory_image"] = {"width": s["memory_width"], "height": s["memory_height"],
                                       "ndisp": s["memory_ndisp"]}
    return Results(results, extras)


def summary(record) -> list[str]:
    """The engines' times, hypotheses per second, ratio to their baseline (and target),
    accuracy; then the peak memory."""
    bound = record.get("hypothesis_bound_per_core")
    lines = ["| engine | median ms | min ms | Ghyp/s | Ghyp/s/thread | of bound % | vs | "
             "ratio (median) | ratio (min) | bad >1px | coverage |",
             "|---|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|"]
    for r in record["results"]:
        t, m = r["timing"], r.get("metrics", {}).get("scored", {})
        base, ratio, rmin = "-", "-", "-"
        if r.get("baseline"):
            base = r["baseline"].replace("cv2.", "").replace(" 5x5", "")
            ratio = fmt(t["ratio_to"].get(r["baseline"]))
            rmin = fmt(t["ratio_min_to"].get(r["baseline"]))
        if "target_ratio" in r:
            ratio += f" (target <= {r['target_ratio']}: {'met' if r['target_met'] else 'MISSED'})"
        hyp, core = t.get("hypotheses_per_s"), r.get("hypotheses_per_s_per_thread")
        share = None if core is None or not bound else 100 * core / bound
        lines.append(f"| {r['engine']} | {fmt(t['ms_median'], '.1f')} | "
                     f"{fmt(t['ms_min'], '.1f')} | {fmt(None if hyp is None else hyp / 1e9)} | "
                     f"{fmt(None if core is None else core / 1e9)} | {fmt(share, '.0f')} | "
                     f"{base} | {ratio} | {rmin} | {fmt(m.get('bad_1_0'), '.3f')} | "
                     f"{fmt(m.get('coverage'))} |")
    mem = record.get("peak_memory_mb") or {}
    if mem:
        size = record.get("peak_memory_image") or {}
        label = "x".join(str(size.get(k, "?")) for k in ("width", "height", "ndisp"))
        lines += ["", f"| {label} peak memory | MB |", "|---|---:|"]
        lines += [f"| {k} | {fmt(v, '.0f', 'n/a')} |" for k, v in mem.items()]
    m = record.get("machine") or {}
    lines += ["", f"{m.get('cores', '?')} cores, numba {m.get('numba', '?')} "
                  f"({m.get('numba_threads', '?')} threads, "
                  f"{record.get('numba_threading_layer', '?')}), OpenCV {m.get('opencv', '?')} "
                  f"({m.get('opencv_threads', '?')} threads); {record.get('repeats')} rounds."]
    return lines
