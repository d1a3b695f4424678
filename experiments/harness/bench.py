"""Benchmark suites (``activestereo bench``): load a suite, run it by its kind, and record the
results in one schema for every kind, with their provenance; history files and summaries.

A suite is a point file (:mod:`experiments.harness.pointfile`; shipped ones in
``experiments/benchmarks/suites/``) with three more keys::

    name: small
    description: ...
    kind: engines              # engines (default), stereo, render, path or sweep
    repeats: 5                 # timed runs (default: the kind's)
    settings: {}               # the kind's own settings (sizes, rounds, ...)
    fixed: {scale: 0.5}        # point parameters of every point
    grid:
      case:                    # a bundle axis: what is rendered
        - {name: wall-snb, scene: wall, pattern: snb}
      engine:                  # a bundle axis: how it is matched
        - {name: spacetime-5x3, engine: spacetime, window: [5, 3]}
        - {name: opencv-bm, engine: opencv-bm, window: [5, 5]}
        - {name: opencv-sgbm, engine: opencv-sgbm, window: [5, 5]}

Each kind (:mod:`experiments.harness.benchmarks`) checks its points and settings when the
suite is loaded, before any work, and runs it; this module builds the record. The old suite
format (``defaults``, ``cases``, ``engines``) is read until 0.3.0, with a note.
"""

from __future__ import annotations

import os
import platform
import sys
import time
from collections.abc import Mapping
from pathlib import Path

from experiments import BENCHMARKS
from experiments.harness import pointfile
from experiments.harness.benchmarks import KINDS, check_settings, kind_module
from experiments.harness.provenance import git_commit, package_version
from sim.io import JsonLog

__all__ = ["SUITES_DIR", "FORMAT", "KINDS", "suite_path", "suite_names", "load_suite",
           "run_suite", "retime", "build_record", "append_history", "plot_history",
           "summary_markdown"]

SUITES_DIR = BENCHMARKS / "suites"
FORMAT = 2  # of the results JSON (1: the engines records of before the kinds)
REFERENCES = ("opencv-bm", "opencv-sgbm")  # the engines kind's speed references
#: the keys of the old suite format (read until 0.3.0)
OLD_SUITE_KEYS = ("name", "description", "repeats", "defaults", "cases", "engines")
#: the keys every record has; a kind's extras may not reuse them
RECORD_KEYS = ("format", "suite", "kind", "description", "source", "package", "git_commit",
               "machine", "mitsuba", "mitsuba_variant", "repeats", "references", "config",
               "timing_definition", "results", "elapsed_s")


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


def _from_old_format(path: Path, data: Mapping) -> dict:
    """The point file of an old-format suite (defaults, cases, engines), with its note on
    stderr; ValueError (one line) for one that mixes the formats or is malformed."""
    mixed = [k for k in data if k in ("fixed", "grid", "points", "kind", "settings")]
    if mixed:
        raise ValueError(f"{path}: {mixed[0]} with defaults/cases/engines mixes the new suite "
                         "format with the old one; write fixed and grid: {case: [...], "
                         "engine: [...]}")
    unknown = [k for k in data if k not in OLD_SUITE_KEYS]
    if unknown:
        raise ValueError(f"{path}: unknown key {unknown[0]!r}; a suite of the old format has "
                         f"{', '.join(OLD_SUITE_KEYS)} (the new one: "
                         f"{', '.join(pointfile.SUITE_KEYS)})")
    print(f"note: {path}: defaults/cases/engines is the old suite format; write fixed and "
          "grid: {case: [...], engine: [...]} (read until 0.3.0)", file=sys.stderr)
    defaults = data.get("defaults") or {}
    if not isinstance(defaults, Mapping):
        raise ValueError(f"{path}: defaults must be a mapping of point parameters")
    out = {k: data[k] for k in ("name", "description", "repeats") if k in data}
    out.update(kind="engines", fixed=dict(defaults),
               grid={"case": _named_list(path, data, "cases"),
                     "engine": _named_list(path, data, "engines")})
    return out


