"""``activestereo reproduce``: the paper's pattern comparison (Table I, Figs. 1, 7, 8, 9)."""

from __future__ import annotations

import sys

from experiments.cli.argument_types import (
    integer_list,
    positive_int,
    positive_number,
    range_text,
    seed,
)
from experiments.cli.optics_options import add_optics_options, optics_from_args

HELP = "reproduce the paper's pattern comparison (Table I, Figs. 1/7/8/9) into a folder"

# Bytes per camera pixel and stop-motion frame that the dynamic stage holds at once: both
# views' sensor images, radiance, albedo and ground truth (84), their float copies, one
# space-time disparity sequence and the stacked maps, GT and masks it scores (measured: 114
# at scale 0.25 with 13 and 26 frames).
DYNAMIC_BYTES_PER_PIXEL_FRAME = 120


def _smallest_max_wt() -> tuple[int, dict[str, tuple[int, ...]]]:
    """(the largest w_t the report reads, {what: the w_t values it reads})."""
    from experiments.paper.claims import required_wt_values

    needs = required_wt_values()
    return max(max(ws) for ws in needs.values()), needs


def add_arguments(parser):
    smallest, needs = _smallest_max_wt()
    parser.add_argument("--out", default="results/paper", metavar="DIR",
                        help="output folder (default: %(default)s)")
    parser.add_argument("--scale", type=positive_number, default=1.0,
                        help="rig resolution factor: 1.0 = 640x480 cameras (default)")
    parser.add_argument("--trials", type=positive_int, default=20,
                        help="noise trials for the per-pixel stddev, at least 2 (default: "
                             "%(default)s)")
    parser.add_argument("--frames", type=positive_int, default=13,
                        help="stop-motion frames rendered of the dynamic scene, at least the "
                             "largest --wt: frames from max(wt) - 1 on are scored (default: "
                             "%(default)s)")
    parser.add_argument("--wt", type=integer_list(1), default=tuple(range(1, smallest + 1)),
                        metavar="LIST",
                        help=f"the temporal windows w_t of Table I, in frames, as a list or "
                             f"range (default 1-{smallest}); they must hold "
                             f"{', '.join(sorted({str(w) for ws in needs.values() for w in ws}))}"
                             f", the w_t that {' and '.join(needs)} read")
    parser.add_argument("--scene", default="table", help="static scene (default: %(default)s)")
    parser.add_argument("--dynamic-scene", default="table-moving",
                        help="dynamic scene, one that moves (default: %(default)s)")
    parser.add_argument("--stripe-px", type=positive_int, default=None,
                        help="stripe width in projector px (default 4 per 1024 projector px, "
                             "scaled with --scale, as a point's; the claims sweep found the "
                             "claims stable from 3 px at scale 0.5 to 1, from 4 at 0.25)")
    parser.add_argument("--seed", type=seed, default=0,
                        help="seed of every random choice, >= 0 (default: %(default)s)")
    parser.add_argument("--no-cache", action="store_true",
                        help="render everything, without reading or writing the render cache")
    parser.add_argument("--no-sharp-comparison", action="store_true",
                        help="with thin-lens optics (the default), skip the second run with "
                             "sharp optics into OUT/sharp/ that the report compares the claims "
                             "and Table I with (--optics sharp runs only the sharp "
                             "reproduction)")
    add_optics_options(parser)


def check_options(args) -> None:
    """The numeric options against what the run needs; ValueError (one line) naming the
    option, the reason and the value to pass."""
    from experiments.paper.config import MIN_TRIALS, min_dynamic_frames
    from experiments.paper.reproduce import first_scored_frame

    smallest, needs = _smallest_max_wt()
    _check_dynamic_memory(args.scale, f"--scale {args.scale:g}",
                          min_dynamic_frames(range(1, smallest + 1)), "pass a smaller --scale")
    wt = tuple(args.wt)
    short = [what for what, ws in needs.items() if not set(ws) <= set(wt)]
    if short:
        verb = "needs" if len(short) == 1 else "need"
        wanted = sorted({w for what in short for w in needs[what]})
        raise ValueError(f"--wt {range_text(wt)} lacks w_t = "
                         f"{', '.join(str(w) for w in wanted if w not in wt)}: "
                         f"{' and '.join(short)} {verb} w_t = "
                         f"{', '.join(map(str, wanted))}; pass --wt 1-{smallest} or more")
    if args.trials < MIN_TRIALS:
        raise ValueError(f"--trials {args.trials} is too few: the per-pixel stddev needs at "
                         f"least {MIN_TRIALS} noise trials; pass --trials {MIN_TRIALS} or more")
    fewest = min_dynamic_frames(wt)
    _check_dynamic_memory(args.scale, f"--wt {range_text(wt)}", fewest,
                          f"pass smaller windows (--wt 1-{smallest}) or a smaller --scale")
    if args.frames < fewest:
        raise ValueError(f"--frames {args.frames} is too few for --wt {range_text(wt)}: the "
                         f"dynamic scores start at frame {first_scored_frame(wt)}, the "
                         f"first with a full {max(wt)}-frame window behind it; pass "
                         f"--frames {fewest} or more")
    _check_dynamic_memory(args.scale, f"--frames {args.frames}", args.frames,
                          f"pass fewer --frames (at least {fewest}) or a smaller --scale")
    trials_note = trials_time_note(args.trials, args.scale, wt,
                                   twin=not args.no_sharp_comparison)
    if trials_note:
        print(trials_note, file=sys.stderr)


