"""``activestereo plot``: a metric of a sweep's rows against a parameter, or the analysis of a
shipped sweep (``--analysis claims``, ``offbaseline``, ``materials`` or ``structured-light``)."""

from __future__ import annotations

import re

from experiments.harness import sweep_rows

HELP = ("plot a metric of a sweep's rows against a parameter (lines per --hue, panels per "
        "--facet), or write a shipped sweep's analysis (--analysis)")


def add_arguments(parser):
    from experiments.paper.analyses import ANALYSES

    parser.add_argument("folder", metavar="DIR", help="the --out folder of activestereo sweep")
    parser.add_argument("--x", metavar="PARAM",
                        help="parameter on the x axis (name, or name[i] for one component of "
                             "a list: projector_offset[1])")
    parser.add_argument("--y", metavar="METRIC",
                        help="metric on the y axis: correct, coverage, bad_1_0, rms, avgerr, "
                             "... (rates are drawn in percent)")
    parser.add_argument("--hue", metavar="PARAM", help="one line per value of this parameter")
    parser.add_argument("--facet", metavar="PARAM", help="one panel per value of this parameter")
    parser.add_argument("--region", default="nonocc",
                        help="region of the metrics: nonocc, all, moving (dynamic scenes), "
                             "sideways (default: %(default)s)")
    parser.add_argument("--average", action="store_true",
                        help="average over the parameters that vary and are not on an axis "
                             "(otherwise they are refused)")
    parser.add_argument("--analysis", choices=sorted(ANALYSES),
                        help="write the analysis of a shipped sweep (a Markdown table and a "
                             "figure) instead of a line plot; --x/--y are not used")
    parser.add_argument("--png", default=None, metavar="FILE",
                        help="the line plot (default: DIR/plots/Y_REGION_vs_X[...].png)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="with --analysis: the folder of its tables and figure (default: "
                             "DIR/analysis)")


def _default_name(args) -> str:
    parts = [args.y, args.region, "vs", args.x]
    if args.hue:
        parts += ["by", args.hue]
    if args.facet:
        parts += ["per", args.facet]
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", "_".join(parts)) + ".png"


def run(args) -> int:
    from experiments.cli.common import (
        CommandError,
        input_folder,
        output_file,
        output_folder,
        reading,
        writing,
    )
    from experiments.harness import lineplot
    from experiments.paper.analyses import ANALYSES

    folder = input_folder(args.folder, "sweep")
    if args.analysis:
        if args.x or args.y or args.hue or args.facet:
            raise CommandError("--analysis writes its own tables and figure; pass --analysis "
                               "or --x/--y, not both")
        if args.png:
            raise CommandError("--png names a line plot's file; --analysis writes into the "
                               "folder --out DIR")
        out = output_folder("--out", args.out or folder / "analysis")
        with reading(folder):
            sweep_rows.read_summary(folder)
        with writing("--out", out, whole=False):
            result = ANALYSES[args.analysis](folder, out)
        print(f"{result['markdown']}\n{result['figure']}")
        return 0
    if not args.x or not args.y:
        raise CommandError("pass --x PARAM and --y METRIC (or --analysis NAME)")
    with reading(folder):
        summary = sweep_rows.read_summary(folder)
        rows = sweep_rows.read_rows(folder, keys=summary["keys"])
    if not rows:
        raise CommandError(f"{folder}: no rows yet; run the sweep (activestereo sweep CONFIG "
                           f"--out {folder}) first")
    if args.out:
        raise CommandError("--out DIR is the folder of --analysis; pass --png FILE for a line "
                           "plot")
    path = output_file("--png", args.png or folder / "plots" / _default_name(args), "plot.png")
    config = summary.get("config", {})
    grids = config.get("grid", {})
    mention = [*config.get("fixed", {}),
               *(k for g in (grids if isinstance(grids, list) else [grids]) for k in g),
               *(k for p in config.get("points", []) for k in p)]
    data = lineplot.line_series(rows, args.x, args.y, hue=args.hue, facet=args.facet,
                                region=args.region, average=args.average,
                                mention=list(dict.fromkeys(mention)))
    with writing("--png", path):
        lineplot.draw_lines(data, path, title=summary.get("name", ""))
    note = f" (mean over {', '.join(data['averaged'])})" if data["averaged"] else ""
    print(f"{path}{note}")
    return 0
