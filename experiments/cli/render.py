"""`activestereo render`: render a scene under a pattern set into a dataset folder."""

from __future__ import annotations

import argparse
import math
import sys

from experiments.cli.argument_types import (
    non_negative_int,
    non_negative_number,
    number,
    number_list,
    positive_int,
    positive_number,
    seed,
)
from experiments.cli.optics_options import add_optics_options, optics_from_args
from experiments.cli.vocabulary import deprecated

HELP = "render a scene under a projector pattern set: dataset folder with exact ground truth"


def pattern_help() -> str:
    """The help of --pattern: every registered family (sim.patterns.FAMILIES)."""
    from sim.patterns import FAMILIES

    def note(f):
        if f.kind == "off":
            return " (the projector off: passive stereo)"
        return " (one image)" if f.default_planes == 1 else ""

    return ("pattern family: " + ", ".join(f"{f.name}{note(f)}" for f in FAMILIES.values())
            + " (default parameters; a family's own options below); or file:PATH, images "
            "from a file (a grey 8- or 16-bit PNG, a folder of them, a .npy stack; "
            "docs/patterns.md)")


def add_arguments(parser):
    from sim.sensor import SensorModel

    d = SensorModel()
    parser.add_argument("scene", help="built-in scene name (wall, slanted, table, hand, "
                        "table-moving, ...) or a YAML scene file")
    parser.add_argument("--pattern", default=None, metavar="FAMILY", type=pattern_name,
                        help=pattern_help() + "; required unless --rig is a preset, whose "
                        "pattern it replaces")
    parser.add_argument("--frames", type=positive_int, default=None, metavar="N",
                        help="number of frames (default: the scene's frames if it moves, else "
                             "one per pattern); frame f shows pattern f %% T")
    parser.add_argument("--seed", type=seed, default=0, help="seed of the sensor noise and of "
                        "random patterns (default 0)")
    parser.add_argument("--rig", default=None, metavar="RIG.yaml|preset:NAME",
                        help="a rig file (OpenCV YAML, docs/rig.md 'Rig files': verged, "
                             "distorted cameras, any projector pose), or a sensor preset "
                             "(preset:NAME or preset:FILE.yaml: rig, dot pattern, lenses and "
                             "sensor of a depth camera; activestereo presets lists them), "
                             "instead of the default rig; --scale, --baseline and "
                             "--projector-offset then do not apply")
    parser.add_argument("--scale", type=positive_number, default=None, metavar="F",
                        help="scale every resolution and focal length of the default rig "
                             "(default 1 = 640x480 cameras, 1024x768 projector)")
    parser.add_argument("--out", required=True, metavar="DIR", help="dataset folder to write")
    parser.add_argument("--stripe-px", type=positive_int, default=None,
                        help="stripe width in projector px (default 4 at a 1024-px-wide "
                             "projector, scaled with its width, as a point's: 2 at --scale "
                             "0.5, 5 on the d435-like preset)")
    parser.add_argument("--resample-pattern", action="store_true",
                        help="--pattern file:PATH: resample images of another size than the "
                             "projector's (binary ones nearest-neighbour, grey ones by area "
                             "or bilinear), with a notice; without it they are refused")
    parser.add_argument("--band-px", type=positive_int, default=None,
                        help="single-shot: band height per bit in projector px (default 2 at a "
                             "1024-px-wide projector, scaled with its width, as a point's)")
    add_family_options(parser)
    parser.add_argument("--baseline", default=None,
                        type=number(minimum=0, maximum=100, exclusive_minimum=True,
                                    unit="metres"),
                        help="baseline in metres (default 0.1)")
    parser.add_argument("--projector-offset", default=None, metavar="DX,DY,DZ",
                        type=number_list(3, example="0,-0.08,0", unit="metres",
                                         minimum=-100, maximum=100),
                        help="projector offset from the baseline midpoint, metres "
                             "(e.g. 0,-0.08,0: 8 cm above the baseline)")
    parser.add_argument("--projector-roll-deg", type=float_degrees, default=None, metavar="DEG",
                        help="turn the projector about its optical axis by DEG degrees "
                             "(default 0)")
    parser.add_argument("--spp", type=perfect_square, default=4,
                        help="samples per pixel for the images (perfect square; default 4; "
                             "--transport path takes at least --path-spp, up to 256, each "
                             "jittered in its cell)")
    parser.add_argument("--blur", type=non_negative_number, default=None,
                        help=argparse.SUPPRESS)  # deprecated: --projector-psf
    parser.add_argument("--transport", choices=("direct", "path"), default=None,
                        help="light transport: direct (one bounce, exact, matte scenes) or path "
                             "(global illumination: interreflections, gloss, glass; Monte Carlo "
                             "seeded by --seed). Default: direct, or path for a scene with "
                             "non-diffuse materials (with a notice)")
    parser.add_argument("--max-depth", type=positive_int, default=None, metavar="N",
                        help="--transport path: longest path in segments, 2 = direct light only "
                             "(default 5: up to three interreflections)")
    parser.add_argument("--path-spp", type=positive_int, default=None, metavar="N",
                        help="--transport path: Monte Carlo paths per pixel of the "
                             "path-traced term (default 64; noise falls as 1/sqrt(N))")
    parser.add_argument("--caustic-paths", type=non_negative_int, default=None, metavar="N",
                        help="--transport path: light paths per projector pixel of the caustic "
                             "term, the projector's light through glass or off a mirror "
                             "(default 64; 0 = none)")
    add_optics_options(parser, sharp_psf=True)
    parser.add_argument("--exposure", type=positive_number, default=None,
                        help=f"DN per unit radiance (default {d.exposure:g}, or the preset's)")
    parser.add_argument("--ambient", type=non_negative_number, default=None,
                        help=f"ambient light (room light, sunlight) on top of the projector's, "
                             f"DN per unit albedo (default {d.ambient:g}, or the preset's)")
    parser.add_argument("--no-noise", action="store_true", help="no photon or read noise")
    parser.add_argument("--no-cache", action="store_true", help="do not use the render cache")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def perfect_square(text: str) -> int:
    """--spp: a perfect square >= 1 (the sampler's strata form a square grid)."""
    try:
        value = int(text.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a perfect square >= 1 (1, 4, 9, 16, ...), "
                                         f"got {text!r}") from None
    if value < 1 or math.isqrt(value) ** 2 != value:
        raise argparse.ArgumentTypeError(f"must be a perfect square >= 1 (1, 4, 9, 16, ...), "
                                         f"got {value}")
    return value


