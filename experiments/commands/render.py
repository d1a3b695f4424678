"""`activestereo render`: render a scene under a pattern set into a dataset folder."""

from __future__ import annotations

import sys

HELP = "render a scene under a projector pattern set: dataset folder with exact ground truth"

#: --patterns choices besides the registered families (sim.patterns.FAMILIES).
EXTRA_FAMILIES = ("single-shot", "none")


def pattern_choices() -> tuple[str, ...]:
    """Every --patterns value: the registered families, then single-shot and none."""
    from sim.patterns import FAMILIES

    return (*FAMILIES, *EXTRA_FAMILIES)


def add_arguments(parser):
    from sim.patterns import FAMILIES
    from sim.sensor import SensorModel

    d = SensorModel()
    parser.add_argument("scene", help="built-in scene name (wall, slanted, table, hand, "
                        "table-moving, ...) or a YAML scene file")
    parser.add_argument("--patterns", required=True, metavar="FAMILY",
                        help=f"{', '.join(FAMILIES)} (default parameters), single-shot (the "
                             "whole SNB in one image) or none (projector off: passive stereo)")
    parser.add_argument("--frames", type=int, default=None, metavar="N",
                        help="number of frames (default: the scene's frames if it moves, else "
                             "one per pattern); frame f shows pattern f %% T")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sensor noise and of "
                        "random patterns (default 0)")
    parser.add_argument("--scale", type=float, default=1.0, metavar="F",
                        help="scale every resolution and focal length of the default rig "
                             "(1 = 640x480 cameras, 1024x768 projector)")
    parser.add_argument("--out", required=True, metavar="DIR", help="dataset folder to write")
    parser.add_argument("--stripe-px", type=int, default=4,
                        help="stripe width in projector px (default 4 = 2.5 camera px)")
    parser.add_argument("--baseline", type=float, default=0.10, help="baseline in metres")
    parser.add_argument("--projector-offset", default="0,0,0", metavar="DX,DY,DZ",
                        help="projector offset from the baseline midpoint, metres "
                             "(e.g. 0,-0.08,0: 8 cm above the baseline)")
    parser.add_argument("--spp", type=int, default=4,
                        help="samples per pixel for the images (perfect square; default 4)")
    parser.add_argument("--blur", type=float, default=0.0,
                        help="projector defocus: Gaussian sigma in projector px (default 0)")
    parser.add_argument("--exposure", type=float, default=d.exposure,
                        help=f"DN per unit radiance (default {d.exposure:g})")
    parser.add_argument("--ambient", type=float, default=d.ambient,
                        help=f"ambient light, DN per unit albedo (default {d.ambient:g})")
    parser.add_argument("--no-noise", action="store_true", help="no photon or read noise")
    parser.add_argument("--no-cache", action="store_true", help="do not use the render cache")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def _offset(text: str) -> tuple[float, float, float]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3:
        raise ValueError(f"--projector-offset must be three comma-separated numbers in metres "
                         f"(DX,DY,DZ), got {text!r}")
    return vals


def _patterns(family: str, rig, stripe_px: int, seed: int):
    """The PatternSet --patterns names for ``rig``'s projector (None for "none")."""
    from sim.patterns import FAMILIES, pattern_set, single_shot_snb

    p = rig.projector
    if family == "none":
        return None
    if family == "single-shot":
        return single_shot_snb(width=p.width, height=p.height, stripe_px=stripe_px)
    if family not in FAMILIES:
        raise ValueError(f"unknown pattern family {family!r}; pass one of "
                         f"{', '.join(pattern_choices())}")
    return pattern_set(family, width=p.width, height=p.height, stripe_px=stripe_px, seed=seed)


def run(args) -> int:
    from dataclasses import replace

    from scenes import load_scene
    from sim.dataset import check_search_range, write_dataset
    from sim.render import RenderSettings, render_capture
    from sim.rig import Rig
    from sim.sensor import SensorModel

    if args.frames is not None and args.frames < 1:
        raise ValueError(f"--frames must be >= 1, got {args.frames}")
    rig = Rig.default(args.scale, baseline=args.baseline,
                      projector_offset=_offset(args.projector_offset))
    scene = load_scene(args.scene, frames=args.frames)
    patterns = _patterns(args.patterns, rig, args.stripe_px, args.seed)
    settings = RenderSettings(spp=args.spp, projector_blur=args.blur)
    sensor = replace(SensorModel(), exposure=args.exposure, ambient=args.ambient,
                     noise=not args.no_noise)
    progress = not args.quiet
    capture = render_capture(scene, rig, patterns, n_frames=args.frames, sensor=sensor,
                             seed=args.seed, settings=settings, cache=not args.no_cache,
                             progress=progress)
    out = write_dataset(capture, args.out, progress=progress)
    gt = capture.gt_left[0]
    print(f"{scene.name}: {capture.n_frames} frames {capture.shape[1]}x{capture.shape[0]}, "
          f"patterns {args.patterns}; GT on {gt.valid.mean():.0%} of pixels, evaluated "
          f"{gt.evaluated.mean():.0%} -> {out}", file=sys.stderr)
    notice = check_search_range(capture).notice()
    if notice:
        print(notice, file=sys.stderr)
    return 0
