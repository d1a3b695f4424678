"""`activestereo eval`: score a disparity PFM (ours or any external algorithm's) against GT."""

from __future__ import annotations

import json
from pathlib import Path

HELP = "score a disparity map (PFM, left view, px, INF = missing) against a dataset's ground truth"


def parse_thresholds(text: str) -> tuple[float, ...]:
    """``"0.5,1,2,4"`` -> (0.5, 1.0, 2.0, 4.0)."""
    try:
        ts = tuple(float(t) for t in text.split(",") if t.strip())
    except ValueError:
        ts = ()
    if not ts:
        raise ValueError(f"--thresholds must be comma-separated px values like 0.5,1,2,4, "
                         f"got {text!r}")
    return ts


def add_arguments(parser):
    parser.add_argument("dataset", help="dataset folder with disp0GT.pfm (and mask0nocc.png)")
    parser.add_argument("estimate", help="disparity PFM of the left view, px, INF where missing")
    parser.add_argument("--json", default=None, help="write the metrics JSON here (atomically) "
                                                     "instead of printing it")
    parser.add_argument("--mask", choices=("nonocc", "all", "both"), default="both",
                        help="nonocc: mask0nocc == 255; all: every pixel with GT (default both)")
    parser.add_argument("--frame", type=int, default=0,
                        help="frame whose ground truth is used (per-frame GT of dynamic scenes)")
    parser.add_argument("--thresholds", default="0.5,1,2,4",
                        help="bad-pixel thresholds in px, strict |e| > t (default 0.5,1,2,4)")
    parser.add_argument("--max-disp", type=float, default=None,
                        help="clip finite estimates to [0, MAX] first (Middlebury maxdisp)")
    parser.add_argument("--error-map", default=None,
                        help="also write a signed error map PNG here")
    parser.add_argument("--error-limit", type=float, default=2.0,
                        help="colour range of the error map, +-px (default 2)")


def run(args) -> int:
    from experiments.dataset import load_dataset
    from experiments.metrics import evaluate_disparity
    from sim.formats import read_pfm, write_json

    thresholds = parse_thresholds(args.thresholds)
    if args.frame < 0:
        raise ValueError(f"--frame must be >= 0, got {args.frame}")
    est_path = Path(args.estimate)
    if not est_path.is_file():
        raise FileNotFoundError(f"{est_path}: no such disparity file")
    est = read_pfm(est_path)
    if est.ndim != 2:
        raise ValueError(f"{est_path}: expected a 1-channel (Pf) disparity PFM, got shape "
                         f"{est.shape}")
    ds = load_dataset(args.dataset, frames=args.frame + 1, require_gt=True)
    if ds.n_frames <= args.frame:
        raise ValueError(f"{ds.path}: --frame {args.frame} but the dataset has {ds.n_frames} "
                         "frames")
    gt, mask = ds.gt_for_frame(args.frame)
    if est.shape != gt.shape:
        raise ValueError(f"{est_path}: disparity is {est.shape[1]}x{est.shape[0]} but the "
                         f"ground truth of {ds.path} is {gt.shape[1]}x{gt.shape[0]} (W x H)")
    if args.mask == "nonocc" and mask is None:
        raise FileNotFoundError(f"{ds.path / 'mask0nocc.png'}: needed for --mask nonocc")
    res = evaluate_disparity(est, gt, mask, calib=ds.calib, thresholds=thresholds,
                             max_disparity=args.max_disp)
    if args.mask != "both":
        res = {args.mask: res[args.mask]}
    out = {"dataset": str(ds.path), "estimate": str(est_path), "frame": args.frame, **res}
    if args.error_map:
        from experiments.visualize import save_error_png

        save_error_png(args.error_map, est, gt, limit=args.error_limit,
                       title=f"{est_path.name} vs {ds.path.name} GT")
    if args.json:
        write_json(args.json, out)
        print(f"wrote {args.json}")
    else:
        print(json.dumps(out, indent=2, sort_keys=True))
    return 0
