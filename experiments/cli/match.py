"""`activestereo match`: run a stereo engine on a dataset and write its disparity as PFM."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from experiments.cli.argument_types import (
    from_parser,
    non_negative_int,
    number,
    positive_int,
)
from experiments.cli.vocabulary import deprecated

HELP = "run a stereo engine on a dataset folder and write the left disparity map (PFM)"


def parse_window(text: str) -> tuple[int, int]:
    """``"5x3"`` -> (5, 3) (x by y, px); ValueError otherwise."""
    try:
        parts = tuple(int(p) for p in text.lower().split("x"))
    except ValueError:
        parts = ()
    if len(parts) != 2 or any(p < 1 for p in parts):
        raise ValueError(f"--window must look like 5x3 (x by y, px; the frames are --wt), each "
                         f"number >= 1, got {text!r}")
    return parts


def parse_option(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` -> (key, int | float | bool | None | str)."""
    if "=" not in text:
        raise ValueError(f"--opt needs KEY=VALUE, got {text!r}")
    key, raw = (s.strip() for s in text.split("=", 1))
    if not key.isidentifier():
        raise ValueError(f"--opt key must be a Python identifier, got {key!r}")
    low = raw.lower()
    if low in ("true", "false"):
        return key, low == "true"
    if low == "none":
        return key, None
    for conv in (int, float):
        try:
            return key, conv(raw)
        except ValueError:
            pass
    return key, raw


# Default --clip-depth: this margin times the farthest depth the dataset states.
DEPTH_MARGIN = 1.1
#: --png without a file (the old flag): the PNG beside the PFM
BESIDE_PFM = "beside the PFM"


def _registries():
    """(stereo.ENGINES, stereo.COSTS, stereo.run_engine): {name: engine record},
    {name: cost record} and the function that runs an engine by name."""
    import stereo

    return stereo.ENGINES, stereo.COSTS, stereo.run_engine


def _listing(records: dict) -> str:
    """One "  name  description" line per record (its .description, else .summary)."""
    width = max((len(n) for n in records), default=0)
    lines = []
    for name, record in records.items():
        text = getattr(record, "description", None) or getattr(record, "summary", "") or ""
        lines.append(f"  {name:<{width}}  {text}".rstrip())
    return "\n".join(lines)


def add_arguments(parser):
    engines, costs, _ = _registries()
    parser.formatter_class = argparse.RawDescriptionHelpFormatter  # keep the lists' lines
    parser.epilog = (f"engines (--engine):\n{_listing(engines)}\n\n"
                     f"costs (--cost):\n{_listing(costs)}")
    parser.add_argument("dataset", help="dataset folder (calib.txt, im0/im1 images), or "
                        "real:motorcycle (a real pair with ground truth that scikit-image "
                        "ships)")
    parser.add_argument("--engine", required=True, metavar="NAME",
                        help=f"stereo engine: {', '.join(engines)} (listed below); "
                             "module:function, a function of your own: fn(left, right, "
                             "max_disp, **options) with float32 (T, H, W) stacks in [0, 1], "
                             "returning (H, W) disparity with NaN where none; or "
                             "'cmd:COMMAND', an external program run with {left} {right} (PNG "
                             "of the first frame), {left_dir} {right_dir} (folders of every "
                             "frame), {out} (the PFM it must write), {max_disp}, {calib}, "
                             "{frames} filled in, e.g. 'cmd:./my_stereo {left} {right} {out}'")
    parser.add_argument("--pfm", required=True, metavar="FILE",
                        help="the left disparity map to write (PFM, px; NaN written as INF)")
    parser.add_argument("--max-disp", type=positive_int, default=None,
                        help="disparities d < MAX are searched (default: calib.txt ndisp)")
    parser.add_argument("--min-disp", type=non_negative_int, default=None,
                        help="smallest disparity searched (default: the engine's, 0)")
    parser.add_argument("--window", type=from_parser(parse_window), default=None,
                        metavar="WxH",
                        help="spatial matching window in px, e.g. 5x5 or 5x3 (default: the "
                             "engine's)")
    parser.add_argument("--cost", default=None, metavar="NAME",
                        help=f"matching cost: {', '.join(costs)} (default: sad on a dataset "
                             "activestereo rendered, zncc on any other: real cameras differ "
                             "in exposure)")
    parser.add_argument("--no-lr-check", action="store_true",
                        help="skip the left/right consistency check")
    parser.add_argument("--wt", type=positive_int, default=None, metavar="N",
                        help="temporal window of a space-time engine, in frames (default: "
                             "every frame from --start on)")
    parser.add_argument("--start", type=non_negative_int, default=0,
                        help="first frame used (default 0); a space-time map of frames "
                             "START..START+wt-1 belongs to the last of them (name it "
                             "NNNN.pfm by that frame for eval; --json records it as frame)")
    parser.add_argument("--opt", action="append", type=from_parser(parse_option), default=[],
                        metavar="KEY=VALUE", help="extra engine option (repeatable)")
    parser.add_argument("--png", default=None, nargs="?", const=BESIDE_PFM, metavar="FILE",
                        help="also write the colour-mapped disparity (0..max-disp) as PNG here")
    parser.add_argument("--ply", default=None,
                        help="also write a point cloud (PLY, metres, left camera frame) here, "
                             "each point coloured by the left image's grey level")
    parser.add_argument("--clip-depth", default=None, metavar="M",
                        type=number(minimum=0, exclusive_minimum=True, allow_inf=True,
                                    unit="metres", hint="(inf keeps every point)"),
                        help=f"with --ply: drop points farther than M metres (default: "
                             f"{DEPTH_MARGIN:g} x the farthest ground-truth depth, from "
                             "depth0GT.pfm, else disp0GT.pfm, else the depth at calib.txt's "
                             "vmin, the scene's smallest disparity; no clip without any of "
                             "them; 'inf' keeps every point)")
    parser.add_argument("--json", default=None, metavar="FILE",
                        help="also write the run's settings, timing and coverage as JSON here")


