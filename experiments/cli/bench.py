"""`activestereo bench`: run a benchmark suite of any kind (engines, stereo, render, path, sweep)
to one results JSON schema."""

from __future__ import annotations

import sys

HELP = ("run a benchmark suite (engines, stereo, render, path or sweep): time it against its "
        "references, score what it measures (JSON results)")


def add_arguments(parser):
    from experiments.harness.bench import suite_names

    parser.add_argument("suite", nargs="?", default=None,
                        help=f"a shipped suite ({', '.join(suite_names())}) or a suite YAML "
                             "file (a point file with kind, repeats and settings: "
                             "docs/benchmarks.md)")
    parser.add_argument("--json", default=None, metavar="FILE",
                        help="the results JSON to write (atomically); compare two with "
                             "activestereo compare")
    parser.add_argument("--markdown", default=None, metavar="FILE",
                        help="also write the summary table as Markdown here")
    parser.add_argument("--history", default=None, metavar="FILE.jsonl",
                        help="append this run's headline numbers to a JSONL history and plot "
                             "it over the commits (FILE.png beside it)")
    parser.add_argument("--list", action="store_true",
                        help="list the shipped suites with their kind and exit")
    parser.add_argument("--no-cache", action="store_true", help="do not use the render cache")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")


def run(args) -> int:
    from pathlib import Path

    from experiments.cli.common import output_file, writing
    from experiments.harness import bench
    from sim.io import atomic_write_text, write_json

    if args.list:
        from experiments.harness.benchmarks import kind_module

        for name in bench.suite_names():
            try:
                suite = bench.load_suite(name)
            except ValueError as exc:  # a suite whose data needs an optional package
                print(f"{name}: not available here: {' '.join(str(exc).split())}")
                continue
            what = kind_module(suite["kind"]).describe(suite)
            print(f"{name} (kind {suite['kind']}): {what}; {suite['description'].strip()}")
        return 0
    if args.suite is None:
        raise ValueError("pass a suite: one of " + ", ".join(bench.suite_names())
                         + " or a YAML file (or --list)")
    if args.json is None:
        raise ValueError("pass --json FILE for the results")
    output_file("--json", args.json, "results.json")
    if args.markdown:
        output_file("--markdown", args.markdown, "results.md")
    if args.history:
        output_file("--history", args.history, "history.jsonl")
    suite = bench.load_suite(args.suite)  # every point checked before any work
    log = (lambda *a, **k: None) if args.quiet else (
        lambda text: print(text, file=sys.stderr, flush=True))
    record = bench.run_suite(suite, cache=not args.no_cache, progress=not args.quiet, log=log)
    with writing("--json", args.json):
        write_json(args.json, record)
    table = bench.summary_markdown(record)
    print(table, end="")
    print(f"wrote {args.json} ({record['elapsed_s']:.1f} s)")
    if args.markdown:
        with writing("--markdown", args.markdown):
            atomic_write_text(args.markdown, table)
        print(f"wrote {args.markdown}")
    if args.history:
        history = Path(args.history)
        with writing("--history", history):
            bench.append_history(history, record)
            png = bench.plot_history(history, history.with_suffix(".png"))
        print(f"appended to {history}; plotted {png}")
    return 0
