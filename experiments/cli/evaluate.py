"""`activestereo eval`: score disparity maps (ours or any external algorithm's) against ground
truth: one map, many maps of one dataset (files, folders, globs), or many datasets
(``--pairs``); dynamic datasets per frame and pooled over frames (``docs/evaluation.md``)."""

from __future__ import annotations

import sys
from pathlib import Path

from experiments.cli.argument_types import non_negative_int, number, number_list
from experiments.evaluation.batch import (
    ESTIMATE_KINDS,
    SUMMARY_LEGEND,
    Job,
    Scored,
    check_truth,
    make_jobs,
    parse_pairs,
    pool_frames,
    score_map,
    summary_csv,
    summary_line,
    summary_markdown,
)

HELP = ("score disparity maps (PFM or KITTI PNG, left view, px) against ground truth: our "
        "datasets, MiddEval3, Middlebury 2014, KITTI")


#: --thresholds: ``"0.5,1,2,4"`` -> (0.5, 1.0, 2.0, 4.0)
parse_thresholds = number_list(minimum=0, example="0.5,1,2,4", unit="px")


def add_arguments(parser):
    parser.add_argument("dataset", nargs="?", metavar="DATASET",
                        help="the ground truth: a dataset folder (ours; MiddEval3 with "
                             "disp0GT.pfm; Middlebury 2014 with disp0.pfm) or a KITTI 16-bit "
                             "disparity PNG such as disp_occ_0/000000_10.png; or "
                             "real:motorcycle")
    parser.add_argument("estimate", nargs="*", metavar="ESTIMATE",
                        help="left-view disparity maps in px: a PFM (INF = missing), a KITTI "
                             "16-bit PNG (0 = missing), a folder (its *.pfm files; subfolders "
                             "are not searched) or a quoted glob ('maps/dynamic/snb_wt*')")
    parser.add_argument("--pairs", default=None, metavar="FILE",
                        help="several datasets: a text file with one line per dataset, "
                             "DATASET ESTIMATE [ESTIMATE ...] (paths relative to the file, "
                             "globs allowed, # comments), instead of DATASET ESTIMATE")
    parser.add_argument("--summary", default=None, metavar="PREFIX",
                        help="also write the table of every map's scores to PREFIX.csv and "
                             "PREFIX.md (atomically)")
    parser.add_argument("--json", default=None, metavar="FILE",
                        help="also write every metric as JSON here (atomically; several maps: "
                             "one file with all of them)")
    parser.add_argument("--print-json", action="store_true",
                        help="print every metric as JSON instead of the one-line summaries")
    parser.add_argument("--region", choices=("nonocc", "all", "both"), default="both",
                        help="the pixels scored: nonocc (mask0nocc == 255: non-occluded and "
                             "lit), all (every pixel with GT) or both (default)")
    parser.add_argument("--frame", type=non_negative_int, default=None, metavar="F",
                        help="frame whose ground truth is used, for every map (default: the "
                             "number a map's file is named by, 0012.pfm -> 12; else 0 on a "
                             "static dataset; a dynamic one needs one of them)")
    parser.add_argument("--thresholds", type=parse_thresholds, default=(0.5, 1.0, 2.0, 4.0),
                        help="bad-pixel thresholds in px, strict |e| > t (default 0.5,1,2,4)")
    parser.add_argument("--clip-disp", type=number(minimum=0, exclusive_minimum=True,
                                                   unit="px", hint="(leave it out for no clip)"),
                        default=None, metavar="MAX",
                        help="clip finite estimates to [0, MAX] first (Middlebury maxdisp; "
                             "default: no clip)")
    parser.add_argument("--error-map", default=None,
                        help="also write a signed error map PNG here (one map only)")
    parser.add_argument("--error-limit", default=2.0,
                        type=number(minimum=0, exclusive_minimum=True, unit="px"),
                        help="colour range of the error map, +-px (default 2)")