def default_clip_depth(ds) -> tuple[float | None, str]:
    """(default --clip-depth in metres or None, where it comes from) for dataset ``ds``:
    DEPTH_MARGIN x the farthest GT depth (depth0GT.pfm, else disp0GT.pfm), else x the depth
    of calib.txt's vmin (Middlebury's bound on the scene's smallest disparity)."""
    from sim.geometry.depth import disparity_to_depth

    def depth(d: float) -> float:
        return float(disparity_to_depth(d, ds.focal_px, ds.baseline_m, doffs))

    doffs = float(ds.calib.get("doffs", 0.0))
    if ds.depth is not None and np.isfinite(ds.depth).any():
        far, source = float(np.nanmax(ds.depth)), "the farthest GT depth in depth0GT.pfm"
    elif ds.gt_disparity is not None and (np.isfinite(ds.gt_disparity)
                                          & (ds.gt_disparity + doffs > 0)).any():
        d = ds.gt_disparity[np.isfinite(ds.gt_disparity) & (ds.gt_disparity + doffs > 0)]
        far, source = depth(float(d.min())), "the farthest GT depth in disp0GT.pfm"
    elif ds.calib.get("vmin") is not None and float(ds.calib["vmin"]) + doffs > 0:
        vmin = float(ds.calib["vmin"])
        far, source = depth(vmin), f"the depth of calib.txt's vmin = {vmin:g} px"
    else:
        return None, ("no depth clip: the dataset has no ground truth and calib.txt no vmin; "
                      "pass --clip-depth M")
    return DEPTH_MARGIN * far, f"default --clip-depth: {DEPTH_MARGIN:g} x {far:.2f} m, {source}"


def _write_ply(args, ds, disp) -> None:
    """Write --ply (clipped at --clip-depth, coloured by the left image) and say what it
    kept."""
    from experiments.evaluation.pointcloud import disparity_to_depth, disparity_to_points
    from sim.io import write_ply

    if args.clip_depth is not None:
        max_depth, source = args.clip_depth, "--clip-depth"
    else:
        max_depth, source = default_clip_depth(ds)
    if max_depth is not None and np.isinf(max_depth):
        max_depth, source = None, "no depth clip (--clip-depth inf)"
    points, colours = disparity_to_points(disp, ds.calib, image=ds.left[args.start],
                                          max_depth=max_depth)
    ply = write_ply(args.ply, points, colours)
    if max_depth is None:
        clip = source
    else:
        depth = disparity_to_depth(disp, ds.calib)
        with np.errstate(invalid="ignore"):
            dropped = int(np.sum(depth > max_depth))
        clip = f"{dropped} beyond {max_depth:.2f} m dropped ({source})"
    print(f"wrote {ply}: {len(points)} points coloured by the left image's grey level; {clip}")


