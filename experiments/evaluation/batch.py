"""Batch scoring of disparity maps against ground truth: one map, many maps of one dataset (files,
folders of per-frame maps, globs), or many datasets; dynamic datasets per frame and pooled over
frames (docs/evaluation.md). Bad input is a ValueError naming the map or the line of a pairs
file and what to pass; a file that cannot be read raises its OSError."""

from __future__ import annotations

import csv
import glob
import io
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

#: the bad-pixel thresholds of a summary, px
DEFAULT_THRESHOLDS = (0.5, 1.0, 2.0, 4.0)
GLOB_CHARS = "*?["


#: what an ESTIMATE may be, for messages
ESTIMATE_KINDS = ("a disparity PFM file, a KITTI 16-bit PNG, a folder of PFMs or a quoted glob "
                  "such as 'maps/dynamic/snb_wt3/*.pfm'")


def summary_line(mask_name: str, result: dict, thresholds) -> str:
    """One line of the headline numbers of one mask's result: pixels evaluated and the
    summary metrics of the registry (:func:`experiments.evaluation.registry.summary_keys`:
    coverage and bad-T in %, 1 decimal; rms and avgerr in px, 3 decimals; depth rms in m, 4
    decimals, with a calibration)."""
    from experiments.evaluation.registry import metric, summary_keys

    parts = [f"{result['n_evaluated']} px evaluated"]
    if "correct" in result:  # the headline of bench, sweep and the README
        parts.append(f"correct {metric('correct').show(result['correct'], summary=True)}")
    parts += [f"{metric(k).label} {metric(k).show(result[k], summary=True)}"
              for k in summary_keys(thresholds) if k in result]
    return f"{mask_name}: " + ", ".join(parts)


SUMMARY_LEGEND = ("(correct: evaluated pixels estimated within 1 px, holes wrong; coverage: "
                  "estimated / evaluated pixels; bad-T: estimated pixels with "
                  "|estimate - GT| > T px; rms, avgerr: over the estimated pixels; every "
                  "metric: --print-json or --json FILE)")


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
    from sim.dataset.foreign import is_dataset_folder

    if is_dataset_folder(folder):
        raise ValueError(f"{where}{folder} is a folder with a dataset, not disparity maps; "
                           f"pass {ESTIMATE_KINDS}")
    maps = sorted((f for f in folder.iterdir()
                   if f.suffix.lower() == ".pfm" and not f.name.startswith(".") and f.is_file()),
                  key=_map_order)
    if not maps:
        raise ValueError(f"{where}{folder} holds no .pfm disparity map (subfolders are not "
                           f"searched); pass {ESTIMATE_KINDS}, or '{folder}/*/*.pfm'")
    return maps


def expand_estimate(text: str, where: str = "") -> list[Path]:
    """The map files ``text`` names: a file, the *.pfm of a folder, or what a glob matches
    (folders among them expanded the same way). ValueError when there is none."""

    p = Path(text)
    if p.is_dir():
        return _folder_maps(p, where)
    if p.exists():
        return [p]
    if any(c in text for c in GLOB_CHARS):
        matches = sorted((Path(m) for m in glob.glob(text, recursive=True)), key=_map_order)
        if not matches:
            raise ValueError(f"{where}{text}: no file matches this pattern; check it (and "
                               "quote it, so that the shell passes it as it is)")
        found = []
        for m in matches:
            found += _folder_maps(m, where) if m.is_dir() else [m]
        return found
    raise ValueError(f"{where}{p}: no such disparity PFM file; check the path")


def dataset_path(text: str, where: str = "") -> Path:
    """``text`` as the Path of a dataset folder or a KITTI PNG; ValueError for another file
    or nothing there."""

    p = Path(text)
    if p.is_file() and p.suffix.lower() != ".png":
        raise ValueError(f"{where}{p} is a file; pass a dataset folder, or a KITTI "
                           "ground-truth disparity PNG such as disp_occ_0/000000_10.png")
    if not p.exists():
        raise ValueError(f"{where}{p}: no such dataset folder or KITTI disparity PNG; check "
                           "the path")
    return p


