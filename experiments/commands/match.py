"""`activestereo match`: run a stereo engine on a dataset and write its disparity as PFM."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

HELP = "run a stereo engine on a dataset folder and write the left disparity map (PFM)"


def parse_window(text: str) -> tuple[int, ...]:
    """``"5x5"`` -> (5, 5), ``"5x3x3"`` -> (5, 3, 3) (x, y[, t]); ValueError otherwise."""
    try:
        parts = tuple(int(p) for p in text.lower().split("x"))
    except ValueError:
        parts = ()
    if len(parts) not in (2, 3) or any(p < 1 for p in parts):
        raise ValueError(f"--window must look like 5x5 (x by y) or 5x3x3 (x by y by frames), "
                         f"got {text!r}")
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


def _arg(parse):
    def wrapped(text):
        try:
            return parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    wrapped.__name__ = parse.__name__
    return wrapped


def add_arguments(parser):
    parser.add_argument("dataset", help="dataset folder (calib.txt, im0/im1 images)")
    parser.add_argument("--engine", required=True,
                        help="engine name from stereo.engines (e.g. bm, spacetime, opencv-bm)")
    parser.add_argument("--out", required=True, help="output PFM (NaN written as INF)")
    parser.add_argument("--max-disp", type=int, default=None,
                        help="disparity search range (default: calib.txt ndisp)")
    parser.add_argument("--min-disp", type=int, default=None, help="smallest disparity searched")
    parser.add_argument("--window", type=_arg(parse_window), default=None,
                        help="matching window, 5x5 (x by y) or 5x3x3 (x by y by frames)")
    parser.add_argument("--cost", default=None, help="matching cost (sad, ssd, zncc, census)")
    parser.add_argument("--no-lr-check", action="store_true",
                        help="skip the left/right consistency check")
    parser.add_argument("--frames", type=int, default=None,
                        help="frames given to a space-time engine (default: the window's "
                             "third number, else every frame)")
    parser.add_argument("--start", type=int, default=0,
                        help="first frame used (default 0)")
    parser.add_argument("--opt", action="append", type=_arg(parse_option), default=[],
                        metavar="KEY=VALUE", help="extra engine option (repeatable)")
    parser.add_argument("--png", action="store_true",
                        help="also write a colour-mapped PNG beside the PFM (0..max-disp)")
    parser.add_argument("--ply", default=None, help="also write a point cloud (PLY) here")


def _engines():
    try:
        from stereo import engines
    except ImportError as exc:
        raise ValueError(f"the engine registry stereo.engines is not available ({exc})") from None
    return engines


def is_spacetime(engines, name: str) -> bool:
    """Whether engine ``name`` matches over a stack of frames (else frame 0 only is used)."""
    names = getattr(engines, "SPACETIME_ENGINES", None)
    if names is not None:
        return name in names
    return name.startswith("spacetime")


def run(args) -> int:
    from experiments.dataset import load_dataset
    from sim.formats import write_pfm

    engines = _engines()
    if args.engine not in engines.ENGINES:
        raise ValueError(f"unknown engine {args.engine!r}; choose one of "
                         f"{', '.join(sorted(engines.ENGINES))}")
    if args.start < 0:
        raise ValueError(f"--start must be >= 0, got {args.start}")
    spacetime = is_spacetime(engines, args.engine)
    window = args.window
    n_t = None
    if spacetime:
        wt = window[2] if window is not None and len(window) == 3 else None
        if args.frames is not None and wt is not None and args.frames != wt:
            raise ValueError(f"--frames {args.frames} disagrees with --window's {wt} frames; "
                             "pass one of them")
        n_t = args.frames if args.frames is not None else wt
        if n_t is not None and n_t < 1:
            raise ValueError(f"--frames must be >= 1, got {n_t}")
    elif args.frames not in (None, 1) or (window is not None and len(window) == 3):
        raise ValueError(f"engine {args.engine!r} is spatial: it matches one frame; drop "
                         "--frames and pass a 2-number --window such as 5x5")

    need = args.start + (n_t if (spacetime and n_t) else 1)
    ds = load_dataset(args.dataset, frames=None if (spacetime and n_t is None) else need)
    if ds.n_frames < need:
        raise ValueError(f"{ds.path}: needs frames {args.start}..{need - 1} but has "
                         f"{ds.n_frames}")
    if spacetime:
        stop = ds.n_frames if n_t is None else args.start + n_t
        left, right = ds.left[args.start:stop], ds.right[args.start:stop]
    else:
        left, right = ds.left[args.start], ds.right[args.start]

    max_disp = args.max_disp if args.max_disp is not None else ds.ndisp
    if max_disp is None:
        raise ValueError(f"{ds.path / 'calib.txt'} has no ndisp=; pass --max-disp")
    options = dict(args.opt)
    if window is not None:
        options["window"] = window
    if args.cost is not None:
        options["cost"] = args.cost
    if args.no_lr_check:
        options["lr_check"] = False
    if args.min_disp is not None:
        options["min_disp"] = args.min_disp

    t0 = time.perf_counter()
    disp = engines.run_engine(args.engine, left, right, max_disp=max_disp, **options)
    seconds = time.perf_counter() - t0
    disp = np.asarray(disp, dtype=np.float32)
    if disp.shape != ds.shape:
        raise ValueError(f"engine {args.engine!r} returned shape {disp.shape}, expected {ds.shape}")

    out = Path(args.out)
    write_pfm(out, disp)
    h, w = ds.shape
    n_frames = left.shape[0] if left.ndim == 3 else 1
    hyp = float(w) * h * max_disp
    cov = float(np.mean(np.isfinite(disp)))
    print(f"{args.engine}: {w}x{h}, {max_disp} disparities, {n_frames} frame(s), "
          f"options {options}: {seconds * 1e3:.1f} ms ({seconds / (hyp * 1e-9):.3g} s/GD), "
          f"{cov:.1%} of pixels estimated")
    print(f"wrote {out}")
    if args.png:
        from experiments.visualize import save_disparity_png

        png = save_disparity_png(out.with_suffix(".png"), disp, vmin=0, vmax=max_disp,
                                 title=f"{args.engine} on {ds.path.name}")
        print(f"wrote {png}")
    if args.ply:
        from experiments.pointcloud import disparity_to_ply

        ply = disparity_to_ply(args.ply, disp, ds.calib, image=ds.left[args.start])
        print(f"wrote {ply}")
    return 0