def _warn_if_unrectified(ds) -> None:
    """A line on stderr when the dataset's capture.json describes a rig that is not rectified
    (rows of the two views do not correspond, so matching along rows is meaningless)."""
    from sim.geometry import Rig

    rig = ds.meta.get("rig") if isinstance(ds.meta, dict) else None
    if not rig:
        return
    try:
        rectified = Rig.from_dict(rig).is_rectified
    except (KeyError, TypeError, ValueError):
        return
    if not rectified:
        print(f"warning: {ds.path} was rendered through an unrectified rig (verged, distorted or "
              "offset cameras): its rows do not correspond; rectify it first (activestereo "
              "pipeline writes a rectified dataset, docs/rig.md)", file=sys.stderr)


def run(args) -> int:
    from experiments.cli.common import input_folder, output_file, reading, writing
    from experiments.harness.engines import COMMAND_PREFIX, resolve_engine
    from sim.dataset import CALIB, load_dataset
    from sim.io import write_json, write_pfm

    engines, costs, _ = _registries()
    engine_name = args.engine
    if ":" not in engine_name and engine_name not in engines:
        raise ValueError(f"unknown --engine {engine_name!r}; pass one of {', '.join(engines)}, "
                         "module:function or 'cmd:COMMAND'")
    if args.cost is not None and args.cost not in costs:
        raise ValueError(f"unknown --cost {args.cost!r}; pass one of {', '.join(costs)}")
    from experiments.harness.parameters import FIXED_COST_ENGINES
    from experiments.harness.point_datasets import default_cost
    from experiments.harness.real_pairs import resolve_dataset

    args.dataset = resolve_dataset(args.dataset)
    input_folder(args.dataset, "dataset")
    output_file("--pfm", args.pfm, "disparity.pfm")
    png = None
    if args.png is not None:
        if args.png == BESIDE_PFM:  # the old flag
            deprecated("match", "--png without a file", "--png FILE")
            png = Path(args.pfm).with_suffix(".png")
        else:
            png = Path(args.png)
        output_file("--png", png, "disparity.png")
    if args.ply:
        output_file("--ply", args.ply, "points.ply")
    if args.json:
        output_file("--json", args.json, "match.json")
    if args.clip_depth is not None and not args.ply:
        raise ValueError("--clip-depth clips the point cloud: pass --ply FILE with it")
    engine = resolve_engine(engine_name)
    spacetime = engine.spacetime is not False  # external engines take the frames given
    window = args.window
    if engine.spacetime is None and args.wt is None:
        n_t = 1  # an external engine gets one frame unless told more
    elif spacetime:
        n_t = args.wt
    elif args.wt not in (None, 1):
        raise ValueError(f"engine {engine.name!r} is spatial: it matches one frame; drop --wt "
                         "or pass a space-time engine")
    else:
        n_t = None

    need = args.start + (n_t if (spacetime and n_t) else 1)
    with reading(args.dataset):
        ds = load_dataset(args.dataset, frames=None if (spacetime and n_t is None) else need)
    if engine.name.startswith(COMMAND_PREFIX):
        engine = resolve_engine(engine_name, calib=ds.calib)
    _warn_if_unrectified(ds)
    if ds.n_frames < need:
        raise ValueError(f"{ds.path}: needs frames {args.start}..{need - 1} but has "
                         f"{ds.n_frames} (0..{ds.n_frames - 1}); pass a smaller --start or "
                         "--wt")
    if spacetime:
        stop = ds.n_frames if n_t is None else args.start + n_t
        left, right = ds.left[args.start:stop], ds.right[args.start:stop]
    else:
        left, right = ds.left[args.start], ds.right[args.start]

    max_disp = args.max_disp if args.max_disp is not None else ds.ndisp
    if max_disp is None:
        raise ValueError(f"{ds.path / CALIB} has no ndisp=; pass --max-disp")
    min_disp = 0 if args.min_disp is None else args.min_disp
    if max_disp <= min_disp + 1:
        leaves = "no disparity" if max_disp <= min_disp else f"one disparity ({min_disp})"
        raise ValueError(f"--max-disp {max_disp} leaves {leaves} to search above --min-disp "
                         f"{min_disp}, no choice to make; pass --max-disp {min_disp + 2} or more")
    width = ds.shape[1]
    if max_disp >= width:
        source = "--max-disp" if args.max_disp is not None else f"{ds.path / CALIB} ndisp ="
        raise ValueError(f"{source} {max_disp} is not less than the image width {width}; pass "
                         f"--max-disp {width - 1} or less")
    options = dict(args.opt)
    if window is not None:
        options["window"] = (*window, args.wt) if spacetime and args.wt else tuple(window)
    if args.cost is not None:
        options["cost"] = args.cost
    elif engine_name in engines and "cost" in engines[engine_name].options and \
            engine_name not in FIXED_COST_ENGINES:

        options["cost"] = default_cost(args.dataset)
        if options["cost"] != "sad":
            print(f"activestereo match: note: cost {options['cost']}, the default on a dataset "
                  "activestereo did not render (real cameras differ in exposure); pass --cost "
                  "sad for the paper's protocol", file=sys.stderr)
    if args.no_lr_check:
        options["lr_check"] = False
    if args.min_disp is not None:
        options["min_disp"] = args.min_disp

    if engine.options is not None:
        for key in options:
            if key not in engine.options:
                raise ValueError(f"engine {engine.name!r} has no option {key!r}; it takes "
                                 f"{', '.join(engine.options)}")

    def match(lft, rgt):
        try:
            return engine.run(lft, rgt, max_disp=max_disp, **options)
        except TypeError as exc:  # an --opt value of the wrong kind
            raise ValueError(f"engine {engine.name!r} rejected its options {options}: "
                             f"{str(exc).splitlines()[0]}") from None

    # The first call pays one-time costs (numba compiling or loading its cache): it runs on a
    # crop of the top rows (same dtype, width and frames, so the same compiled kernels), and
    # the timed call after it measures the matching alone.
    from experiments.harness.point import WARM_UP_ROWS

    rows = min(ds.shape[0], WARM_UP_ROWS)
    t0 = time.perf_counter()
    match(np.ascontiguousarray(left[..., :rows, :]), np.ascontiguousarray(right[..., :rows, :]))
    first_call_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    disp = match(left, right)
    seconds = time.perf_counter() - t0
    disp = np.asarray(disp, dtype=np.float32)
    if disp.shape != ds.shape:
        raise ValueError(f"engine {engine.name!r} returned shape {disp.shape}, expected "
                         f"{ds.shape}")

    out = Path(args.pfm)
    with writing("--pfm", out):
        write_pfm(out, disp)
    h, w = ds.shape
    n_frames = left.shape[0] if left.ndim == 3 else 1
    n_disp = max_disp - min_disp
    hypotheses = w * h * n_disp * n_frames
    rate = hypotheses / seconds if seconds > 0 else float("inf")
    cov = float(np.mean(np.isfinite(disp)))
    print(f"{engine.name}: {w}x{h}, {n_disp} disparities ({min_disp}..{max_disp - 1}), "
          f"{n_frames} frame(s), options {options}; {cov:.1%} of pixels estimated")
    print(f"time: {seconds * 1e3:.3g} ms per run after a warm-up call, {rate:.3g} hypotheses/s "
          f"(W*H*disparities*frames / time); warm-up call on the top {rows} rows "
          f"{first_call_s:.2f} s, incl. one-time set-up (numba compile or cache load)")
    print(f"wrote {out}")
    if png is not None:
        from experiments.evaluation.visualize import save_disparity_png

        with writing("--png", png):
            save_disparity_png(png, disp, vmin=0, vmax=max_disp,
                               title=f"{engine.name} on {ds.path.name}")
        print(f"wrote {png}")
    if args.ply:
        with writing("--ply", args.ply):
            _write_ply(args, ds, disp)
    if args.json:
        record = {
            "engine": engine.name, "dataset": str(ds.path), "pfm": str(out),
            "width": w, "height": h, "min_disp": min_disp, "max_disp": max_disp,
            "disparities": n_disp, "frames": n_frames, "start": args.start,
            "frame": args.start + n_frames - 1,
            "options": options, "time_s": seconds, "first_call_s": first_call_s,
            "timing": f"time_s: one run after a warm-up call; first_call_s: the warm-up call on "
                      f"the top {rows} rows, incl. one-time set-up (numba compile or cache "
                      "load)",
            "hypotheses": hypotheses, "hypotheses_per_s": rate,
            "hypotheses_definition": "W*H*disparities*frames", "coverage": cov}
        with writing("--json", args.json):
            write_json(args.json, record)
        print(f"wrote {args.json}")
    return 0