def float_degrees(text: str) -> float:
    """--projector-roll-deg: a finite angle in degrees."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and -360 <= value <= 360):
        raise argparse.ArgumentTypeError(f"must be an angle in degrees, -360 to 360, got "
                                         f"{text!r}")
    return value


#: family parameters that render sets with options of its own (--band-px, --seed)
_OWN_OPTIONS = ("band_px", "seed")


def add_family_options(parser) -> None:
    """One option per registered family parameter (``--steps``, ``--rows``, ``--planes``, ...;
    default: the family's), as ``activestereo patterns`` has them."""
    from experiments.cli.argument_types import integer
    from experiments.cli.patterns import _parameter_help, family_parameters

    for name, uses in family_parameters().items():
        if name in _OWN_OPTIONS:
            continue
        flag = uses[0][1].cli_flag
        minimum = min(p.minimum for _, p in uses)
        parser.add_argument(flag, dest=name, type=integer(minimum=minimum), default=None,
                            metavar=flag[2:].replace("-", "_").upper(),
                            help=_parameter_help(uses))


def pattern_name(text: str) -> str:
    """--pattern: a registered family or file:PATH (argparse type)."""
    from sim.patterns import FAMILIES
    from sim.patterns.files import is_pattern_file

    if text in FAMILIES or (is_pattern_file(text) and len(text) > len("file:")):
        return text
    raise argparse.ArgumentTypeError(f"unknown pattern {text!r}; pass one of "
                                     f"{', '.join(FAMILIES)} or file:PATH (a grey PNG, a folder "
                                     "of them or a .npy stack)")


def family_options(args, pattern: str) -> dict:
    """The family parameters given on the command line, checked against ``pattern``."""
    from experiments.cli.patterns import given_family_options
    from sim.patterns.files import is_pattern_file

    family = None if is_pattern_file(pattern) else pattern
    return given_family_options(args, family, skip=_OWN_OPTIONS)


def _patterns(args, rig, preset):
    """The PatternSet of --pattern for ``rig``'s projector (None for "none"); without
    --pattern the preset's family, its parameters under those given on the command line."""
    from experiments.cli.common import CommandError
    from experiments.harness.point import patterns_for_rig
    from sim.patterns.files import is_pattern_file

    pattern, options = args.pattern, {}
    if pattern is None and preset is None:
        raise CommandError("--pattern is missing; pass a pattern family (activestereo "
                           "patterns --list), file:PATH, or --rig preset:NAME, whose pattern "
                           "is used")
    pattern = pattern or preset.pattern
    if preset is not None and pattern == preset.pattern:  # the preset's, under the options
        options = dict(preset.pattern_options)
    options.update(family_options(args, pattern))
    from sim.patterns import FAMILIES

    family = FAMILIES.get(pattern)
    ignores_stripes = family is None or family.name in ("dots", "none")
    for option, value, applies in (
            ("--stripe-px", args.stripe_px, not ignores_stripes),
            ("--band-px", args.band_px, family is not None
             and "band_px" in family.parameter_names)):
        if value is not None and not applies:
            raise CommandError(f"{option} does not apply to pattern {pattern} (it has no "
                               f"{option[2:-3]}s); drop {option}")
    if args.resample_pattern:
        if not is_pattern_file(pattern):
            raise CommandError(f"--resample-pattern resamples pattern files; pattern {pattern} "
                               "is drawn at the projector's size: drop it")
        options["resample"] = True
    return pattern, patterns_for_rig(pattern, rig, stripe_px=args.stripe_px,
                                     band_px=args.band_px, seed=args.seed, options=options)


def _rig(args):
    """(rig, preset): the rig of --rig (a rig file, or a preset and its rig), else the default
    rig of --scale, --baseline and --projector-offset (preset None)."""
    from experiments.cli.common import CommandError, input_file, reading
    from experiments.harness.point_devices import load_checked_preset
    from sim.geometry import Rig
    from sim.presets import is_preset

    if args.rig is None:
        return Rig.default(1.0 if args.scale is None else args.scale,
                           baseline=0.10 if args.baseline is None else args.baseline,
                           projector_offset=args.projector_offset or (0.0, 0.0, 0.0),
                           projector_roll_deg=args.projector_roll_deg or 0.0), None
    given = [name for name, value in (("--scale", args.scale), ("--baseline", args.baseline),
                                      ("--projector-offset", args.projector_offset),
                                      ("--projector-roll-deg", args.projector_roll_deg))
             if value is not None]
    if given:
        them = "it" if len(given) == 1 else "them"
        raise CommandError(f"--rig {args.rig} fixes the rig, so {' and '.join(given)} cannot "
                           f"change it; drop {them}, or edit the rig file")
    if is_preset(args.rig):
        try:
            preset = load_checked_preset(args.rig)
        except ValueError as exc:
            raise CommandError(f"--rig: {exc}") from None
        return preset.rig, preset
    path = input_file(args.rig, "rig YAML")
    with reading(path, option="--rig"):
        return Rig.from_opencv_yaml(path), None


def _settings(args, scene, settings_type, preset=None):
    """RenderSettings of --spp, --blur and the transport options for ``scene``: --transport
    as given, else 'path' (with a one-line notice) for a scene with non-diffuse materials."""
    from experiments.cli.common import CommandError

    transport = args.transport
    if transport is None and not scene.is_matte:
        transport = "path"
        odd = ", ".join(f"{o.name} ({o.material.type})" for o in scene.objects if not o.is_matte)
        print(f"note: scene {scene.name!r} has non-diffuse materials ({odd}), which the direct "
              f"transport cannot render: rendering with --transport path; pass --transport to "
              f"choose", file=sys.stderr)
    if transport != "path":
        given = [o for o, v in (("--max-depth", args.max_depth), ("--path-spp", args.path_spp),
                                ("--caustic-paths", args.caustic_paths)) if v is not None]
        if given:
            verb, them = ("apply", "them") if len(given) > 1 else ("applies", "it")
            raise CommandError(f"{' and '.join(given)} {verb} to --transport path only; add "
                               f"--transport path or drop {them}")
        return settings_type(spp=args.spp, **_optics(args, preset))
    extra = {"max_depth": args.max_depth, "path_spp": args.path_spp,
             "caustic_paths": args.caustic_paths}
    try:
        return settings_type(spp=args.spp, transport="path",
                             path_seed=args.seed % 2**32, **_optics(args, preset),
                             **{k: v for k, v in extra.items() if v is not None})
    except ValueError as exc:
        option = {"max_depth": "--max-depth", "path_spp": "--path-spp",
                  "caustic_paths": "--caustic-paths"}
        text = str(exc)
        for field, flag in option.items():
            text = text.replace(f"RenderSettings.{field}", flag)
        raise CommandError(text) from None


def _optics(args, preset=None) -> dict:
    """RenderSettings keywords of the optics options: ``optics`` (Optics, or None for
    --optics sharp) and ``projector_blur`` (the PSF of a sharp projector, projector px; the
    deprecated --blur, which with thin-lens optics blurs a second time)."""
    from experiments.cli.common import CommandError

    try:
        base = None if preset is None else (preset.optics or "sharp")
        optics, blur = optics_from_args(args, sharp_psf=True, base=base)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    if args.blur is not None:
        if args.projector_psf is not None:
            raise CommandError("--blur and --projector-psf both blur the projector; pass "
                               "--projector-psf alone")
        deprecated("render", "--blur", "--projector-psf (with --optics thin-lens, --blur "
                   "blurs on top of the lens's PSF)")
        blur = args.blur
    return {"optics": optics, "projector_blur": blur}


def run(args) -> int:
    from dataclasses import replace

    from experiments.cli.common import output_folder, writing
    from experiments.harness.point_devices import device_sensor
    from scenes import load_scene
    from sim.dataset import check_search_range, write_dataset
    from sim.dataset.writer import check_replaceable
    from sim.render import RenderSettings, render_capture

    out = output_folder("--out", args.out)
    check_replaceable(out)  # before the render: a folder of other files is not replaced
    rig, preset = _rig(args)
    scene = load_scene(args.scene, frames=args.frames)
    pattern, patterns = _patterns(args, rig, preset)
    settings = _settings(args, scene, RenderSettings, preset)
    sensor = device_sensor(preset, noise=not args.no_noise, ambient=args.ambient,
                           exposure=args.exposure)
    progress = not args.quiet
    capture = render_capture(scene, rig, patterns, n_frames=args.frames, sensor=sensor,
                             seed=args.seed, settings=settings, cache=not args.no_cache,
                             progress=progress)
    if preset is not None:
        capture = replace(capture, meta={**capture.meta, "preset": preset.to_dict()})
    # one unit (a temporary sibling folder renamed into place): nothing half-written is left
    with writing("--out", out):
        out = write_dataset(capture, out, progress=progress)
    gt = capture.gt_left[0]
    print(f"{scene.name}: {capture.n_frames} frames {capture.shape[1]}x{capture.shape[0]}, "
          f"pattern {pattern}; GT on {gt.valid.mean():.0%} of pixels, evaluated "
          f"{gt.evaluated.mean():.0%} -> {out}", file=sys.stderr)
    if gt.valid.any() and not gt.evaluated.any():
        print("warning: no pixel is evaluated: none is seen by both cameras and lit by the "
              "projector within the search range (a baseline or projector offset too large "
              "for the scene, or the scene outside the views); the dataset has nothing to "
              "score", file=sys.stderr)
    source = patterns.params.get("resampled_from") if patterns is not None else None
    if source:
        print(f"note: the pattern images are {source[0]}x{source[1]} px, the projector "
              f"{rig.projector.width}x{rig.projector.height}: resampled "
              f"({patterns.params['resample']}); capture.json records it", file=sys.stderr)
    notice = check_search_range(capture).notice()
    if notice:
        print(notice, file=sys.stderr)
    if not rig.is_rectified:
        print("note: the rig is not rectified (verged, distorted or offset cameras): the images "
              "and disp0GT are in the raw pixel grids, disp0GT = x_left - x_right of the raw "
              "projections, whose rows differ; rectify before matching (activestereo "
              "pipeline, docs/rig.md)", file=sys.stderr)
    return 0