def parse_pairs(text: str, file: Path) -> list[tuple[str, list[str], str]]:
    """The lines of a pairs file (``eval --pairs``: one line per dataset, ``DATASET ESTIMATE
    [ESTIMATE ...]``, # comments) as (dataset, [estimates], where), paths made relative to
    the file's folder; ValueError naming the file and line for a malformed one."""
    import shlex

    groups = []
    for n, line in enumerate(text.splitlines(), 1):
        where = f"--pairs {file}:{n}: "
        try:
            parts = shlex.split(line, comments=True)
        except ValueError as exc:
            raise ValueError(f"{where}{exc}; quote a path with spaces in '...'") from None
        if not parts:
            continue
        if len(parts) < 2:
            raise ValueError(f"{where}a line is DATASET ESTIMATE [ESTIMATE ...] (two paths or "
                             f"more), got one field")
        paths = [p if Path(p).is_absolute() else str(file.parent / p) for p in parts]
        groups.append((paths[0], paths[1:], where))
    if not groups:
        raise ValueError(f"--pairs {file}: lists no dataset; write one line per dataset, "
                         "DATASET ESTIMATE [ESTIMATE ...]")
    return groups


def make_jobs(groups) -> list[Job]:
    """One :class:`Job` per (dataset, [estimate texts], where) of ``groups``, every path
    checked (:func:`dataset_path`, :func:`expand_estimate`) before anything is read."""
    jobs = []
    for dataset, estimates, where in groups:
        path = dataset_path(dataset, where)
        maps: list[Path] = []
        for text in estimates:
            maps += [m for m in expand_estimate(text, where) if m not in maps]
        jobs.append(Job(path, maps, where))
    return jobs


def check_truth(gt, *, region: str = "both", frame: int | None = None, where: str = "") -> None:
    """Refuse what ``gt`` cannot score: the ``nonocc`` region without a mask
    (FileNotFoundError), a ``frame`` beyond its frames (ValueError)."""
    if region == "nonocc" and gt.mask is None:
        raise FileNotFoundError(f"{where}{gt.path}: has no nonocc mask (a MiddEval3 or "
                                "Middlebury folder's mask0nocc.png, a KITTI disp_noc file), "
                                "needed for --region nonocc; pass --region all")
    if frame is not None and frame >= gt.n_frames:
        raise ValueError(f"{where}{gt.path}: --frame {frame} but the dataset has "
                         f"{gt.n_frames} frame(s); pass --frame 0..{gt.n_frames - 1}")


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


def _select(res: dict, region: str) -> dict:
    return res if region == "both" else {region: res[region]}


def score_map(path: Path, gt, *, frame: int | None = None,
              thresholds: Sequence[float] = DEFAULT_THRESHOLDS, clip_disp: float | None = None,
              region: str = "both"):
    """(Scored, estimate array, frame) of the map file ``path`` against the ground truth
    ``gt`` (:func:`sim.dataset.foreign.load_ground_truth`): ``frame`` as :func:`frame_for`
    picks it, bad-pixel ``thresholds`` (px), ``clip_disp`` (px: finite estimates clipped to
    [0, clip_disp] first, Middlebury's maxdisp), ``region`` "nonocc", "all" or "both"."""
    import numpy as np

    from experiments.evaluation import metrics
    from sim.dataset.foreign import read_estimate

    frame, frame_from = frame_for(path, gt, frame)
    est = read_estimate(path)
    truth, mask = gt.for_frame(frame)
    if est.shape != truth.shape:
        raise ValueError(f"{path}: disparity is {est.shape[1]}x{est.shape[0]} but the ground "
                         f"truth of {gt.path} is {truth.shape[1]}x{truth.shape[0]} (W x H)")
    if not np.isfinite(est).any():
        print(f"warning: {path}: no pixel holds a disparity (all NaN or INF), so every "
              "evaluated pixel counts as missing", file=sys.stderr)
    res = metrics.evaluate_disparity(est, truth, mask, calib=gt.calib, thresholds=thresholds,
                                     max_disparity=clip_disp)
    scored = Scored(dataset=gt.path, estimate=str(path), frames=[frame], frame_from=frame_from,
                    result=_select(res, region), layout=gt.layout,
                    mask_source=gt.mask_source)
    return scored, est, frame