def jobs_from_arguments(args) -> list[Job]:
    """The datasets and their maps from DATASET ESTIMATE... or ``--pairs``, every path
    checked (ValueError, exit 2) before anything is read."""
    from experiments.cli.common import CommandError, input_file, reading

    if args.pairs is not None:
        if args.dataset is not None:
            raise CommandError("pass DATASET ESTIMATE [ESTIMATE ...] or --pairs FILE, not both")
        file = input_file(args.pairs, "--pairs")
        with reading(file, option="--pairs"):
            text = file.read_text(encoding="utf-8", errors="replace")
        groups = parse_pairs(text, file)
    elif args.dataset is None:
        raise CommandError(f"pass a DATASET and at least one estimate ({ESTIMATE_KINDS}), or "
                           "--pairs FILE")
    elif not args.estimate:
        raise CommandError(f"pass at least one estimate after the dataset {args.dataset}: "
                           f"{ESTIMATE_KINDS}")
    else:
        from experiments.harness.real_pairs import resolve_dataset

        groups = [(resolve_dataset(args.dataset), args.estimate, "")]
    return make_jobs(groups)


def load_truth(job: Job, args):
    """The GroundTruth of ``job``, checked against --region and --frame."""
    from experiments.cli.common import reading
    from sim.dataset.foreign import load_ground_truth

    with reading(job.dataset):
        gt = load_ground_truth(job.dataset)
    check_truth(gt, region=args.region, frame=args.frame, where=job.where)
    return gt


def _warn_empty(scored: Scored, prefix: str = "") -> None:
    """Rates over no pixel are undefined: say so instead of printing bare NaNs."""
    empty = [m for m, r in scored.result.items() if r["n_evaluated"] == 0]
    if empty:
        print(f"warning: {prefix}{scored.dataset}: no pixel of the {' / '.join(empty)} mask has "
              "ground truth, so its scores are undefined (NaN); the scene shows nothing the "
              "cameras see", file=sys.stderr)


# ---------------------------------------------------------------------------------------------
# The summary table
# ---------------------------------------------------------------------------------------------


def summary_paths(prefix: str) -> tuple[Path, Path]:
    """(PREFIX.csv, PREFIX.md) for ``--summary PREFIX`` (a final .csv or .md is dropped),
    checked for writing before any work."""
    from experiments.cli.common import CommandError, output_file

    p = Path(prefix)
    if p.is_dir():
        raise CommandError(f"--summary {p} is a folder; pass a file prefix such as "
                           f"{p / 'summary'} (writes summary.csv and summary.md there)")
    if p.suffix.lower() in (".csv", ".md"):
        p = p.with_suffix("")
    paths = (p.with_name(p.name + ".csv"), p.with_name(p.name + ".md"))
    for path in paths:
        output_file("--summary", path, "summary.csv")
    return paths


def write_summary(paths: tuple[Path, Path], scored: list[Scored], thresholds) -> None:
    """Write the CSV and Markdown tables atomically."""
    from experiments.cli.common import writing
    from sim.io import atomic_write_text

    for path, text in zip(paths, (summary_csv(scored, thresholds),
                                  summary_markdown(scored, thresholds)), strict=True):
        with writing("--summary", path):
            atomic_write_text(path, text)


# ---------------------------------------------------------------------------------------------
# The command
# ---------------------------------------------------------------------------------------------

def _settings(args) -> dict:
    """The scoring settings of :func:`experiments.evaluation.batch.pool_frames`."""
    return {"thresholds": args.thresholds, "clip_disp": args.clip_disp, "region": args.region}


def run(args) -> int:
    from experiments.cli.common import CommandError, output_file

    if args.json:
        output_file("--json", args.json, "metrics.json")
    if args.error_map:
        output_file("--error-map", args.error_map, "error.png")
    tables = summary_paths(args.summary) if args.summary else None
    jobs = jobs_from_arguments(args)
    n_maps = sum(len(job.maps) for job in jobs)
    if args.error_map and n_maps != 1:
        raise CommandError(f"--error-map writes the error image of one map, but {n_maps} maps "
                           "are given; pass one ESTIMATE file with --error-map")
    if len(jobs) == 1 and n_maps == 1:
        return run_one(args, jobs[0], tables)
    return run_batch(args, jobs, tables)


def _write_outputs(args, out: dict, scored: list[Scored], tables) -> None:
    from experiments.cli.common import writing
    from sim.io import write_json

    # stdout stays pure JSON with --print-json
    say = sys.stderr if args.print_json else sys.stdout
    if args.json:
        with writing("--json", args.json):
            write_json(args.json, out)
        print(f"wrote {args.json}", file=say)
    if tables:
        write_summary(tables, scored, args.thresholds)
        print(f"wrote {tables[0]} and {tables[1]}", file=say)


