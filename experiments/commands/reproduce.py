"""``activestereo reproduce``: the paper's pattern comparison (Table I, Figs. 1, 7, 8, 9)."""

from __future__ import annotations

import sys

HELP = "reproduce the paper's pattern comparison (Table I, Figs. 1/7/8/9) into a folder"

# ReproduceConfig field -> the option that sets it (for the messages of bad settings)
OPTION_OF_FIELD = {"out": "--out", "scale": "--scale", "scene_static": "--scene",
                   "scene_dynamic": "--dynamic-scene", "trials": "--trials",
                   "dynamic_frames": "--frames", "seed": "--seed"}


def _smallest_max_wt() -> tuple[int, dict[str, tuple[int, ...]]]:
    """(the smallest --max-wt the report can use, {what: the w_t values it reads})."""
    from experiments.report import required_wt_values

    needs = required_wt_values()
    return max(max(ws) for ws in needs.values()), needs


def add_arguments(parser):
    smallest, needs = _smallest_max_wt()
    parser.add_argument("--out", default="results/paper",
                        help="output folder (default: %(default)s)")
    parser.add_argument("--scale", type=float, default=1.0,
                        help="rig resolution factor: 1.0 = 640x480 cameras (default)")
    parser.add_argument("--trials", type=int, default=20,
                        help="noise trials for the per-pixel stddev, at least 2 (default: "
                             "%(default)s)")
    parser.add_argument("--frames", type=int, default=13,
                        help="stop-motion frames of the dynamic scene, at least --max-wt: "
                             "frames from --max-wt - 1 on are scored (default: %(default)s)")
    parser.add_argument("--max-wt", type=int, default=smallest,
                        help=f"largest temporal window w_t of Table I, in frames; at least "
                             f"{smallest}, the largest w_t that {' and '.join(needs)} read "
                             "(default: %(default)s)")
    parser.add_argument("--scene", default="table", help="static scene (default: %(default)s)")
    parser.add_argument("--dynamic-scene", default="table-moving",
                        help="dynamic scene, one that moves (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of every random choice, >= 0 (default: %(default)s)")


def check_options(args) -> None:
    """The numeric options against what the run needs; ValueError (one line) naming the
    option, the reason and the value to pass."""
    from experiments.reproduce import MIN_TRIALS, first_scored_frame, min_dynamic_frames

    smallest, needs = _smallest_max_wt()
    if args.max_wt < smallest:
        short = [what for what, ws in needs.items() if max(ws) > args.max_wt]
        verb = "needs" if len(short) == 1 else "need"
        upto = max(max(needs[what]) for what in short)
        raise ValueError(f"--max-wt {args.max_wt} is too small: {' and '.join(short)} {verb} "
                         f"w_t up to {upto}; pass --max-wt {smallest} or more")
    if args.trials < MIN_TRIALS:
        raise ValueError(f"--trials {args.trials} is too few: the per-pixel stddev needs at "
                         f"least {MIN_TRIALS} noise trials; pass --trials {MIN_TRIALS} or more")
    wt_values = range(1, args.max_wt + 1)
    fewest = min_dynamic_frames(wt_values)
    if args.frames < fewest:
        raise ValueError(f"--frames {args.frames} is too few for --max-wt {args.max_wt}: the "
                         f"dynamic scores start at frame {first_scored_frame(wt_values)}, the "
                         f"first with a full {args.max_wt}-frame window behind it; pass "
                         f"--frames {fewest} or more")
    if args.seed < 0:
        raise ValueError(f"--seed {args.seed} is negative; pass an integer >= 0")


def run(args) -> int:
    from experiments.report import claims_markdown, table1_markdown
    from experiments.reproduce import (
        InputError,
        ReproduceConfig,
        ReproduceIncomplete,
        reproduce,
    )

    check_options(args)
    config = ReproduceConfig(out=args.out, scale=args.scale, trials=args.trials,
                             dynamic_frames=args.frames,
                             wt_values=tuple(range(1, args.max_wt + 1)),
                             scene_static=args.scene, scene_dynamic=args.dynamic_scene,
                             seed=args.seed)
    try:
        result = reproduce(config)
    except InputError as exc:
        option = OPTION_OF_FIELD.get(exc.field, exc.field)
        raise ValueError(f"{option} {getattr(config, exc.field)}: {exc.problem}") from None
    except ReproduceIncomplete as exc:
        print(f"activestereo reproduce: error: {exc}", file=sys.stderr)
        return 130 if exc.interrupted else 1
    print(table1_markdown(result["table"]))
    print(claims_markdown(result["claims"]))
    print(f"report: {args.out}/report.html  ({result['elapsed_s']:.1f} s)")
    return 0