def load_suite(name_or_path: str) -> dict:
    """The suite, checked by its kind before any work: every point validated (for the
    engines kind each (case, engine) by :func:`experiments.harness.point.check_point`), the
    settings filled in. Returns ``{"name", "description", "kind", "repeats", "settings",
    "source", "config" (the suite as read, for the record), "point_file" (the
    :class:`~experiments.harness.pointfile.SweepConfig`), ...}`` plus the kind's own entries
    (engines: ``cases``, ``engines`` and ``points`` {(case, engine): checked point});
    ValueError with one line naming the file and the entry."""
    path = suite_path(name_or_path)
    source = str(path)
    try:
        data, sha256 = pointfile.read_point_file(path, source, "a suite YAML file")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the suite: {exc.strerror or exc}") from None
    if not isinstance(data, Mapping):
        raise ValueError(f"{path}: a suite is a mapping with {', '.join(pointfile.SUITE_KEYS)}")
    old = any(k in data for k in ("defaults", "cases", "engines"))
    if old:
        data = _from_old_format(path, data)
    config = pointfile.parse_suite(data, source, sha256, default_name=path.stem,
                                   overrides=old)
    if config.kind not in KINDS:
        raise ValueError(f"{path}: kind: unknown kind {config.kind!r}; a suite's kind is one "
                         f"of {', '.join(KINDS)}")
    module = kind_module(config.kind)
    settings = check_settings(source, config.kind, config.settings or {}, module.SETTINGS)
    repeats = config.repeats or module.DEFAULT_REPEATS
    suite = {"name": config.name, "description": config.description, "kind": config.kind,
             "repeats": repeats, "settings": settings, "source": source,
             "config": {**config.to_dict(), "repeats": repeats, "settings": settings},
             "point_file": config}
    suite.update(module.prepare(config, suite))
    return suite


def machine() -> dict:
    """The machine and the libraries that set the speed."""
    import cv2
    import numba
    import numpy as np

    return {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
            "python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "numba_threads": numba.get_num_threads(),
            "opencv": cv2.__version__, "opencv_threads": cv2.getNumThreads()}


def run_suite(suite: Mapping, *, cache=True, progress: bool = True, log=print) -> dict:
    """Run the checked ``suite`` (:func:`load_suite`) by its kind and return the results
    record (:func:`build_record`)."""
    module = kind_module(suite.get("kind", "engines"))
    t_start = time.perf_counter()
    results = module.run(suite, cache=cache, progress=progress, log=log)
    return build_record(suite, results, elapsed_s=time.perf_counter() - t_start)


def _same_config(a, b) -> bool:
    import json

    def plain(x):
        return json.loads(json.dumps(x, sort_keys=True, default=str))
    return plain(a) == plain(b)


def retime(record: Mapping, cases, *, log=print) -> dict:
    """A fresh run, in this process, of the suite that made ``record`` (its ``source`` file,
    else the shipped suite of its name), on only the ``cases`` named where the kind can run a
    subset (``only_cases``: engines), else whole. ValueError when the suite's file changed
    since, or when this checkout is another commit than the record's: a re-timing must time
    the same work with the same code."""
    source = Path(str(record.get("source", "")))
    name = source if source.is_file() else record.get("suite")
    if not name or (name == record.get("suite") and name not in suite_names()):
        raise ValueError(f"cannot re-time suite {record.get('suite')!r}: its file "
                         f"{record.get('source')!r} is not here; run the comparison where "
                         "the suite is")
    suite = load_suite(str(name))
    if record.get("config") is not None and not _same_config(suite["config"],
                                                             record["config"]):
        raise ValueError(f"cannot re-time suite {record.get('suite')!r}: {suite['source']} "
                         "changed since the results were written; rerun activestereo bench")
    here, there = git_commit(), record.get("git_commit")
    if here and there and here != there:
        raise ValueError(f"cannot re-time suite {record.get('suite')!r}: this checkout is "
                         f"commit {here[:12]}, the results come from {there[:12]}; re-time in "
                         "the checkout that wrote them")
    module = kind_module(suite.get("kind", "engines"))
    if hasattr(module, "only_cases"):
        suite = module.only_cases(suite, cases)
    return run_suite(suite, progress=False, log=log)


