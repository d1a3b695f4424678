"""`activestereo eval`: score disparity maps (ours or any external algorithm's) against ground
truth: one map, many maps of one dataset (files, folders, globs), or many datasets
(``--pairs``); dynamic datasets per frame and pooled over frames (``docs/evaluation.md``)."""

from __future__ import annotations

import csv
import glob
import io
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path

from experiments.cli.argument_types import non_negative_int, number, number_list

HELP = ("score disparity maps (PFM or KITTI PNG, left view, px) against ground truth: our "
        "datasets, MiddEval3, Middlebury 2014, KITTI")


#: --thresholds: ``"0.5,1,2,4"`` -> (0.5, 1.0, 2.0, 4.0)
parse_thresholds = number_list(minimum=0, example="0.5,1,2,4", unit="px")

GLOB_CHARS = "*?["
#: what an ESTIMATE may be, for messages
ESTIMATE_KINDS = ("a disparity PFM file, a KITTI 16-bit PNG, a folder of PFMs or a quoted glob "
                  "such as 'maps/dynamic/snb_wt3/*.pfm'")


def summary_line(mask_name: str, result: dict, thresholds) -> str:
    """One line of the headline numbers of one mask's result: pixels evaluated, coverage and
    bad-T (%, 1 decimal), rms and avgerr (px, 3 decimals), depth rms (m, 4 decimals)."""
    from experiments.evaluation.metrics import threshold_key

    parts = [f"{result['n_evaluated']} px evaluated",
             f"coverage {100 * result['coverage']:.1f} %"]
    parts += [f"bad-{t:g} {100 * result[f'bad_{threshold_key(t)}']:.1f} %" for t in thresholds]
    parts += [f"rms {result['rms']:.3f} px", f"avgerr {result['avgerr']:.3f} px"]
    if "depth_rms_m" in result:
        parts.append(f"depth rms {result['depth_rms_m']:.4f} m")
    return f"{mask_name}: " + ", ".join(parts)


SUMMARY_LEGEND = ("(coverage: estimated / evaluated pixels; bad-T: estimated pixels with "
                  "|estimate - GT| > T px; rms, avgerr: over the estimated pixels; every "
                  "metric: --print-json or --json FILE)")


def add_arguments(parser):
    parser.add_argument("dataset", nargs="?", metavar="DATASET",
                        help="the ground truth: a dataset folder (ours; MiddEval3 with "
                             "disp0GT.pfm; Middlebury 2014 with disp0.pfm) or a KITTI 16-bit "
                             "disparity PNG such as disp_occ_0/000000_10.png")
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
    parser.add_argument("--mask", choices=("nonocc", "all", "both"), default="both",
                        help="nonocc: mask0nocc == 255; all: every pixel with GT (default both)")
    parser.add_argument("--frame", type=non_negative_int, default=None,
                        help="frame whose ground truth is used, for every map (default: the "
                             "number a map's file is named by, 0012.pfm -> 12; else 0 on a "
                             "static dataset; a dynamic one needs one of them)")
    parser.add_argument("--thresholds", type=parse_thresholds, default=(0.5, 1.0, 2.0, 4.0),
                        help="bad-pixel thresholds in px, strict |e| > t (default 0.5,1,2,4)")
    parser.add_argument("--max-disp", type=number(minimum=0, exclusive_minimum=True, unit="px",
                                                  hint="(leave it out for no clip)"),
                        default=None, metavar="MAX",
                        help="clip finite estimates to [0, MAX] first (Middlebury maxdisp; "
                             "default: no clip)")
    parser.add_argument("--error-map", default=None,
                        help="also write a signed error map PNG here (one map only)")
    parser.add_argument("--error-limit", default=2.0,
                        type=number(minimum=0, exclusive_minimum=True, unit="px"),
                        help="colour range of the error map, +-px (default 2)")


# ---------------------------------------------------------------------------------------------
# What to score
# ---------------------------------------------------------------------------------------------

@dataclass
class Job:
    """One dataset and the maps to score against it; ``where`` prefixes messages about the
    line of ``--pairs`` it came from ("" on the command line)."""

    dataset: Path
    maps: list[Path]
    where: str = ""


