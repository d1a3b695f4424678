"""`activestereo eval`: score a disparity PFM (ours or any external algorithm's) against GT."""

from __future__ import annotations

import sys

from experiments.commands.argument_types import non_negative_int, number, number_list

HELP = "score a disparity map (PFM, left view, px, INF = missing) against a dataset's ground truth"


#: --thresholds: ``"0.5,1,2,4"`` -> (0.5, 1.0, 2.0, 4.0)
parse_thresholds = number_list(minimum=0, example="0.5,1,2,4", unit="px")


def summary_line(mask_name: str, result: dict, thresholds) -> str:
    """One line of the headline numbers of one mask's result: pixels evaluated, coverage and
    bad-T (%, 1 decimal), rms and avgerr (px, 3 decimals), depth rms (m, 4 decimals)."""
    from experiments.metrics import threshold_key

    parts = [f"{result['n_evaluated']} px evaluated",
             f"coverage {100 * result['coverage']:.1f} %"]
    parts += [f"bad-{t:g} {100 * result[f'bad_{threshold_key(t)}']:.1f} %" for t in thresholds]
    parts += [f"rms {result['rms']:.3f} px", f"avgerr {result['avgerr']:.3f} px"]
    if "depth_rms_m" in result:
        parts.append(f"depth rms {result['depth_rms_m']:.4f} m")
    return f"{mask_name}: " + ", ".join(parts)


SUMMARY_LEGEND = ("(coverage: estimated / evaluated pixels; bad-T: estimated pixels with "
                  "|estimate - GT| > T px; rms, avgerr: over the estimated pixels; every "
                  "metric: --print-json or --json FILE)")


def add_arguments(parser):
    parser.add_argument("dataset", help="dataset folder with disp0GT.pfm (and mask0nocc.png)")
    parser.add_argument("estimate", help="disparity PFM of the left view, px, INF where missing")
    parser.add_argument("--json", default=None, metavar="FILE",
                        help="also write every metric as JSON here (atomically)")
    parser.add_argument("--print-json", action="store_true",
                        help="print every metric as JSON instead of the one-line summaries")
    parser.add_argument("--mask", choices=("nonocc", "all", "both"), default="both",
                        help="nonocc: mask0nocc == 255; all: every pixel with GT (default both)")
    parser.add_argument("--frame", type=non_negative_int, default=0,
                        help="frame whose ground truth is used (per-frame GT of dynamic scenes)")
    parser.add_argument("--thresholds", type=parse_thresholds, default=(0.5, 1.0, 2.0, 4.0),
                        help="bad-pixel thresholds in px, strict |e| > t (default 0.5,1,2,4)")
    parser.add_argument("--max-disp", type=number(minimum=0, exclusive_minimum=True, unit="px",
                                                  hint="(leave it out for no clip)"),
                        default=None, metavar="MAX",
                        help="clip finite estimates to [0, MAX] first (Middlebury maxdisp; "
                             "default: no clip)")
    parser.add_argument("--error-map", default=None,
                        help="also write a signed error map PNG here")
    parser.add_argument("--error-limit", default=2.0,
                        type=number(minimum=0, exclusive_minimum=True, unit="px"),
                        help="colour range of the error map, +-px (default 2)")


def run(args) -> int:
    from experiments.commands import input_file, input_folder, output_file, reading, writing
    from experiments.metrics import evaluate_disparity
    from sim.dataset import MASK_LEFT, load_dataset
    from sim.formats import json_text, read_pfm, write_json

    thresholds = args.thresholds
    if args.json:
        output_file("--json", args.json, "metrics.json")
    if args.error_map:
        output_file("--error-map", args.error_map, "error.png")
    input_folder(args.dataset, "dataset")
    est_path = input_file(args.estimate, "disparity PFM")
    with reading(est_path):
        est = read_pfm(est_path)
    if est.ndim != 2:
        raise ValueError(f"{est_path}: expected a 1-channel (Pf) disparity PFM, got shape "
                         f"{est.shape}")
    with reading(args.dataset):
        ds = load_dataset(args.dataset, frames=args.frame + 1, require_gt=True)
    if ds.n_frames <= args.frame:
        raise ValueError(f"{ds.path}: --frame {args.frame} but the dataset has {ds.n_frames} "
                         f"frame(s); pass --frame 0..{ds.n_frames - 1}")
    gt, mask = ds.gt_for_frame(args.frame)
    if est.shape != gt.shape:
        raise ValueError(f"{est_path}: disparity is {est.shape[1]}x{est.shape[0]} but the "
                         f"ground truth of {ds.path} is {gt.shape[1]}x{gt.shape[0]} (W x H)")
    if args.mask == "nonocc" and mask is None:
        raise FileNotFoundError(f"{ds.path / MASK_LEFT}: needed for --mask nonocc")
    res = evaluate_disparity(est, gt, mask, calib=ds.calib, thresholds=thresholds,
                             max_disparity=args.max_disp)
    if args.mask != "both":
        res = {args.mask: res[args.mask]}
    out = {"dataset": str(ds.path), "estimate": str(est_path), "frame": args.frame, **res}
    if args.error_map:
        from experiments.visualize import save_error_png

        with writing("--error-map", args.error_map):
            save_error_png(args.error_map, est, gt, limit=args.error_limit,
                           title=f"{est_path.name} vs {ds.path.name} GT")
    empty = [m for m, r in res.items() if r["n_evaluated"] == 0]
    if empty:  # rates over no pixel are undefined: say so instead of printing bare NaNs
        print(f"warning: {ds.path}: no pixel of the {' / '.join(empty)} mask has ground truth, "
              "so its scores are undefined (NaN); the scene shows nothing the cameras see",
              file=sys.stderr)
    if args.print_json:
        print(json_text(out))  # strict JSON: NaN and inf as null
    else:
        for mask_name, result in res.items():
            print(summary_line(mask_name, result, thresholds))
        print(SUMMARY_LEGEND)
    if args.json:
        with writing("--json", args.json):
            write_json(args.json, out)
        # stdout stays pure JSON with --print-json
        print(f"wrote {args.json}", file=sys.stderr if args.print_json else sys.stdout)
    return 0
