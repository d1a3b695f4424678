"""Regression benchmark suites: render a fixed set of cases, run every engine on each, score
it with the harness's metrics and time it, with OpenCV's StereoBM / StereoSGBM timed in the
same run as the speed reference.

A suite is a YAML file (shipped ones in ``experiments/benchmarks/suites/``)::

    name: small
    description: ...
    repeats: 5                 # timed runs per (case, engine), interleaved over the engines
    defaults: {scale: 0.5}     # point parameters (experiments.harness.point.PARAMETERS) for all
    cases:                     # what is rendered: scene, patterns, rig, sensor
      - {name: wall-snb, scene: wall, pattern: snb}
    engines:                   # how it is matched: engine, window, cost, options
      - {name: spacetime-5x3, engine: spacetime, window: [5, 3]}
      - {name: opencv-sgbm, engine: opencv-sgbm}

Each engine matches a case with the case's parameters under its own (a spatial engine matches
frame 0 of a capture of one frame); engines whose points render alike share one capture
(through the render cache). Times exclude the first call (numba compile or cache load), which
runs on the top rows of the images.
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import time
from collections.abc import Mapping
from pathlib import Path

from experiments import BENCHMARKS
from experiments.evaluation import regions
from experiments.harness import parameters
from experiments.harness import point as runner
from sim.io import JsonLog

__all__ = ["SUITES_DIR", "FORMAT", "suite_path", "load_suite", "run_suite", "append_history",
           "plot_history"]

SUITES_DIR = BENCHMARKS / "suites"
FORMAT = 1  # of the results JSON
REFERENCES = ("opencv-bm", "opencv-sgbm")  # engine names timed as the speed reference
SUITE_KEYS = ("name", "description", "repeats", "defaults", "cases", "engines")


def suite_names() -> list[str]:
    """The shipped suites (file stems in :data:`SUITES_DIR`)."""
    return sorted(p.stem for p in SUITES_DIR.glob("*.yaml"))


def suite_path(name_or_path: str) -> Path:
    """A shipped suite's file, or the YAML file ``name_or_path``; ValueError naming the
    choices if neither exists."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or os.sep in name_or_path:
        if not path.is_file():
            raise ValueError(f"{path}: no such suite file; pass a YAML file or one of "
                             f"{', '.join(suite_names())}")
        return path
    shipped = SUITES_DIR / f"{name_or_path}.yaml"
    if not shipped.is_file():
        raise ValueError(f"unknown suite {name_or_path!r}; pass one of "
                         f"{', '.join(suite_names())} or a YAML file")
    return shipped


def _named_list(path: Path, suite: Mapping, key: str) -> list[dict]:
    items = suite.get(key)
    if not isinstance(items, list) or not items:
        raise ValueError(f"{path}: '{key}' must be a non-empty list of mappings with a name")
    seen = set()
    for i, item in enumerate(items):
        if not isinstance(item, Mapping) or not isinstance(item.get("name"), str):
            raise ValueError(f"{path}: {key}[{i}] must be a mapping with a 'name' string")
        if item["name"] in seen:
            raise ValueError(f"{path}: {key}[{i}]: the name {item['name']!r} is used twice")
        seen.add(item["name"])
    return [dict(item) for item in items]


def load_suite(name_or_path: str) -> dict:
    """The suite, checked: every (case, engine) point is validated
    (:func:`experiments.harness.point.check_point`) before any work. Returns ``{"name",
    "description", "repeats", "defaults", "cases", "engines", "source", "points": {(case,
    engine): checked point}}``; ValueError with one line naming the file and entry."""
    from scenes.yaml_loader import parse_yaml

    path = suite_path(name_or_path)
    try:
        suite = parse_yaml(path.read_text(), str(path))
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the suite: {exc.strerror or exc}") from None
    if not isinstance(suite, Mapping):
        raise ValueError(f"{path}: a suite is a mapping with {', '.join(SUITE_KEYS)}")
    unknown = [k for k in suite if k not in SUITE_KEYS]
    if unknown:
        raise ValueError(f"{path}: unknown key {unknown[0]!r}; a suite has "
                         f"{', '.join(SUITE_KEYS)}")
    repeats = suite.get("repeats", 5)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ValueError(f"{path}: repeats must be an integer >= 1, got {repeats!r}")
    defaults = suite.get("defaults") or {}
    if not isinstance(defaults, Mapping):
        raise ValueError(f"{path}: defaults must be a mapping of point parameters")
    cases = _named_list(path, suite, "cases")
    engines = _named_list(path, suite, "engines")
    points = {}
    for case in cases:
        for engine in engines:
            where = f"{path}: case {case['name']!r}, engine {engine['name']!r}"
            try:
                points[case["name"], engine["name"]] = _engine_point(defaults, case, engine)
            except ValueError as exc:
                raise ValueError(f"{where}: {exc}") from None
    for ref in REFERENCES:
        if not any(e.get("engine") == ref for e in engines):
            raise ValueError(f"{path}: engines: no {ref} entry; add {{name: {ref}, engine: {ref}, "
                             f"window: [5, 5]}}: OpenCV is timed in every run as the speed "
                             "reference")
    return {"name": str(suite.get("name", path.stem)), "description": suite.get("description", ""),
            "repeats": repeats, "defaults": dict(defaults), "cases": cases, "engines": engines,
            "source": str(path), "points": points}