def build_record(suite: Mapping, results, *, elapsed_s: float | None) -> dict:
    """The results record (JSON-able) of ``suite``'s ``results`` (a kind's
    :class:`~experiments.harness.benchmarks.Results`): format, the suite, its kind,
    provenance (package, commit, machine, Mitsuba), repeats, the references the ratios are
    taken to, the suite as read (``config``), the timing definition, the results (one per
    (case, engine): params, timing, metrics where the kind measures them, the kind's
    extras), the elapsed time and the kind's top-level extras."""
    import mitsuba

    from sim import backend

    module = kind_module(suite.get("kind", "engines"))
    extras = dict(getattr(results, "extras", {}))
    clash = [k for k in extras if k in RECORD_KEYS]
    if clash:
        raise AssertionError(f"kind {suite['kind']}: extra {clash[0]!r} is a record key")
    return {
        "format": FORMAT, "suite": suite["name"], "kind": suite.get("kind", "engines"),
        "description": suite["description"], "source": suite["source"],
        "package": package_version(), "git_commit": git_commit(), "machine": machine(),
        "mitsuba": mitsuba.__version__, "mitsuba_variant": backend.variant(),
        "repeats": suite["repeats"], "references": list(module.references(suite)),
        "config": suite.get("config"), "timing_definition": module.TIMING_DEFINITION,
        "results": list(results), "elapsed_s": elapsed_s, **extras,
    }


# --------------------------------------------------------------------------------------------
# History
# --------------------------------------------------------------------------------------------

def history_entry(record: Mapping) -> dict:
    """One line of a history file: provenance and the headline numbers of each (case,
    engine): median ms, and where it has them the nonocc ``correct`` and ``bad_1_0``."""
    entry = {k: record.get(k) for k in ("suite", "package", "git_commit", "mitsuba_variant")}
    entry["kind"] = record.get("kind", "engines")
    entry["cores"] = record.get("machine", {}).get("cores")
    entry["time"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    entry["results"] = {}
    for r in record["results"]:
        nonocc = (r.get("metrics") or {}).get("nonocc") or {}
        line = {k: nonocc[k] for k in ("correct", "bad_1_0") if k in nonocc}
        line["ms_median"] = r["timing"]["ms_median"]
        entry["results"][f"{r['case']}/{r['engine']}"] = line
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


def plot_history(path: str | os.PathLike, out: str | os.PathLike, metric: str | None = None
                 ) -> Path:
    """Plot ``metric`` of every (case, engine) over the runs of a history file (x: run, with
    its short commit) to the PNG ``out``; default ``correct`` where the runs have it (the
    engines kind), else ``ms_median``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from experiments.evaluation.visualize import write_figure

    entries = history_log(path).load()
    if not entries:
        raise ValueError(f"{path}: no run recorded yet")
    if metric is None:
        metric = "correct" if any("correct" in v for v in entries[-1]["results"].values()) \
            else "ms_median"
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
                   "ms_median": "ms (median)"}.get(metric, metric))
    ax.set_title(f"suite {entries[-1].get('suite')}: {metric} over {len(entries)} runs")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return write_figure(fig, out, dpi=90)


def summary_markdown(record: Mapping) -> str:
    """A Markdown summary of a results record of any kind: a line of provenance, then the
    kind's table (engines: one row per (case, engine))."""
    kind = record.get("kind", "engines")
    machine_ = record.get("machine") or {}
    cores = machine_.get("cores", machine_.get("cpus", "?"))
    lines = [f"Suite `{record['suite']}`" + ("" if kind == "engines" else f" (kind {kind})")
             + f" ({record.get('git_commit') or 'no commit'}, {cores} cores, "
             f"{record.get('mitsuba_variant') or 'no variant recorded'})", ""]
    lines += kind_module(kind).summary(record)
    return "\n".join(lines) + "\n"