@dataclass
class Scored:
    """The result of one map (``maps`` None) or of a folder of per-frame maps pooled over
    their frames: ``result`` maps mask names to metric dicts."""

    dataset: Path
    estimate: str
    frames: list[int]
    frame_from: str
    result: dict
    layout: str
    mask_source: str | None
    maps: list[str] | None = None
    extra: dict = field(default_factory=dict)

    @property
    def frame_text(self) -> str:
        """"12", or "6..12" / "2,5,7" for pooled frames."""
        f = self.frames
        if len(f) > 1 and f == list(range(f[0], f[-1] + 1)):
            return f"{f[0]}..{f[-1]}"
        return ",".join(str(i) for i in f)

    def to_json(self) -> dict:
        """The JSON record: dataset, estimate, frame(s), where the frame came from, the
        ground truth's layout and mask file, and one metric dict per mask."""
        head = {"dataset": str(self.dataset), "estimate": self.estimate,
                "frame_from": self.frame_from,
                "ground_truth": {"layout": self.layout, "nonocc_mask": self.mask_source}}
        if self.maps is None:
            head["frame"] = self.frames[0]
        else:
            head.update(frames=self.frames, maps=self.maps)
        return {**head, **self.extra, **self.result}


def _map_order(path: Path):
    """Sort key: by folder, then frame-numbered files by number, then the others by name."""
    stem = path.stem
    return (str(path.parent), 0 if stem.isdigit() else 1, int(stem) if stem.isdigit() else 0,
            path.name)


def _folder_maps(folder: Path, where: str) -> list[Path]:
    """The *.pfm files of ``folder`` (not of its subfolders), frame numbers in order."""
    from experiments.cli.common import CommandError
    from sim.dataset.foreign import is_dataset_folder

    if is_dataset_folder(folder):
        raise CommandError(f"{where}{folder} is a folder with a dataset, not disparity maps; "
                           f"pass {ESTIMATE_KINDS}")
    maps = sorted((f for f in folder.iterdir()
                   if f.suffix.lower() == ".pfm" and not f.name.startswith(".") and f.is_file()),
                  key=_map_order)
    if not maps:
        raise CommandError(f"{where}{folder} holds no .pfm disparity map (subfolders are not "
                           f"searched); pass {ESTIMATE_KINDS}, or '{folder}/*/*.pfm'")
    return maps


def expand_estimate(text: str, where: str = "") -> list[Path]:
    """The map files ``text`` names: a file, the *.pfm of a folder, or what a glob matches
    (folders among them expanded the same way). CommandError (exit 2) when there is none."""
    from experiments.cli.common import CommandError

    p = Path(text)
    if p.is_dir():
        return _folder_maps(p, where)
    if p.exists():
        return [p]
    if any(c in text for c in GLOB_CHARS):
        matches = sorted((Path(m) for m in glob.glob(text, recursive=True)), key=_map_order)
        if not matches:
            raise CommandError(f"{where}{text}: no file matches this pattern; check it (and "
                               "quote it, so that the shell passes it as it is)")
        found = []
        for m in matches:
            found += _folder_maps(m, where) if m.is_dir() else [m]
        return found
    raise CommandError(f"{where}{p}: no such disparity PFM file; check the path")


def dataset_argument(text: str, where: str = "") -> Path:
    """``text`` as the Path of a dataset folder or a KITTI PNG; CommandError (exit 2) for
    another file or nothing there."""
    from experiments.cli.common import CommandError

    p = Path(text)
    if p.is_file() and p.suffix.lower() != ".png":
        raise CommandError(f"{where}{p} is a file; pass a dataset folder, or a KITTI "
                           "ground-truth disparity PNG such as disp_occ_0/000000_10.png")
    if not p.exists():
        raise CommandError(f"{where}{p}: no such dataset folder or KITTI disparity PNG; check "
                           "the path")
    return p


def read_pairs(path: str) -> list[tuple[str, list[str], str]]:
    """The lines of a ``--pairs`` file as (dataset, [estimates], where), paths made relative
    to the file's folder; CommandError naming the file and line for a malformed one."""
    from experiments.cli.common import CommandError, input_file, reading

    file = input_file(path, "--pairs")
    with reading(file, option="--pairs"):
        text = file.read_text(encoding="utf-8", errors="replace")
    base = file.parent
    groups = []
    for n, line in enumerate(text.splitlines(), 1):
        where = f"--pairs {file}:{n}: "
        try:
            parts = shlex.split(line, comments=True)
        except ValueError as exc:
            raise CommandError(f"{where}{exc}; quote a path with spaces in '...'") from None
        if not parts:
            continue
        if len(parts) < 2:
            raise CommandError(f"{where}a line is DATASET ESTIMATE [ESTIMATE ...], got "
                               f"{line.strip()!r}")
        paths = [p if Path(p).is_absolute() else str(base / p) for p in parts]
        groups.append((paths[0], paths[1:], where))
    if not groups:
        raise CommandError(f"--pairs {file}: lists no dataset; write one line per dataset, "
                           "DATASET ESTIMATE [ESTIMATE ...]")
    return groups


