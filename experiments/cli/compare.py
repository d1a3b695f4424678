"""`activestereo compare`: compare two bench results; exit status 1 on a regression."""

from __future__ import annotations

HELP = "compare two bench results: every change, exit status 1 on a regression"

REGRESSION = 1  # the exit status of a regression (0: none; 2: bad input)


def add_arguments(parser):
    from experiments.cli.argument_types import non_negative_int

    parser.add_argument("new", help="results JSON of the run to check (activestereo bench)")
    parser.add_argument("baseline", help="results JSON to compare against")
    parser.add_argument("--tolerances", default=None, metavar="FILE",
                        help="YAML/JSON with accuracy: {metric: absolute tolerance}, speed: "
                             "{ratio: relative tolerance, references: [...]}, regions: [...] "
                             "(defaults: docs/benchmarks.md)")
    parser.add_argument("--markdown", default=None, metavar="FILE",
                        help="also write the report as Markdown (for a pull request) here")
    parser.add_argument("--recheck", type=non_negative_int, default=0, metavar="N",
                        help="re-time the cases with a speed verdict N times (this checkout "
                             "runs NEW's suite again, those cases only) and drop a verdict "
                             "that a re-timing measures otherwise: a machine busy for a "
                             "moment slows one run, a real change every run (default 0)")
    parser.add_argument("--all", action="store_true",
                        help="list every compared number, not only those that changed")


def run(args) -> int:
    from experiments.cli.common import input_file, output_file, writing
    from experiments.harness import compare as cmp
    from sim.io import atomic_write_text

    new_path = input_file(args.new, "results JSON")
    base_path = input_file(args.baseline, "baseline results JSON")
    if args.markdown:
        output_file("--markdown", args.markdown, "compare.md")
    tol = cmp.load_tolerances(args.tolerances and input_file(args.tolerances, "tolerances"))
    new, base = cmp.load_results(new_path), cmp.load_results(base_path)
    changes = cmp.compare(new, base, tol)
    cases = cmp.called_cases(changes)
    if args.recheck and cases:
        import sys

        from experiments.harness.bench import retime

        rechecks = []
        for i in range(args.recheck):
            print(f"[compare] speed verdicts in {len(cases)} case(s) ({', '.join(cases)}): "
                  f"re-timing them ({i + 1}/{args.recheck})", file=sys.stderr, flush=True)
            rechecks.append(cmp.compare(retime(new, cases), base, tol))
        changes = cmp.confirm(changes, rechecks)
    print(cmp.changes_text(changes, everything=args.all), end="")
    if new.get("machine", {}).get("cores") != base.get("machine", {}).get("cores"):
        print(f"note: speed not compared: {new.get('machine', {}).get('cores')} cores against "
              f"{base.get('machine', {}).get('cores')} in the baseline")
    elif not any(c.kind == "speed" and c.verdict != "not compared" for c in changes):
        untimed = [name for name, record in ((args.new, new), (args.baseline, base))
                   if not any(r.get("timing") for r in record["results"])]
        print("note: speed not compared: " + (f"no timings in {' and '.join(untimed)}"
                                               if untimed else "no timing in common"))
    if args.markdown:
        with writing("--markdown", args.markdown):
            atomic_write_text(args.markdown, cmp.changes_markdown(
                changes, new_name=new_path.name, base_name=base_path.name,
                everything=args.all))
        print(f"wrote {args.markdown}")
    return REGRESSION if any(c.regression for c in changes) else 0
