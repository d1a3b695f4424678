"""Suite kind ``decode``: the speed of the structured-light decoder against OpenCV contrib's
``GrayCodePattern.decode``, in the same run, on a synthetic pair of complementary Gray
captures (default 640 x 480 cameras, a 1024 x 768 projector: 10 column planes and 10 row
planes, each with its inverse, as OpenCV's ``generate()`` makes them, plus black and white).

The pair sees a plane: camera pixel (x, y) of the left view shows projector pixel (1.5 x + 20,
1.5 y + 12), the right view the same shifted by the disparity (30 px), both through 8-bit
noise (seeded). Timed per round, interleaved: OpenCV's ``decode`` of the pair (it decodes both
views' columns and rows and returns a disparity map), and ours doing the same work
(:func:`stereo.decoding.decode_binary` of the columns and rows of both views, then
:func:`stereo.decoding.match_columns`). The first call of each is excluded. Reported: the
median and minimum over the rounds and their ratios to OpenCV's (the target: at most 1), and
the share of pixels ours decodes (``coverage``).

Settings: ``width``, ``height`` (cameras), ``projector_width``, ``projector_height``,
``noise_dn`` (std of the noise), ``seed``.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from experiments.harness.benchmarks import (
    Results,
    Setting,
    fmt,
    integer,
    number,
    refuse_points,
    timing,
)

DEFAULT_REPEATS = 9
SETTINGS = {
    "width": Setting(640, integer(16), "camera width, px"),
    "height": Setting(480, integer(16), "camera height, px"),
    "projector_width": Setting(1024, integer(2), "projector width, px (ceil(log2) planes)"),
    "projector_height": Setting(768, integer(2), "projector height, px"),
    "noise_dn": Setting(2.0, number(0.0), "std of the camera noise, DN"),
    "seed": Setting(0, integer(0), "seed of the noise"),
}
REFERENCE = "opencv-graycode"
DISPARITY_PX = 30
TIMING_DEFINITION = ("ms per decoded pair (columns and rows of both views, then a disparity "
                     "map): median / min over the rounds, which interleave ours and OpenCV "
                     "contrib's GrayCodePattern.decode; the first call of each excluded")


def prepare(config, suite: dict) -> dict:
    """Nothing to expand: the pair is synthetic (``settings`` sizes it)."""
    refuse_points(config, "decode", "it times the decoders on a synthetic pair",
                  "size it with settings: {width: ..., projector_width: ...}")
    return {}


def references(suite) -> list[str]:
    return [REFERENCE]


def describe(suite) -> str:
    s = suite["settings"]
    return (f"{s['width']}x{s['height']} pair of a {s['projector_width']}x"
            f"{s['projector_height']} complementary Gray set, {suite['repeats']} rounds")


def synthetic_pair(s: dict):
    """(patterns (P, Hp, Wp) uint8 of OpenCV's generate(), left and right (P + 2, H, W) uint8
    frames: the patterns then black and white)."""
    import cv2

    gen = cv2.structured_light.GrayCodePattern.create(s["projector_width"],
                                                      s["projector_height"])
    _, patterns = gen.generate()
    patterns = np.asarray(patterns)
    black = np.zeros_like(patterns[0])
    white = np.full_like(patterns[0], 255)
    stack = np.concatenate([patterns, black[None], white[None]])
    ys, xs = np.mgrid[0:s["height"], 0:s["width"]]
    rng = np.random.default_rng(s["seed"])
    views = []
    for shift in (0, DISPARITY_PX):
        u = np.clip(np.rint(1.5 * (xs - shift) + 20), 0, s["projector_width"] - 1).astype(int)
        v = np.clip(np.rint(1.5 * ys + 12), 0, s["projector_height"] - 1).astype(int)
        seen = stack[:, v, u].astype(np.float64) * 0.7 + 20
        seen += rng.normal(0, s["noise_dn"], seen.shape)
        views.append(np.clip(np.rint(seen), 0, 255).astype(np.uint8))
    return patterns, views[0], views[1]


def _codes(n_frames_patterns: int, s: dict):
    from stereo.decoding import BinaryCode, gray_lookup

    n_col = (s["projector_width"] - 1).bit_length()
    n_row = (s["projector_height"] - 1).bit_length()
    black, white = n_frames_patterns, n_frames_patterns + 1
    cols = BinaryCode(planes=tuple(range(0, 2 * n_col, 2)),
                      inverses=tuple(range(1, 2 * n_col, 2)), white=white, black=black,
                      lookup=gray_lookup(s["projector_width"], n_col))
    rows = BinaryCode(planes=tuple(range(2 * n_col, 2 * (n_col + n_row), 2)),
                      inverses=tuple(range(2 * n_col + 1, 2 * (n_col + n_row), 2)),
                      white=white, black=black, lookup=gray_lookup(s["projector_height"], n_row))
    return cols, rows


def run(suite, *, cache=True, progress: bool = True, log=print) -> Results:
    """Two entries (ours, OpenCV's), the ratio of medians and minima as extras."""
    import cv2

    from stereo.decoding import decode_binary, match_columns

    s = suite["settings"]
    patterns, left, right = synthetic_pair(s)
    n_pat = len(patterns)
    cols, rows = _codes(n_pat, s)
    left_f, right_f = (a.astype(np.float32) / np.float32(255) for a in (left, right))
    gen = cv2.structured_light.GrayCodePattern.create(s["projector_width"],
                                                      s["projector_height"])
    gen.setWhiteThreshold(5)
    gen.setBlackThreshold(10)
    cv_patterns = [list(left[:n_pat]), list(right[:n_pat])]
    cv_black, cv_white = [left[n_pat], right[n_pat]], [left[n_pat + 1], right[n_pat + 1]]

    def ours():
        found = [decode_binary(v, c, white_threshold=5 / 255, black_threshold=10 / 255)
                 for v in (left_f, right_f) for c in (cols, rows)]
        disp = match_columns(found[0].column, found[2].column, 64)
        return found[0].valid, disp

    def theirs():
        ok, disp = gen.decode(cv_patterns, None, cv_black, cv_white)
        return disp

    ours()
    theirs()
    times: dict[str, list[float]] = {"ours": [], REFERENCE: []}
    for r in range(suite["repeats"]):
        order = (("ours", ours), (REFERENCE, theirs))
        for name, fn in (order if r % 2 == 0 else order[::-1]):
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    valid, _ = ours()
    ref = {REFERENCE: times[REFERENCE]}
    h, w = s["height"], s["width"]
    results = [
        {"case": f"gray {w}x{h}", "engine": "decode_binary+match_columns",
         "params": dict(s, frames=n_pat + 2), "timing": timing(times["ours"], ref),
         "coverage": float(valid.mean())},
        {"case": f"gray {w}x{h}", "engine": REFERENCE, "params": dict(s, frames=n_pat + 2),
         "timing": timing(times[REFERENCE], ref)},
    ]
    ratio = statistics.median(times["ours"]) / statistics.median(times[REFERENCE])
    ratio_min = min(times["ours"]) / min(times[REFERENCE])
    if progress:
        log(f"[bench] decode: ours {1e3 * statistics.median(times['ours']):.1f} ms, OpenCV "
            f"{1e3 * statistics.median(times[REFERENCE]):.1f} ms (median ratio {ratio:.3f}, "
            f"min ratio {ratio_min:.3f}; target <= 1)")
    return Results(results, {"ratio_median": ratio, "ratio_min": ratio_min,
                             "meets_target": ratio <= 1.0 and ratio_min <= 1.0})


def summary(record) -> list[str]:
    """One row per decoder, then the ratios."""
    lines = ["| case | decoder | median ms | min ms | ratio to OpenCV (median / min) |",
             "|---|---|---:|---:|---:|"]
    for r in record["results"]:
        t = r["timing"]
        lines.append(f"| {r['case']} | {r['engine']} | {fmt(t['ms_median'])} | "
                     f"{fmt(t['ms_min'])} | {fmt(t['ratio_to'][REFERENCE])} / "
                     f"{fmt(t['ratio_min_to'][REFERENCE])} |")
    if "ratio_median" in record:
        lines += ["", f"ours over OpenCV: {record['ratio_median']:.3f} (medians), "
                      f"{record['ratio_min']:.3f} (minima); target <= 1: "
                      f"{'met' if record.get('meets_target') else 'NOT met'}"]
    return lines