def run_one(args, job: Job, tables) -> int:
    """One map against one dataset: one line per mask (or the JSON), as before batches."""
    from experiments.cli.common import reading, writing
    from sim.io import json_text

    gt = load_truth(job, args)
    path = job.maps[0]
    with reading(path):
        scored, est, frame = score_map(path, gt, frame=args.frame, **_settings(args))
    if args.error_map:
        from experiments.evaluation.visualize import save_error_png

        with writing("--error-map", args.error_map):
            save_error_png(args.error_map, est, gt.for_frame(frame)[0], limit=args.error_limit,
                           title=f"{path.name} vs {gt.path.name} GT")
    _warn_empty(scored)
    out = scored.to_json()
    if args.print_json:
        print(json_text(out))  # strict JSON: NaN and inf as null
    else:
        if scored.frame_from == "file name" and gt.dynamic:
            print(f"frame {frame} of {gt.path} (the number {path.name} is named by)")
        for mask_name, result in scored.result.items():
            print(summary_line(mask_name, result, args.thresholds))
        print(SUMMARY_LEGEND)
    _write_outputs(args, out, [scored], tables)
    return 0


def _failure(exc: BaseException, path) -> tuple[str, int]:
    """(one line, exit status) for a map or dataset that could not be scored."""
    from experiments.cli.common import BAD_INPUT, CommandError, describe_os_error

    if isinstance(exc, CommandError):
        return str(exc), exc.status
    if isinstance(exc, OSError):
        error = describe_os_error(exc, path=path, action="read")
        return str(error), error.status
    return " ".join(str(exc).split()), BAD_INPUT


def run_batch(args, jobs: list[Job], tables) -> int:
    """Several maps: one line per map and mask as each is scored, a pooled line per folder of
    per-frame maps of a dynamic dataset, then the JSON and summary files; a map that cannot be
    scored gets one "skipped:" line and the exit status says so at the end."""
    from experiments.cli.common import BAD_INPUT, CommandError
    from sim.io import json_text

    scored: list[Scored] = []
    per_map: list[Scored] = []
    pooled: list[Scored] = []
    failed: list[dict] = []
    statuses: list[int] = []
    n_maps = sum(len(job.maps) for job in jobs)

    def fail(job: Job, target, exc: BaseException, count: int = 1) -> None:
        message, status = _failure(exc, target)
        if not message.startswith(job.where):
            message = job.where + message
        print(f"skipped: {message}", file=sys.stderr)
        failed.append({"dataset": str(job.dataset), "estimate": str(target), "error": message})
        statuses.extend([status] * count)

    def show(s: Scored) -> None:
        if args.print_json:
            return
        label = s.estimate if len(jobs) == 1 else f"{s.estimate} vs {s.dataset}"
        kind = f"frames {s.frame_text} pooled" if s.maps else f"frame {s.frame_text}"
        for mask_name, result in s.result.items():
            print(f"{label} [{kind}] {summary_line(mask_name, result, args.thresholds)}",
                  flush=True)

    for job in jobs:
        try:
            gt = load_truth(job, args)
        except (CommandError, ValueError, OSError) as exc:
            if len(jobs) == 1:  # nothing can be scored: one line, as for one map
                raise
            fail(job, job.dataset, exc, count=len(job.maps))
            continue
        pools: dict[Path, list] = {}
        for path in job.maps:
            try:
                s, est, frame = score_map(path, gt, frame=args.frame, **_settings(args))
            except (CommandError, ValueError, OSError) as exc:
                fail(job, path, exc)
                continue
            _warn_empty(s, prefix=f"{path} vs ")
            show(s)
            scored.append(s)
            per_map.append(s)
            if gt.dynamic and args.frame is None:
                pools.setdefault(path.parent, []).append((path, est, frame))
        for folder, items in pools.items():
            if len(items) > 1:
                s = pool_frames(folder, items, gt, **_settings(args))
                show(s)
                scored.append(s)
                pooled.append(s)
    if not args.print_json and scored:
        print(SUMMARY_LEGEND)
    out = {"thresholds": list(args.thresholds), "region": args.region,
           "maps": [s.to_json() for s in per_map], "pooled": [s.to_json() for s in pooled],
           "failed": failed}
    if args.print_json:
        print(json_text(out))
    _write_outputs(args, out, scored, tables)
    if statuses:
        raise CommandError(f"{len(statuses)} of {n_maps} maps could not be scored (the "
                           "'skipped:' lines above); the others were scored",
                           BAD_INPUT if BAD_INPUT in statuses else max(statuses))
    return 0
