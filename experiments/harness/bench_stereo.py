"""Speed of the stereo engines against OpenCV, in the same run, at 640 x 480.

Run ``python -m experiments.harness.bench_stereo [--out experiments/benchmarks/stereo.json]``.
Every engine runs once per round, rounds interleave the engines (so a noisy machine slows
all of them alike), the first call (numba compile / cache load) is excluded, and the
median and minimum over rounds are reported with hypotheses per second (W * H * ndisp /
time) and the ratio to cv2.StereoBM / cv2.StereoSGBM of the same round set. A sequence's
time is per distinct window (F - wt + 1 of them: the first wt frames share one). Peak memory is
measured at 640 x 480 x 128 disparities, each engine in a fresh interpreter, as the growth
of the peak resident set (``/proc/self/status`` VmHWM) over the resident set before the
call (inputs made, numba warm).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numba
import numpy as np

from sim.io import write_json
from stereo import (
    block_match,
    opencv_bm,
    opencv_sgbm,
    scanline_dp,
    sgm,
    spacetime_match,
    spacetime_sequence,
)

DEFAULT_OUT = Path("experiments/benchmarks/stereo.json")
H, W, NDISP = 480, 640, 64

TARGETS = {  # engine: (baseline, largest allowed ratio of median times)
    "block_match sad 5x5 lr+sub": ("cv2.StereoBM 5x5", 1.5),
    "spacetime_match sad 5x3x3 lr+sub": ("cv2.StereoBM 5x5", 2.5),
    "sgm 5 paths sad 5x5": ("cv2.StereoSGBM 5x5 (5 dirs)", 1.5),
}


def make_scene(seed=0, frames=16, h=H, w=W):
    """Random 8-bit textures (one per frame) seen with a piecewise-planar disparity 8..60.

    Returns float32 left, right stacks (frames, h, w) in [0, 1] and the disparity (h, w).
    """
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    disp = 8.0 + 30.0 * x / w + 10.0 * y / h  # slanted plane
    box = (np.abs(x - 0.6 * w) < 0.15 * w) & (np.abs(y - 0.5 * h) < 0.2 * h)
    disp = np.where(box, 58.0, disp)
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


def _u8(img):
    return np.rint(img * 255).astype(np.uint8)


def engines(left, right, ndisp=NDISP):
    """(name, callable, ndisp, baseline name or None) of every timed engine."""
    l0, r0 = left[0], right[0]
    lu, ru = _u8(l0), _u8(r0)
    rng = np.random.default_rng(1)
    lf = np.clip(l0 + rng.normal(0, 1e-3, l0.shape), 0, 1).astype(np.float32)  # not 8-bit
    rf = np.clip(r0 + rng.normal(0, 1e-3, r0.shape), 0, 1).astype(np.float32)
    bm = cv2.StereoBM_create(numDisparities=ndisp, blockSize=5)
    sg5 = cv2.StereoSGBM_create(0, ndisp, 5, P1=8 * 25, P2=32 * 25,
                                mode=cv2.STEREO_SGBM_MODE_SGBM)
    sg8 = cv2.StereoSGBM_create(0, ndisp, 5, P1=8 * 25, P2=32 * 25,
                                mode=cv2.STEREO_SGBM_MODE_HH)
    sg4 = cv2.StereoSGBM_create(0, ndisp, 5, P1=8 * 25, P2=32 * 25,
                                mode=cv2.STEREO_SGBM_MODE_HH4)
    seq_l, seq_r = left[:16], right[:16]
    bm_base, sg_base, hh_base, hh4_base = (
        "cv2.StereoBM 5x5", "cv2.StereoSGBM 5x5 (5 dirs)", "cv2.StereoSGBM 5x5 (8 dirs, HH)",
        "cv2.StereoSGBM 5x5 (4 dirs, HH4)")
    return [
        (bm_base, lambda: bm.compute(lu, ru), ndisp, None, 1),
        (sg_base, lambda: sg5.compute(lu, ru), ndisp, None, 1),
        (hh_base, lambda: sg8.compute(lu, ru), ndisp, None, 1),
        (hh4_base, lambda: sg4.compute(lu, ru), ndisp, None, 1),
        ("block_match sad 5x5 lr+sub", lambda: block_match(l0, r0, ndisp, (5, 5)), ndisp,
         bm_base, 1),
        ("block_match sad 5x5 plain", lambda: block_match(l0, r0, ndisp, (5, 5),
                                                          lr_check=False, subpixel=False),
         ndisp, bm_base, 1),
        ("block_match sad 5x5 lr+sub, non-8-bit floats",
         lambda: block_match(lf, rf, ndisp, (5, 5)), ndisp, bm_base, 1),
        ("block_match ssd 5x5 lr+sub", lambda: block_match(l0, r0, ndisp, (5, 5), cost="ssd"),
         ndisp, bm_base, 1),
        ("block_match zncc 5x5 lr+sub",
         lambda: block_match(l0, r0, ndisp, (5, 5), cost="zncc"), ndisp, bm_base, 1),
        ("block_match census 5x5 lr+sub",
         lambda: block_match(l0, r0, ndisp, (5, 5), cost="census"), ndisp, bm_base, 1),
        ("spacetime_match sad 5x3x3 lr+sub",
         lambda: spacetime_match(left[:3], right[:3], ndisp, (5, 3, 3)), ndisp, bm_base, 1),
        ("spacetime_match sad 5x3x7 lr+sub",
         lambda: spacetime_match(left[:7], right[:7], ndisp, (5, 3, 7)), ndisp, bm_base, 1),
        ("spacetime_sequence sad 5x3x3, 16 frames, per window",
         lambda: spacetime_sequence(seq_l, seq_r, ndisp, (5, 3, 3)), ndisp, bm_base, 14),
        ("spacetime_sequence sad 5x3x7, 16 frames, per window",
         lambda: spacetime_sequence(seq_l, seq_r, ndisp, (5, 3, 7)), ndisp, bm_base, 10),
        ("sgm 5 paths sad 5x5", lambda: sgm(l0, r0, ndisp, (5, 5), paths=5), ndisp, sg_base,
         1),
        ("sgm 8 paths sad 5x5", lambda: sgm(l0, r0, ndisp, (5, 5), paths=8), ndisp, hh_base,
         1),
        ("sgm 4 paths sad 5x5", lambda: sgm(l0, r0, ndisp, (5, 5), paths=4), ndisp, hh4_base,
         1),
        ("space-time sgm 5 paths sad 5x3x3",
         lambda: sgm(left[:3], right[:3], ndisp, (5, 3, 3), paths=5), ndisp, sg_base, 1),
        ("scanline_dp l1 sad 5x5", lambda: scanline_dp(l0, r0, ndisp, (5, 5)), ndisp, sg_base,
         1),
        ("scanline_dp potts sad 5x5",
         lambda: scanline_dp(l0, r0, ndisp, (5, 5), smoothness="potts"), ndisp, sg_base, 1),
        ("opencv_bm adapter (float32 in)", lambda: opencv_bm(l0, r0, ndisp, 5), ndisp,
         bm_base, 1),
        ("opencv_sgbm adapter (float32 in)", lambda: opencv_sgbm(l0, r0, ndisp, 5), ndisp,
         sg_base, 1),
    ]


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


MEMORY_CASES = {
    "block_match sad 5x5 lr+sub": lambda ml, mr, nd: block_match(ml[0], mr[0], nd, (5, 5)),
    "spacetime_match sad 5x3x3 lr+sub":
        lambda ml, mr, nd: spacetime_match(ml, mr, nd, (5, 3, 3)),
    "spacetime_sequence sad 5x3x3 (3 frames)":
        lambda ml, mr, nd: spacetime_sequence(ml, mr, nd, (5, 3, 3)),
    "sgm 5 paths sad 5x5": lambda ml, mr, nd: sgm(ml[0], mr[0], nd, (5, 5), paths=5),
    "sgm 8 paths sad 5x5": lambda ml, mr, nd: sgm(ml[0], mr[0], nd, (5, 5), paths=8),
    "scanline_dp l1 sad 5x5": lambda ml, mr, nd: scanline_dp(ml[0], mr[0], nd, (5, 5)),
    "opencv_sgbm adapter": lambda ml, mr, nd: opencv_sgbm(ml[0], mr[0], nd, 5),
}


def memory_case(name: str) -> float | None:
    """Peak memory (MB) of one MEMORY_CASES entry at 640 x 480 x 128, in this process:
    growth of VmHWM over the resident set after the inputs exist and numba is warm."""
    ml, mr, _ = make_scene(seed=2, frames=3)
    small_l, small_r = ml[:, :64, :160].copy(), mr[:, :64, :160].copy()
    MEMORY_CASES[name](small_l, small_r, 32)  # compile or load the cache, small
    return peak_memory_mb(lambda: MEMORY_CASES[name](ml, mr, 128))


def memory_in_subprocess(name: str) -> float | None:
    """:func:`memory_case` in a fresh interpreter (no allocator caches from other runs)."""
    code = ("import json, sys; from experiments.harness.bench_stereo import memory_case; "
            "print(json.dumps(memory_case(sys.argv[1])))")
    done = subprocess.run([sys.executable, "-c", code, name], capture_output=True, text=True,
                          check=False)
    if done.returncode != 0:
        return None
    return json.loads(done.stdout.strip().splitlines()[-1])


def bad_pixels(d, gt, x0=70):
    """Share of estimated pixels (x >= x0) more than 1 px off, and coverage there."""
    est = np.isfinite(d[:, x0:])
    if not est.any():
        return 1.0, 0.0
    err = np.abs(d[:, x0:][est] - gt[:, x0:][est])
    return float(np.mean(err > 1.0)), float(est.mean())


def run(rounds=7, out=DEFAULT_OUT, memory=True, quiet=False):
    left, right, gt = make_scene()
    table = engines(left, right)
    say = (lambda *a: None) if quiet else print
    say(f"warming up {len(table)} engines (numba compile or cache load) ...")
    quality = {}
    for name, fn, _, _, _ in table:
        d = fn()
        if name.startswith("cv2."):
            d = d.astype(np.float32) / 16
            d[d < 0] = np.nan
        if d.ndim == 3:
            d = d[-1]
        quality[name] = bad_pixels(d, gt)
    times = {name: [] for name, *_ in table}
    for r in range(rounds):
        for name, fn, _, _, per in table:
            t = time.perf_counter()
            fn()
            times[name].append((time.perf_counter() - t) / per)
        say(f"round {r + 1}/{rounds} done")
    med = {k: statistics.median(v) for k, v in times.items()}
    low = {k: min(v) for k, v in times.items()}
    results = []
    for name, _, ndisp, base, per in table:
        hyp = W * H * ndisp
        row = {"engine": name, "ms_median": med[name] * 1e3, "ms_min": low[name] * 1e3,
               "ms_all": [t * 1e3 for t in times[name]], "hypotheses_per_s": hyp / med[name],
               "s_per_gd": med[name] / (hyp * 1e-9), "bad_1px": quality[name][0],
               "coverage": quality[name][1], "maps_per_call": per}
        if base is not None:
            row["baseline"] = base
            row["ratio"] = med[name] / med[base]
            row["ratio_of_minima"] = low[name] / low[base]
        if name in TARGETS:
            row["target_ratio"] = TARGETS[name][1]
            row["target_met"] = bool(row["ratio"] <= TARGETS[name][1])
        results.append(row)

    mem = {name: memory_in_subprocess(name) for name in MEMORY_CASES} if memory else {}
    report = {
        "what": "stereo engines vs OpenCV, same run, interleaved rounds, first call excluded",
        "image": {"width": W, "height": H, "ndisp": NDISP,
                  "scene": "random 8-bit texture, piecewise-planar disparity 8..58"},
        "rounds": rounds,
        "machine": {"cpu": platform.processor() or platform.machine(),
                    "cores": os.cpu_count(), "numba_threads": numba.get_num_threads(),
                    "numba_threading_layer": numba.threading_layer(),
                    "opencv_threads": cv2.getNumThreads(), "numba": numba.__version__,
                    "opencv": cv2.__version__, "numpy": np.__version__},
        "results": results,
        "peak_memory_mb_640x480x128": mem,
        "targets": {k: {"baseline": b, "max_ratio": r} for k, (b, r) in TARGETS.items()},
    }
    if out is not None:
        write_json(out, report)
    say(markdown(report))
    if out is not None:
        say(f"wrote {out}")
    return report


def markdown(report) -> str:
    """The results as a markdown table."""
    lines = ["| engine | median ms | min ms | Ghyp/s | vs | ratio (median) | ratio (min) | "
             "bad >1px | coverage |", "|---|---:|---:|---:|---|---:|---:|---:|---:|"]
    for r in report["results"]:
        base, ratio, rmin = "-", "-", "-"
        if "ratio" in r:
            base = r["baseline"].replace("cv2.", "").replace(" 5x5", "")
            ratio, rmin = f"{r['ratio']:.2f}", f"{r['ratio_of_minima']:.2f}"
        if "target_ratio" in r:
            ratio += f" (target <= {r['target_ratio']}: {'met' if r['target_met'] else 'MISSED'})"
        lines.append(f"| {r['engine']} | {r['ms_median']:.1f} | {r['ms_min']:.1f} | "
                     f"{r['hypotheses_per_s'] / 1e9:.2f} | {base} | {ratio} | {rmin} | "
                     f"{r['bad_1px']:.3f} | {r['coverage']:.2f} |")
    mem = report.get("peak_memory_mb_640x480x128") or {}
    if mem:
        lines += ["", "| 640x480x128 peak memory | MB |", "|---|---:|"]
        lines += [f"| {k} | {v:.0f} |" if v is not None else f"| {k} | n/a |"
                  for k, v in mem.items()]
    m = report["machine"]
    lines += ["", f"{m['cores']} cores, numba {m['numba']} ({m['numba_threads']} threads, "
                  f"{m['numba_threading_layer']}), OpenCV {m['opencv']} "
                  f"({m['opencv_threads']} threads); {report['rounds']} rounds."]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.harness.bench_stereo",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(DEFAULT_OUT), help="JSON file to write")
    parser.add_argument("--rounds", type=int, default=7, help="timed rounds (default 7)")
    parser.add_argument("--no-memory", action="store_true", help="skip the memory runs")
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error("--rounds must be >= 1")
    run(rounds=args.rounds, out=Path(args.out), memory=not args.no_memory)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