def pool_frames(folder: Path, items: list, gt, *,
                thresholds: Sequence[float] = DEFAULT_THRESHOLDS, clip_disp: float | None = None,
                region: str = "both") -> Scored:
    """The maps ``items`` [(path, estimate, frame)] of one folder scored together, pooled over
    the pixels of their frames (:func:`experiments.evaluation.metrics.evaluate_frames`);
    settings as :func:`score_map`."""
    import numpy as np

    from experiments.evaluation import metrics

    truths = [gt.for_frame(frame) for _, _, frame in items]
    masks = None if truths[0][1] is None else np.stack([m for _, m in truths])
    res = metrics.evaluate_frames(np.stack([e for _, e, _ in items]),
                                  np.stack([t for t, _ in truths]), masks, calib=gt.calib,
                                  thresholds=thresholds, max_disparity=clip_disp)
    return Scored(dataset=gt.path, estimate=f"{folder}/", frames=[f for _, _, f in items],
                  frame_from="file names", result=_select(res, region), layout=gt.layout,
                  mask_source=gt.mask_source, maps=[str(p) for p, _, _ in items],
                  extra={"aggregation": "pooled over the pixels of every frame"})


def summary_rows(scored: list[Scored], thresholds) -> tuple[list[str], list[list]]:
    """(header, rows) of the summary table: one row per map (or pooled folder) and mask;
    rates as fractions, errors in px, depth rms in m (column only when a dataset has a
    calibration)."""
    from experiments.evaluation.registry import summary_keys

    depth = any("depth_rms_m" in r for s in scored for r in s.result.values())
    keys = list(summary_keys(thresholds, depth=depth))
    header = ["dataset", "map", "frame", "n_frames", "region", "n_evaluated", "n_estimated",
              *keys]
    rows = []
    for s in scored:
        for mask, r in s.result.items():
            rows.append([str(s.dataset), s.estimate, s.frame_text, len(s.frames), mask,
                         r["n_evaluated"], r["n_estimated"], *(r.get(k) for k in keys)])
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
    """The summary table as Markdown, values as the one-line summaries show them (coverage and
    bad-T in %, rms and avgerr in px, depth rms in m)."""
    from experiments.evaluation.registry import metric

    header, rows = summary_rows(scored, thresholds)
    counts = {"n_frames": "frames", "n_evaluated": "evaluated px", "n_estimated": "estimated px"}
    metrics = {h: metric(h) for h in header[7:]}
    names = {**counts, **{h: m.heading.replace("|", "\\|") for h, m in metrics.items()}}

    def cell(key, value):
        if value is None:
            return "-"
        if key in metrics:
            return metrics[key].show(value, summary=True, suffix=False)
        return str(value).replace("|", "\\|")

    numeric = {*counts, *metrics}
    lines = ["Scores of `activestereo eval`: coverage = estimated / evaluated pixels; bad-T = "
             "estimated pixels with |estimate - GT| > T px; rms, avgerr over the estimated "
             "pixels. A frame range is pooled over the pixels of its frames.", "",
             "| " + " | ".join(names.get(h, h) for h in header) + " |",
             "|" + "|".join("---:" if h in numeric else "---" for h in header) + "|"]
    lines += ["| " + " | ".join(cell(h, v) for h, v in zip(header, row, strict=True)) + " |"
              for row in rows]
    return "\n".join(lines) + "\n"