def _params(entry: Mapping) -> dict:
    return {k: v for k, v in entry.items() if k != "name"}


def _engine_point(defaults: Mapping, case: Mapping, engine: Mapping) -> dict:
    """The checked point of ``engine`` on ``case``: a spatial engine matches one frame."""
    merged = {**defaults, **_params(case), **_params(engine)}
    spacetime, _ = parameters._engine_record(merged.get("engine", "spacetime"))
    if spacetime is False and "wt" not in _params(engine):
        merged["wt"] = 1
    return parameters.check_point(merged)


def git_commit(root: Path | None = None) -> str | None:
    """The checkout's HEAD commit (with "+dirty" when files differ from it), or None."""
    root = root or Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("+dirty" if dirty else "")


def machine() -> dict:
    """The machine and the libraries that set the speed."""
    import cv2
    import numba
    import numpy as np

    return {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
            "python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "numba_threads": numba.get_num_threads(),
            "opencv": cv2.__version__, "opencv_threads": cv2.getNumThreads()}


def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("activestereo")
    except PackageNotFoundError:
        return "0+unknown"


def run_suite(suite: Mapping, *, cache=True, progress: bool = True, log=print) -> dict:
    """Run every (case, engine) of the checked ``suite`` (:func:`load_suite`). Returns the
    results record (JSON-able): provenance, ``results`` (one per case and engine: params,
    metrics per region, timing in ms with min / median / all runs, hypotheses per second and
    the ratios of the median and of the minimum time to each OpenCV reference's on the same
    case)."""
    from sim import backend

    t_start = time.perf_counter()
    results = []
    engines = [e["name"] for e in suite["engines"]]
    for ci, case in enumerate(suite["cases"]):
        points = {e: suite["points"][case["name"], e] for e in engines}
        captures, render_s = {}, 0.0  # engines whose points render alike share one capture
        for e in engines:
            key = runner.render_key(points[e])
            if key not in captures:
                t0 = time.perf_counter()
                captures[key] = runner.render_point(points[e], cache=cache)[2]
                render_s += time.perf_counter() - t0
        capture_of = {e: captures[runner.render_key(points[e])] for e in engines}
        if progress:
            shape = next(iter(captures.values())).shape
            log(f"[bench] case {ci + 1}/{len(suite['cases'])} {case['name']}: rendered "
                f"{len(captures)} capture(s) {shape[1]}x{shape[0]} in {render_s:.1f} s")
        maps, times = {}, {e: [] for e in engines}
        for e in engines:  # the first call compiles (numba) or loads caches: not timed
            cap = capture_of[e]
            runner.match_point(points[e], cap, rows=min(cap.shape[0], runner.WARM_UP_ROWS))
        for _ in range(suite["repeats"]):  # rounds interleave the engines
            for e in engines:
                t = time.perf_counter()
                maps[e] = runner.match_point(points[e], capture_of[e])
                times[e].append((time.perf_counter() - t) / len(maps[e]))
        medians = {e: statistics.median(times[e]) for e in engines}
        minima = {e: min(times[e]) for e in engines}
        # each reference engine's first entry (the suite may name it as it likes)
        ref_entry = {r: next(e for e in engines if points[e]["engine"] == r) for r in REFERENCES}
        for e in engines:
            p, capture = points[e], capture_of[e]
            h, w = capture.shape
            n_disp = p["max_disp"] or capture.rig.ndisp
            timing = {"ms_median": 1e3 * medians[e], "ms_min": 1e3 * min(times[e]),
                      "ms_all": [1e3 * t for t in times[e]],
                      "hypotheses_per_s": w * h * n_disp * p["wt"] / medians[e],
                      "ratio_to": {r: medians[e] / medians[ref_entry[r]] for r in REFERENCES},
                      "ratio_min_to": {r: minima[e] / minima[ref_entry[r]] for r in REFERENCES}}
            results.append({"case": case["name"], "engine": e, "params": p,
                            "metrics": regions.score_maps(capture, maps[e], p["wt"]),
                            "frames": sorted(maps[e]), "timing": timing})
            if progress:
                nonocc = results[-1]["metrics"]["nonocc"]
                log(f"[bench]   {e}: correct {100 * nonocc['correct']:.1f} %, bad-1 "
                    f"{100 * nonocc['bad_1_0']:.1f} %, coverage {100 * nonocc['coverage']:.1f} "
                    f"%, {timing['ms_median']:.1f} ms")
    import mitsuba

    return {
        "format": FORMAT, "suite": suite["name"], "description": suite["description"],
        "source": suite["source"], "package": _package_version(), "git_commit": git_commit(),
        "machine": machine(), "mitsuba": mitsuba.__version__, "mitsuba_variant": backend.variant(),
        "repeats": suite["repeats"], "references": list(REFERENCES),
        "suite_config": {k: suite[k] for k in ("defaults", "cases", "engines")},
        "timing_definition": "ms per disparity map: the median / min over the repeats of one "
                             "engine's matching of a case, divided by the maps it makes; runs "
                             "interleave the engines; the first (compiling) call is excluded; "
                             "hypotheses = W * H * disparities * frames per window",
        "results": results, "elapsed_s": time.perf_counter() - t_start,
    }