#: Seconds one noise trial of one pattern's static stage takes at 640 x 480, 64 disparities,
#: w_t 1-7 (28 frames of windows), measured on the project's 2-core machine (20 trials in
#: 7.6-9.8 s a pattern, render included)
TRIAL_S = 0.45
#: Trials whose estimated time passes this many seconds get a note before any work
TRIALS_NOTE_S = 600.0


def trials_time_note(trials: int, scale: float, wt, *, twin: bool) -> str | None:
    """A one-line note (or None) estimating the time of the static stages' ``trials`` noise
    trials at ``scale`` and windows ``wt`` (three patterns; twice with the sharp twin) when it
    passes :data:`TRIALS_NOTE_S`: the cost grows with pixels, disparities and frames matched."""
    from sim.geometry import Rig

    rig = Rig.default(scale)
    per_trial = (TRIAL_S * rig.left.width * rig.left.height / (640 * 480)
                 * rig.ndisp / 64 * sum(wt) / 28)
    total = trials * 3 * per_trial * (2 if twin else 1)
    if total <= TRIALS_NOTE_S:
        return None
    if total < 3600:
        span = f"{total / 60:.0f} min"
    elif total < 2 * 86400:
        span = f"{total / 3600:.1f} h"
    else:
        span = f"{total / 86400:.1f} days"
    return (f"note: --trials {trials}: the noise trials alone take about {span} on a 2-core "
            f"machine ({per_trial:.2g} s a trial per pattern at {rig.left.width}x"
            f"{rig.left.height}{', and again for the sharp twin' if twin else ''}); the "
            f"default is 20, and a bar shows the progress")


def _check_dynamic_memory(scale: float, setting: str, frames: int, remedy: str) -> None:
    """ValueError naming ``setting`` ("--frames 100000") when the dynamic stage's ``frames``
    stop-motion frames at ``scale`` would need more memory than one operation may take
    (:mod:`scenes.limits`); ``remedy``: what to pass instead."""
    from scenes.limits import check_memory, format_gib
    from sim.geometry import Rig

    try:
        rig = Rig.default(scale)
    except ValueError as exc:
        raise ValueError(f"--scale {scale:g}: {exc}") from None
    w, h = rig.left.width, rig.left.height
    per_frame = DYNAMIC_BYTES_PER_PIXEL_FRAME * w * h
    each = (f"{per_frame / 2**20:.1f} MiB" if per_frame < 2**30 else format_gib(per_frame))
    check_memory(per_frame * frames, f"{setting}: the dynamic stage's {frames} frames of "
                 f"{w}x{h} (about {each} each)", remedy)


def run(args) -> int:
    from experiments.cli.common import (
        ENVIRONMENT,
        INTERRUPTED,
        CommandError,
        output_folder,
        writing,
    )
    from experiments.paper.config import InputError
    from experiments.paper.report import claims_markdown, table1_markdown
    from experiments.paper.reproduce import ReproduceConfig, ReproduceIncomplete, reproduce

    output_folder("--out", args.out)
    check_options(args)
    optics, _ = optics_from_args(args)
    config = ReproduceConfig(out=args.out, scale=args.scale, trials=args.trials,
                             frames=args.frames, wt=tuple(args.wt), scene=args.scene,
                             dynamic_scene=args.dynamic_scene, seed=args.seed,
                             stripe_px=args.stripe_px,
                             cache=not args.no_cache, optics=optics,
                             sharp_comparison=not args.no_sharp_comparison)
    try:
        with writing("--out", args.out):
            result = reproduce(config)
    except InputError as exc:  # a field of the config is the option of the same name
        option = "--" + exc.field.replace("_", "-") if hasattr(args, exc.field) else exc.field
        raise ValueError(f"{option} {getattr(config, exc.field)}: {exc.problem}") from None
    except ReproduceIncomplete as exc:
        raise CommandError(str(exc), ENVIRONMENT) from None
    except KeyboardInterrupt:
        raise CommandError("interrupted; no file was left half-written, and a rerun reuses the "
                           "stages that finished", INTERRUPTED) from None
    setup = result["setup"]
    print(table1_markdown(result["table"]))
    print(claims_markdown(result["claims"]))
    print(f"stripes: {setup['stripe_px']} projector px = {setup['stripe_camera_px']:.3g} camera "
          "px wide")
    if setup["warning"]:
        print(f"WARNING: {setup['warning']}")
    print(f"report: {args.out}/report.html  ({result['elapsed_s']:.1f} s)")
    return 0
