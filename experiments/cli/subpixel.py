"""`activestereo subpixel`: is the disparity of space-time SNB pixel-locked? Sub-pixel accuracy
on a scene, or on one plane turned about the vertical (:mod:`experiments.evaluation.subpixel`)."""

from __future__ import annotations

from experiments.cli.argument_types import number, positive_number
from experiments.cli.optics_options import add_optics_options, optics_from_args
from sim.io import json_text

HELP = ("sub-pixel accuracy of space-time SNB 5x3x3: bias per sub-pixel bin and the flatness "
        "of the estimates' fractional parts (pixel locking)")


def add_arguments(parser) -> None:
    parser.add_argument("scene", nargs="?", default="slanted",
                        help="built-in scene name or YAML scene file (default slanted)")
    parser.add_argument("--wall-slant-deg", type=number(minimum=-80, maximum=80, unit="deg"),
                        default=None, metavar="DEG",
                        help="instead of SCENE: the built-in wall turned DEG degrees about the "
                             "vertical (one slanted plane at 1.5 m)")
    parser.add_argument("--scale", type=positive_number, default=1.0, metavar="F",
                        help="scale of the default rig (default 1: 640x480 cameras)")
    parser.add_argument("--print-json", action="store_true",
                        help="print every number as JSON instead of two summary lines")
    add_optics_options(parser)


def run(args) -> int:
    from experiments.evaluation.subpixel import measure
    from sim.render import RenderSettings

    optics, _ = optics_from_args(args)
    settings = RenderSettings(optics=optics)
    label = "sharp" if settings.optics is None else "thin-lens"
    res = measure(args.scene, settings, args.scale, wall_slant_deg=args.wall_slant_deg)
    if args.print_json:
        print(json_text(res))
        return 0
    scene = (args.scene if args.wall_slant_deg is None
             else f"wall turned {args.wall_slant_deg:g} deg")
    print(f"{scene} (optics {label}): {res['pixels']} px, within 1 px "
          f"{res['within_1px']:.1%}, mean |e| within 1 px {res['mean_abs_within_1px']:.3f} px, "
          f"largest |bias| {res['max_abs_bias']:.3f} px, flatness {res['flatness']:.2f} (truth "
          f"{res['flatness_truth']:.2f}, relative {res['flatness_relative']:.2f})")
    print("bias per frac(d_true) bin:", " ".join("  -  " if b is None else f"{b:+.3f}"
                                               for b in res["bias_per_bin"]))
    return 0