def jobs_from_arguments(args) -> list[Job]:
    """The datasets and their maps from DATASET ESTIMATE... or ``--pairs``, every path
    checked (CommandError, exit 2) before anything is read."""
    from experiments.cli.common import CommandError

    if args.pairs is not None:
        if args.dataset is not None:
            raise CommandError("pass DATASET ESTIMATE [ESTIMATE ...] or --pairs FILE, not both")
        groups = read_pairs(args.pairs)
    elif args.dataset is None:
        raise CommandError(f"pass a DATASET and at least one estimate ({ESTIMATE_KINDS}), or "
                           "--pairs FILE")
    elif not args.estimate:
        raise CommandError(f"pass at least one estimate after the dataset {args.dataset}: "
                           f"{ESTIMATE_KINDS}")
    else:
        groups = [(args.dataset, args.estimate, "")]
    jobs = []
    for dataset, estimates, where in groups:
        path = dataset_argument(dataset, where)
        maps: list[Path] = []
        for text in estimates:
            maps += [m for m in expand_estimate(text, where) if m not in maps]
        jobs.append(Job(path, maps, where))
    return jobs


# ---------------------------------------------------------------------------------------------
# Scoring
# ---------------------------------------------------------------------------------------------

def frame_for(path: Path, gt, frame_option: int | None) -> tuple[int, str]:
    """(frame, where it came from) for the map ``path`` on the ground truth ``gt``: --frame,
    else the number the file is named by (0012.pfm), else 0 on a static dataset. ValueError on
    a dynamic dataset without either, so that no map is scored against frame 0 in silence."""
    named = int(path.stem) if path.stem.isdigit() else None
    if frame_option is not None:
        if named is not None and named != frame_option and gt.dynamic:
            print(f"note: {path} is named as frame {named}; --frame {frame_option} scores it "
                  f"against frame {frame_option}", file=sys.stderr)
        return frame_option, "--frame"
    if gt.dynamic:
        if named is None:
            raise ValueError(f"{path}: {gt.path} has ground truth per frame ({gt.n_frames} "
                             "frames) and the file name holds no frame number; pass --frame N "
                             "or name the map by its frame (0012.pfm)")
        if named >= gt.n_frames:
            raise ValueError(f"{path}: named as frame {named}, but {gt.path} has frames "
                             f"0..{gt.n_frames - 1}; pass --frame N or rename the map")
        return named, "file name"
    # every frame of a static dataset has the same GT: a number beyond its frames is no frame
    if named is not None and named < gt.n_frames:
        return named, "file name"
    return 0, "static"


def load_truth(job: Job, args):
    """The GroundTruth of ``job``, checked against --mask and --frame."""
    from experiments.cli.common import reading
    from sim.dataset.foreign import load_ground_truth

    with reading(job.dataset):
        gt = load_ground_truth(job.dataset)
    if args.mask == "nonocc" and gt.mask is None:
        raise FileNotFoundError(f"{job.where}{gt.path}: has no nonocc mask (a MiddEval3 or "
                                "Middlebury folder's mask0nocc.png, a KITTI disp_noc file), "
                                "needed for --mask nonocc; pass --mask all")
    if args.frame is not None and args.frame >= gt.n_frames:
        raise ValueError(f"{job.where}{gt.path}: --frame {args.frame} but the dataset has "
                         f"{gt.n_frames} frame(s); pass --frame 0..{gt.n_frames - 1}")
    return gt


def _select(res: dict, mask: str) -> dict:
    return res if mask == "both" else {mask: res[mask]}


def score_map(path: Path, gt, args):
    """(Scored, estimate array, frame) of one map against ``gt``."""
    import numpy as np

    from experiments.cli.common import reading
    from experiments.evaluation import metrics
    from sim.dataset.foreign import read_estimate

    frame, frame_from = frame_for(path, gt, args.frame)
    with reading(path):
        est = read_estimate(path)
    truth, mask = gt.for_frame(frame)
    if est.shape != truth.shape:
        raise ValueError(f"{path}: disparity is {est.shape[1]}x{est.shape[0]} but the ground "
                         f"truth of {gt.path} is {truth.shape[1]}x{truth.shape[0]} (W x H)")
    if not np.isfinite(est).any():
        print(f"warning: {path}: no pixel holds a disparity (all NaN or INF), so every "
              "evaluated pixel counts as missing", file=sys.stderr)
    res = metrics.evaluate_disparity(est, truth, mask, calib=gt.calib,
                                     thresholds=args.thresholds, max_disparity=args.max_disp)
    scored = Scored(dataset=gt.path, estimate=str(path), frames=[frame], frame_from=frame_from,
                    result=_select(res, args.mask), layout=gt.layout,
                    mask_source=gt.mask_source)
    return scored, est, frame


