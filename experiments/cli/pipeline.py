"""`activestereo pipeline`: calibrate an unrectified rig, rectify, match, triangulate, score."""

from __future__ import annotations

import sys

from experiments.cli.argument_types import number, positive_int, positive_number, seed

HELP = ("calibrate an unrectified rig from rendered checkerboards or ChArUco boards (OpenCV), "
        "rectify, match, "
        "triangulate and score the calibration and the depth against the truth")


def add_arguments(parser):
    from experiments.calibration.pipeline import DEFAULT_SCENE
    from experiments.cli.render import perfect_square
    from sim.patterns import FAMILIES
    from stereo.engines import ENGINES

    parser.add_argument("scene", nargs="?", default=DEFAULT_SCENE,
                        help=f"built-in scene name or YAML scene file (default {DEFAULT_SCENE})")
    parser.add_argument("--rig", default=None, metavar="RIG.yaml",
                        help="the rig, a rig file (docs/rig.md 'Rig files'; default: the "
                             "verged, distorted Rig.verged_default at --scale)")
    parser.add_argument("--out", required=True, metavar="DIR", help="folder to write")
    parser.add_argument("--scale", type=positive_number, default=None, metavar="F",
                        help="scale of the default rig (default 1: 640x480 cameras)")
    parser.add_argument("--target", default="checkerboard", choices=("checkerboard", "charuco"),
                        help="calibration target: a 9 x 6 checkerboard (default) or a ChArUco "
                             "board, 7 x 5 inner corners, DICT_5X5_100 markers (docs/rig.md "
                             "'The pipeline')")
    parser.add_argument("--poses", type=positive_int, default=20, metavar="N",
                        help="board poses rendered for the calibration (default 20)")
    parser.add_argument("--seed", type=seed, default=0,
                        help="seed of the board poses and of every render's noise (default 0)")
    stripes = [n for n, f in FAMILIES.items() if f.kind == "stripes"]
    parser.add_argument("--pattern", default="snb", choices=stripes, metavar="FAMILY",
                        help=f"pattern family projected on the scene: {', '.join(stripes)} "
                             "(default snb)")
    parser.add_argument("--engine", default="spacetime", choices=tuple(ENGINES), metavar="NAME",
                        help=f"stereo engine: {', '.join(ENGINES)} (default spacetime, a "
                             "5 x 3 x wt window)")
    parser.add_argument("--wt", type=positive_int, default=3,
                        help="frames matched (the first wt of the pattern set; default 3)")
    parser.add_argument("--alpha", type=number(0, 1), default=0.0,
                        help="cv2.stereoRectify's alpha: 0 keeps only valid pixels, 1 every "
                             "raw pixel (default 0)")
    parser.add_argument("--mode", default="joint", choices=("joint", "fix-intrinsic"),
                        help="stereoCalibrate refines the intrinsics too (joint, default) or "
                             "keeps calibrateCamera's (fix-intrinsic)")
    parser.add_argument("--spp", type=perfect_square, default=4,
                        help="samples per pixel of the scene render (default 4)")
    parser.add_argument("--projector", action="store_true",
                        help="also calibrate the projector from Gray-coded views of the board "
                             "(checkerboard; Moreno & Taubin 2012) and triangulate the scene's "
                             "phase-shift columns through it (report.md, 'The projector')")
    parser.add_argument("--no-cache", action="store_true", help="do not use the render cache")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    from experiments.cli.optics_options import add_optics_options

    add_optics_options(parser)


def run(args) -> int:
    from experiments.calibration.pipeline import run_pipeline
    from experiments.calibration.report import write_pipeline
    from experiments.cli.common import CommandError, input_file, output_folder, reading, writing
    from scenes import load_scene
    from sim.geometry import Rig

    out = output_folder("--out", args.out)
    if args.rig is not None:
        if args.scale is not None:
            raise CommandError(f"--rig {args.rig} fixes the rig, so --scale cannot change it; "
                               "drop it, or edit the rig file")
        path = input_file(args.rig, "rig YAML")
        with reading(path, option="--rig"):
            rig = Rig.from_opencv_yaml(path)
    else:
        rig = Rig.verged_default(1.0 if args.scale is None else args.scale)
    from experiments.cli.optics_options import optics_from_args

    try:
        optics, _ = optics_from_args(args)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    scene = load_scene(args.scene)
    result = run_pipeline(scene, rig, n_poses=args.poses, seed=args.seed, target=args.target,
                          pattern=args.pattern, engine=args.engine, wt=args.wt,
                          alpha=args.alpha, mode=args.mode, spp=args.spp,
                          optics=optics, cache=not args.no_cache, progress=not args.quiet,
                          projector=args.projector)
    with writing("--out", out, whole=False):
        write_pipeline(result, out)
    e, o, t = result.errors, result.depth["overall"], result.targets
    print(f"{scene.name}: calibrated from {len(result.calibration.views)} of {args.poses} "
          f"{args.target} views (rms {e['rms_stereo_px']:.3f} px): focal "
          f"{e['left']['focal_error_percent']:+.3f} % / {e['right']['focal_error_percent']:+.3f} %"
          f", baseline "
          f"{e['baseline_error_percent']:+.3f} %, rotation {e['rotation_error_deg']:.4f} deg; "
          f"depth rms {1000 * o['measured_depth_rms_m']:.1f} mm vs "
          f"{1000 * o['predicted_depth_rms_m']:.1f} mm predicted by the {o['disparity_rms_px']:.3f}"
          f" px disparity rms -> {out / 'report.md'}", file=sys.stderr)
    if result.projector is not None:
        pe, pd = result.projector["errors"], result.projector["depth"]["calibrated"]
        rel = "n/a" if pd["median_rel"] is None else f"{pd['median_rel']:.5f}"
        print(f"projector: focal {100 * pe['focal_rel']:+.3f} %, rotation "
              f"{pe['rotation_deg']:.4f} deg, translation {pe['translation_mm']:.2f} mm off; "
              f"phase-shift depth through it: median relative error {rel}", file=sys.stderr)
    missed = [name for name, target in t.items() if not target["met"]]
    if missed:
        print(f"warning: target not met: {', '.join(missed)} (report.md, 'Targets')",
              file=sys.stderr)
    return 0
