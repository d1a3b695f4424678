"""`activestereo uniqueness`: do a pattern set's window codewords repeat within a range?"""

from __future__ import annotations

import json

from experiments.cli.argument_types import non_negative_int, positive_int
from experiments.cli.patterns import add_pattern_arguments, build_patterns
from sim.patterns.uniqueness import analyze_uniqueness

HELP = "count window codewords that repeat within a disparity range (and the min distance)"


def add_arguments(parser) -> None:
    add_pattern_arguments(parser)
    parser.add_argument("--window-px", type=positive_int, default=None,
                        help="window width in projector px (default 5)")
    parser.add_argument("--range-px", type=positive_int, default=None,
                        help="search range in projector px (default 64)")
    parser.add_argument("--window-stripes", type=positive_int, default=None,
                        help="window width in stripes (switches to stripe units; default 2)")
    parser.add_argument("--range-stripes", type=positive_int, default=None,
                        help="search range in stripes (stripe units; default range-px/stripe)")
    parser.add_argument("--wt", type=positive_int, default=None,
                        help="temporal window in frames, cycling through the set "
                             "(default 3; 1 for single-shot)")
    parser.add_argument("--window-y", type=positive_int, default=None,
                        help="window rows (px units; default 1, or every band for "
                             "single-shot: 6 with --band-px 2)")
    parser.add_argument("--row", type=non_negative_int, default=0,
                        help="first image row analysed (0)")
    parser.add_argument("--print-json", action="store_true",
                        help="print the report as JSON instead of the summary lines")


def run(args) -> int:
    px = args.window_px is not None or args.range_px is not None
    stripes = args.window_stripes is not None or args.range_stripes is not None
    if px and stripes:
        raise ValueError("give the window and range either in px (--window-px/--range-px) or "
                         "in stripes (--window-stripes/--range-stripes), not both")
    ps = build_patterns(args)
    single_shot = bool(ps.params.get("single_shot"))
    w_t = args.wt if args.wt is not None else (1 if single_shot else 3)
    n_bits = ps.params.get("n_bits", 1)
    window_y = args.window_y if args.window_y is not None else (
        n_bits * ps.params["band_px"] if single_shot else 1)
    if stripes:
        unit = "stripe"
        window = 2 if args.window_stripes is None else args.window_stripes
        search = args.range_stripes if args.range_stripes is not None else max(
            1, 64 // ps.stripe_px)
    else:
        unit = "px"
        window = 5 if args.window_px is None else args.window_px
        search = 64 if args.range_px is None else args.range_px
    rep = analyze_uniqueness(ps, window_x=window, w_t=w_t, search_range=search, unit=unit,
                             window_y=window_y, row=args.row)
    if args.print_json:
        d = rep.to_dict()
        d.update(family=ps.family, params=ps.params)
        print(json.dumps(d, indent=2, sort_keys=True))
        return 0
    period = ps.params.get("period_stripes")
    tiling = (f"period {period} stripes ({period * ps.stripe_px} px)" if period
              else f"{ps.n_stripes} stripes, no repeating period")
    print(f"{ps.family}: {ps.n_frames} frame(s), stripe {ps.stripe_px} px, {tiling}")
    ywin = f" x {rep.window_y} rows" if unit == "px" else ""
    print(f"window {rep.window_x} {unit}{ywin} x {rep.w_t} frame(s), shifts 1..{search} {unit}, "
          f"{rep.n_positions} positions")
    verdict = "unique" if rep.unique else "NOT unique"
    print(f"{verdict}: {rep.n_repeating} position(s) repeat within range "
          f"({rep.n_repeat_pairs} equal pairs; worst start frame; per start frame "
          f"{list(rep.repeating_per_phase)})")
    if rep.first_repeat is not None:
        t0, x, d = rep.first_repeat
        print(f"first repeat: start frame {t0}, x = {x} {unit} equals x + {d}")
    if rep.min_distance is None:
        print("no distinct codewords within range")
    else:
        print(f"min distance between distinct codewords within range: {rep.min_distance:g} "
              f"(at shift {rep.min_distance_shift} {unit})")
    return 0