def pool_frames(folder: Path, items: list, gt, args) -> Scored:
    """The maps ``items`` [(path, estimate, frame)] of one folder scored together, pooled over
    the pixels of their frames (:func:`experiments.evaluation.metrics.evaluate_frames`)."""
    import numpy as np

    from experiments.evaluation import metrics

    truths = [gt.for_frame(frame) for _, _, frame in items]
    masks = None if truths[0][1] is None else np.stack([m for _, m in truths])
    res = metrics.evaluate_frames(np.stack([e for _, e, _ in items]),
                                  np.stack([t for t, _ in truths]), masks, calib=gt.calib,
                                  thresholds=args.thresholds, max_disparity=args.max_disp)
    return Scored(dataset=gt.path, estimate=f"{folder}/", frames=[f for _, _, f in items],
                  frame_from="file names", result=_select(res, args.mask), layout=gt.layout,
                  mask_source=gt.mask_source, maps=[str(p) for p, _, _ in items],
                  extra={"aggregation": "pooled over the pixels of every frame"})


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

def summary_rows(scored: list[Scored], thresholds) -> tuple[list[str], list[list]]:
    """(header, rows) of the summary table: one row per map (or pooled folder) and mask;
    rates as fractions, errors in px, depth rms in m (column only when a dataset has a
    calibration)."""
    from experiments.evaluation.metrics import threshold_key

    bad_keys = [f"bad_{threshold_key(t)}" for t in thresholds]
    depth = any("depth_rms_m" in r for s in scored for r in s.result.values())
    header = ["dataset", "map", "frame", "n_frames", "mask", "n_evaluated", "n_estimated",
              "coverage", *bad_keys, "rms", "avgerr"] + (["depth_rms_m"] if depth else [])
    rows = []
    for s in scored:
        for mask, r in s.result.items():
            row = [str(s.dataset), s.estimate, s.frame_text, len(s.frames), mask,
                   r["n_evaluated"], r["n_estimated"], r["coverage"],
                   *(r[k] for k in bad_keys), r["rms"], r["avgerr"]]
            if depth:
                row.append(r.get("depth_rms_m"))
            rows.append(row)
    return header, rows


def summary_csv(scored: list[Scored], thresholds) -> str:
    """The summary table as CSV text (rates as fractions in [0, 1], full precision; an empty
    depth cell where the dataset has no calibration)."""
    header, rows = summary_rows(scored, thresholds)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows([["" if v is None else v for v in row] for row in rows])
    return buf.getvalue()


def summary_markdown(scored: list[Scored], thresholds) -> str:
    """The summary table as Markdown: coverage and bad-T in % (1 decimal), rms and avgerr in
    px (3 decimals), depth rms in m (4 decimals), as the one-line summaries print them."""
    from experiments.evaluation.metrics import threshold_key

    header, rows = summary_rows(scored, thresholds)
    names = {"n_frames": "frames", "n_evaluated": "evaluated px", "n_estimated": "estimated px",
             "coverage": "coverage %", "rms": "rms px", "avgerr": "avgerr px",
             "depth_rms_m": "depth rms m"}
    names.update({f"bad_{threshold_key(t)}": f"bad-{t:g} %" for t in thresholds})
    percent = {"coverage", *(f"bad_{threshold_key(t)}" for t in thresholds)}
    digits = {"rms": 3, "avgerr": 3, "depth_rms_m": 4}

    def cell(key, value):
        if value is None:
            return "-"
        if key in percent:
            return f"{100 * value:.1f}"
        if key in digits:
            return f"{value:.{digits[key]}f}"
        return str(value).replace("|", "\\|")

    numeric = {"n_frames", "n_evaluated", "n_estimated", *percent, *digits}
    lines = ["Scores of `activestereo eval`: coverage = estimated / evaluated pixels; bad-T = "
             "estimated pixels with |estimate - GT| > T px; rms, avgerr over the estimated "
             "pixels. A frame range is pooled over the pixels of its frames.", "",
             "| " + " | ".join(names.get(h, h) for h in header) + " |",
             "|" + "|".join("---:" if h in numeric else "---" for h in header) + "|"]
    lines += ["| " + " | ".join(cell(h, v) for h, v in zip(header, row, strict=True)) + " |"
              for row in rows]
    return "\n".join(lines) + "\n"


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
    from experiments.cli.common import writing
    from sim.io import json_text

    gt = load_truth(job, args)
    path = job.maps[0]
    scored, est, frame = score_map(path, gt, args)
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
                s, est, frame = score_map(path, gt, args)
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
                s = pool_frames(folder, items, gt, args)
                show(s)
                scored.append(s)
                pooled.append(s)
    if not args.print_json and scored:
        print(SUMMARY_LEGEND)
    out = {"thresholds": list(args.thresholds), "mask": args.mask,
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