# --------------------------------------------------------------------------------------------
# History
# --------------------------------------------------------------------------------------------

def history_entry(record: Mapping) -> dict:
    """One line of a history file: provenance and the headline numbers (nonocc correct %,
    bad-1 %, median ms) of each (case, engine)."""
    entry = {k: record.get(k) for k in ("suite", "package", "git_commit", "mitsuba_variant")}
    entry["cores"] = record.get("machine", {}).get("cores")
    entry["time"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    entry["results"] = {
        f"{r['case']}/{r['engine']}": {"correct": r["metrics"]["nonocc"]["correct"],
                                       "bad_1_0": r["metrics"]["nonocc"]["bad_1_0"],
                                       "ms_median": r["timing"]["ms_median"]}
        for r in record["results"]}
    return entry


def history_log(path: str | os.PathLike) -> JsonLog:
    """The history file ``path``: one JSON line per run (:func:`history_entry`)."""
    return JsonLog(path, accept=lambda e: e if isinstance(e.get("results"), dict) else None,
                   what="a run of a benchmark history (a JSON object with results)")


def append_history(path: str | os.PathLike, record: Mapping) -> Path:
    """Append :func:`history_entry` of ``record`` as one JSON line to ``path`` (fsynced; a
    torn last line of an earlier crash is cut first). Returns the path."""
    log = history_log(path)
    log.load(repair=True)
    log.append(history_entry(record))
    return log.path


def plot_history(path: str | os.PathLike, out: str | os.PathLike, metric: str = "correct"
                 ) -> Path:
    """Plot ``metric`` of every (case, engine) over the runs of a history file (x: run, with
    its short commit) to the PNG ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from experiments.evaluation.visualize import write_figure

    entries = history_log(path).load()
    if not entries:
        raise ValueError(f"{path}: no run recorded yet")
    names = sorted({n for e in entries for n in e["results"]})
    fig, ax = plt.subplots(figsize=(max(6, 0.6 * len(entries) + 4), 4.5),
                           constrained_layout=True)
    scale = 100 if metric in ("correct", "bad_1_0") else 1
    for name in names:
        ys = [e["results"].get(name, {}).get(metric) for e in entries]
        ax.plot(range(len(entries)), [scale * y if y is not None else float("nan") for y in ys],
                "o-", label=name)
    ax.set_xticks(range(len(entries)))
    ax.set_xticklabels([(e.get("git_commit") or "?")[:8] for e in entries], rotation=45,
                       ha="right")
    ax.set_xlabel("run (commit)")
    ax.set_ylabel({"correct": "correct (% within 1 px)", "bad_1_0": "bad-1 (% of estimates)",
                   "ms_median": "ms per map (median)"}.get(metric, metric))
    ax.set_title(f"suite {entries[-1].get('suite')}: {metric} over {len(entries)} runs")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return write_figure(fig, out, dpi=90)


def summary_markdown(record: Mapping) -> str:
    """A Markdown table of a results record: one row per (case, engine)."""
    lines = [f"Suite `{record['suite']}` ({record.get('git_commit') or 'no commit'}, "
             f"{record['machine']['cores']} cores, {record['mitsuba_variant']})", "",
             "| case | engine | correct % | bad-1 % | coverage % | rms px | ms/map | x SGBM |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in record["results"]:
        m, t = r["metrics"]["nonocc"], r["timing"]
        ratio = t["ratio_to"].get("opencv-sgbm")
        lines.append(f"| {r['case']} | {r['engine']} | {100 * m['correct']:.2f} | "
                     f"{100 * m['bad_1_0']:.2f} | {100 * m['coverage']:.2f} | {m['rms']:.3f} | "
                     f"{t['ms_median']:.2f} | {'-' if ratio is None else f'{ratio:.2f}'} |")
    return "\n".join(lines) + "\n"

