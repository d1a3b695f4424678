"""Point files: the YAML that names a grid or a list of points (fixed, grid, points), read by
sweeps and benchmark suites alike, parsed into a :class:`SweepConfig` before any work
(:mod:`experiments.harness.plan` expands it into checked points).

A grid axis whose values are all mappings is a *bundle axis* (``case: [{name: wall-snb,
scene: wall}, ...]``): each bundle has a ``name``, unique on its axis, and point parameters;
the axis key is a label, not a parameter (a label may be a parameter's name, as ``engine``
is: its bundles then set that parameter themselves). A point takes one bundle of each bundle
axis and one value of each plain axis, merges them after ``fixed`` and a listed point, and
records its labels ({axis: bundle name}). A parameter is set in one place: one set by two
bundles that meet in a point, or by a bundle and ``fixed``, a plain axis or a listed point,
is refused with one line naming the file and both places. A benchmark suite also has
``kind``, ``repeats`` and ``settings``, which a sweep file may not use
(``docs/benchmarks.md``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
from collections.abc import Mapping
from pathlib import Path

from scenes.spec_values import file_kind

__all__ = ["SweepConfigError", "SweepConfig", "Bundle", "parse_sweep", "parse_suite",
           "load_sweep", "read_point_file", "is_bundle_axis"]

TOP_KEYS = ("name", "description", "fixed", "grid", "points")
#: the top-level keys only a benchmark suite has
BENCH_KEYS = ("kind", "repeats", "settings")
SUITE_KEYS = TOP_KEYS + BENCH_KEYS


#: a larger sweep is refused before its points are built (split it into several files)
MAX_POINTS = 100_000


class SweepConfigError(ValueError):
    """A sweep file that cannot run: one line naming the file, the place and what to write."""


@dataclasses.dataclass(frozen=True)
class Bundle:
    """One value of a bundle axis: its ``name`` (the point's label on that axis) and the point
    parameters it sets."""

    name: str
    params: dict

    def to_dict(self) -> dict:
        return {"name": self.name, **self.params}


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A parsed point file: ``grids`` are the grids (each maps an axis to its values, in
    order: parameter values, or :class:`Bundle` values on a bundle axis; their products are
    taken one after another), ``points`` the explicit points (each a mapping), ``source``
    names the file in messages. A benchmark suite also has ``kind``, ``repeats`` (None: the
    kind's default) and ``settings``; a sweep file has ``kind`` None. ``overrides``: later
    places override earlier ones instead of being refused (the old suite format's rule:
    defaults, then the case, then the engine)."""

    name: str
    description: str
    fixed: dict
    grids: tuple
    points: tuple
    source: str = "sweep"
    sha256: str = ""
    kind: str | None = None
    repeats: int | None = None
    settings: dict | None = None
    overrides: bool = False

    def to_dict(self) -> dict:
        """Plain, JSON-able form (what sweep.json records; a suite's also has kind, repeats
        and settings)."""
        grids = [{k: [v.to_dict() if isinstance(v, Bundle) else v for v in values]
                  for k, values in g.items()} for g in self.grids]
        out = {"name": self.name, "description": self.description, "fixed": self.fixed,
               "grid": grids[0] if len(grids) == 1 else grids,
               "points": [dict(p) for p in self.points], "source": self.source,
               "sha256": self.sha256}
        if self.kind is not None:
            out.update(kind=self.kind, repeats=self.repeats, settings=dict(self.settings or {}))
        return out


def _short(value, limit: int = 60) -> str:
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _plain(value, where: str, source: str, *, mappings: bool = False):
    """``value`` with tuples as lists; SweepConfigError for what a parameter cannot be (a
    mapping, unless ``mappings``: inside a bundle, where ``engine_options`` may be one; a
    date; None inside a list)."""
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{where}[{i}]", source, mappings=mappings)
                for i, v in enumerate(value)]
    if mappings and isinstance(value, Mapping) and all(isinstance(k, str) for k in value):
        return {k: _plain(v, f"{where}: {k}", source, mappings=True) for k, v in value.items()}
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise SweepConfigError(f"{source}: {where}: expected a number, a string, true/false or a "
                           f"list of numbers, got {_short(value)}")


def _by_name(value, where: str, source: str, expected: str) -> Mapping:
    """``value``, a mapping with string keys; SweepConfigError saying ``expected`` ("a mapping
    of parameter: value") otherwise."""
    if not isinstance(value, Mapping):
        raise SweepConfigError(f"{source}: {where}: expected {expected}, got {_short(value)}")
    for k in value:
        if not isinstance(k, str):
            raise SweepConfigError(f"{source}: {where}: parameter names are strings, got "
                                   f"{_short(k)}")
    return value


def _param_mapping(value, where: str, source: str, *, mappings: bool = False) -> dict:
    if value is None:
        return {}
    return {k: _plain(v, f"{where}: {k}", source, mappings=mappings)
            for k, v in _by_name(value, where, source, "a mapping of parameter: value").items()}


def parse_sweep(data, source: str = "sweep", sha256: str = "",
                default_name: str = "sweep") -> SweepConfig:
    """The sweep described by the mapping ``data`` (a parsed YAML document); SweepConfigError
    (one line naming ``source``) for a malformed one: unknown top-level keys (the bench-only
    kind, repeats and settings among them), a grid value that is not a non-empty list, a
    parameter set twice, nothing to run. Parameter names and values are checked by
    :func:`plan_points`."""
    return _parse(data, source, sha256, default_name, bench=False)


def parse_suite(data, source: str = "suite", sha256: str = "", default_name: str = "suite",
                *, overrides: bool = False) -> SweepConfig:
    """A benchmark suite: a point file (:func:`parse_sweep`'s rules) that may also have
    ``kind`` (a string, default ``engines``), ``repeats`` (an integer >= 1, None when left
    out) and ``settings`` (a mapping; the kind checks its keys), and may name no point at all
    (the kind says whether it needs some). ``overrides``: the old suite format's precedence
    (see :class:`SweepConfig`)."""
    return _parse(data, source, sha256, default_name, bench=True, overrides=overrides)


def _parse(data, source: str, sha256: str, default_name: str, *, bench: bool,
           overrides: bool = False) -> SweepConfig:
    keys = SUITE_KEYS if bench else TOP_KEYS
    what = "a suite" if bench else "a sweep file"
    if not isinstance(data, Mapping):
        raise SweepConfigError(f"{source}: expected a mapping with keys {', '.join(keys)}, "
                               f"got {file_kind(data)}")
    if not bench:
        only_bench = [k for k in data if k in BENCH_KEYS]
        if only_bench:
            raise SweepConfigError(f"{source}: {only_bench[0]} is a key of a benchmark suite "
                                   "(activestereo bench), not of a sweep file; a sweep file "
                                   f"has {', '.join(TOP_KEYS)}")
    unknown = [k for k in data if k not in keys]
    if unknown:
        raise SweepConfigError(f"{source}: unknown key {_short(unknown[0])}; {what} has "
                               f"{', '.join(keys)}")
    name = data.get("name", default_name)
    description = data.get("description", "")
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str):
            raise SweepConfigError(f"{source}: {key}: expected a string, got {_short(value)}")
    fixed = _param_mapping(data.get("fixed"), "fixed", source, mappings=bench)
    grid_raw = data.get("grid")
    if isinstance(grid_raw, list):
        if not grid_raw:
            raise SweepConfigError(f"{source}: empty grid: an empty list of grids; give at "
                                   "least one grid (param: [values])")
        grids = [_grid(g, f"grid[{i}]", fixed, source, overrides)
                 for i, g in enumerate(grid_raw)]
        wheres = [f"grid[{i}]" for i in range(len(grids))]
    elif grid_raw is None:
        grids, wheres = [], []
    else:
        grids, wheres = [_grid(grid_raw, "grid", fixed, source, overrides)], ["grid"]
    kept = [(g, w) for g, w in zip(grids, wheres, strict=True) if g]
    grids, wheres = ([g for g, _ in kept], [w for _, w in kept]) if kept else (
        ([{}], ["grid"]) if grids else ([], []))
    if not overrides:
        for grid, where in zip(grids, wheres, strict=True):
            _check_bundles(grid, where, source)
    # what each grid sets: parameter -> its place ("grid", "grid case[0] ('x')")
    setters = [_setters(g, w) for g, w in zip(grids, wheres, strict=True)]
    points_raw = data.get("points")
    if points_raw is not None and not isinstance(points_raw, list):
        raise SweepConfigError(f"{source}: points: expected a list of mappings, got "
                               f"{_short(points_raw)}")
    points = []
    for i, p in enumerate(points_raw or ()):
        point = _param_mapping(p, f"points[{i}]", source)
        for places in setters:
            both = [k for k in point if k in places]
            if both and not overrides:
                raise SweepConfigError(f"{source}: {both[0]} is set in both points[{i}] and "
                                       f"{places[both[0]]}; set it in one")
        points.append(point)
    if points_raw is not None and not points:
        raise SweepConfigError(f"{source}: points: empty list; give at least one point or "
                               "leave points out")
    if not bench and not any(setters) and not points:
        raise SweepConfigError(f"{source}: empty grid: nothing to run; give a grid "
                               "(param: [values]) or a list of points")
    n = (sum(math.prod(len(v) for v in g.values()) for g in grids) or 1) * max(1, len(points))
    if n > MAX_POINTS:
        raise SweepConfigError(f"{source}: {n} points, more than {MAX_POINTS}; split the grid "
                               "into several sweeps")
    bundle_keys = [k for g in grids for values in g.values() for b in values
                   if isinstance(b, Bundle) for k in b.params]
    _note_deprecated([*fixed, *(k for g in grids for k in g if not is_bundle_axis(g[k])),
                      *bundle_keys, *(k for q in points for k in q)], source)
    kind = repeats = settings = None
    if bench:
        kind = data.get("kind", "engines")
        if not isinstance(kind, str) or not kind:
            raise SweepConfigError(f"{source}: kind: expected a name such as engines, got "
                                   f"{_short(kind)}")
        repeats = data.get("repeats")
        if repeats is not None and (isinstance(repeats, bool) or not isinstance(repeats, int)
                                    or repeats < 1):
            raise SweepConfigError(f"{source}: repeats: expected an integer >= 1 (timed runs), "
                                   f"got {_short(repeats)}")
        settings = data.get("settings")
        if settings is None:
            settings = {}
        if not isinstance(settings, Mapping) or not all(isinstance(k, str) for k in settings):
            raise SweepConfigError(f"{source}: settings: expected a mapping of the kind's "
                                   f"settings (name: value), got {_short(settings)}")
        settings = {k: _plain(v, f"settings: {k}", source, mappings=True)
                    for k, v in settings.items()}
    return SweepConfig(name, description, fixed, tuple(grids), tuple(points), source, sha256,
                       kind, repeats, settings, overrides)


def is_bundle_axis(values) -> bool:
    """Whether a parsed grid axis's values are bundles."""
    return bool(values) and isinstance(values[0], Bundle)


def _place(where: str, axis: str, i: int, bundle: Bundle) -> str:
    return f"{where} {axis}[{i}] ({bundle.name!r})"


def _setters(grid: Mapping, where: str) -> dict:
    """parameter -> the first place of ``grid`` that sets it."""
    out = {}
    for axis, values in grid.items():
        if is_bundle_axis(values):
            for i, b in enumerate(values):
                for k in b.params:
                    out.setdefault(k, _place(where, axis, i, b))
        else:
            out.setdefault(axis, where)
    return out


def _check_bundles(grid: Mapping, where: str, source: str) -> None:
    """SweepConfigError when a point of ``grid`` would get one parameter from two places:
    bundles of two axes, or a bundle and a plain axis."""
    first: dict[str, tuple[str, str]] = {}  # parameter -> (axis, place)
    for axis, values in grid.items():
        if not is_bundle_axis(values):
            first.setdefault(axis, (axis, f"{where} (axis {axis})"))
    for axis, values in grid.items():
        if not is_bundle_axis(values):
            continue
        mine = {}
        for i, b in enumerate(values):
            for k in b.params:
                if k in first and first[k][0] != axis:
                    raise SweepConfigError(f"{source}: {k} is set in both {first[k][1]} and "
                                           f"{_place(where, axis, i, b)}, which make one "
                                           "point; set it in one")
                mine.setdefault(k, (axis, _place(where, axis, i, b)))
        for k, v in mine.items():
            first.setdefault(k, v)


def _note_deprecated(names, source: str) -> None:
    """One line on stderr for each deprecated parameter a point file names."""
    import sys

    from experiments.harness.parameters import DEPRECATED_PARAMETERS

    for name in dict.fromkeys(names):
        if name in DEPRECATED_PARAMETERS:
            print(f"note: {source}: parameter {name} is deprecated; write "
                  f"{DEPRECATED_PARAMETERS[name]} (it is read until 0.3.0)", file=sys.stderr)


def _bundles(values: list, where: str, fixed: Mapping, source: str,
             overrides: bool) -> tuple:
    """The bundles of one bundle axis (``where`` = "grid: case"), checked: each a mapping
    with a unique ``name`` string, no parameter also in ``fixed``."""
    out, seen = [], {}
    for i, b in enumerate(values):
        name = b.get("name")
        if not isinstance(name, str) or not name:
            raise SweepConfigError(f"{source}: {where}[{i}]: a bundle (a mapping on a grid "
                                   "axis) needs a name: a non-empty string, e.g. {name: "
                                   f"wall-snb, scene: wall}}; got {_short(dict(b))}")
        if name in seen:
            raise SweepConfigError(f"{source}: {where}[{i}]: the name {name!r} is used twice "
                                   f"on this axis (also {where}[{seen[name]}]); give each "
                                   "bundle its own name")
        seen[name] = i
        params = _param_mapping({k: v for k, v in b.items() if k != "name"},
                                f"{where}[{i}] ({name!r})", source, mappings=True)
        bundle = Bundle(name, params)
        if not overrides:
            both = [k for k in params if k in fixed]
            if both:
                axis_where, _, axis = where.rpartition(": ")
                raise SweepConfigError(f"{source}: {both[0]} is set in both fixed and "
                                       f"{_place(axis_where, axis, i, bundle)}; set it in one")
        out.append(bundle)
    return tuple(out)


def _grid(value, where: str, fixed: Mapping, source: str, overrides: bool = False) -> dict:
    """One grid {axis: (values...)}; SweepConfigError for what is not a mapping of non-empty
    lists, or a parameter also in ``fixed``. An axis whose values are all mappings is a
    bundle axis (values :class:`Bundle`)."""
    grid = {}
    for k, values in _by_name(value, where, source,
                              "a mapping of parameter: [values]").items():
        if not isinstance(values, list):
            raise SweepConfigError(f"{source}: {where}: {k}: expected a list of values, got "
                                   f"{_short(values)}; write {k}: [{_short(values, 20)}] or "
                                   "move it to fixed")
        if not values:
            raise SweepConfigError(f"{source}: {where}: {k}: empty list; give at least one "
                                   "value")
        if all(isinstance(v, Mapping) for v in values):
            grid[k] = _bundles(values, f"{where}: {k}", fixed, source, overrides)
            continue
        if k in fixed and not overrides:
            raise SweepConfigError(f"{source}: {k} is set in both fixed and {where}; set it in "
                                   "one")
        grid[k] = tuple(_plain(v, f"{where}: {k}[{i}]", source) for i, v in enumerate(values))
    return grid


def read_point_file(path: str | os.PathLike, source: str, what: str = "a YAML sweep file"):
    """(the parsed YAML document, sha256 of the file's bytes) of the point file ``path``
    (:func:`scenes.yaml_loader.parse_yaml`: no alias bombs or duplicate keys);
    SweepConfigError (one line naming ``source``) for text that is not UTF-8 or not YAML, or
    an empty file. OSError when it cannot be read."""
    from scenes.yaml_loader import parse_yaml

    raw = Path(path).read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise SweepConfigError(f"{source}: not UTF-8 text; pass {what}") from None
    try:
        data = parse_yaml(text, source)
    except ValueError as exc:
        raise SweepConfigError(str(exc)) from None
    if data is None:
        raise SweepConfigError(f"{source}: empty file; write a grid (param: [values]) or a "
                               "list of points")
    return data, hashlib.sha256(raw).hexdigest()


def _scene_files_beside(config: SweepConfig, folder: Path) -> SweepConfig:
    """``config`` with each ``scene`` (a YAML path) and ``pattern`` (``file:PATH``) that names
    a relative path found beside the sweep file (in ``folder``) but not from the current
    folder replaced by the absolute path (a shipped sweep names its files so, and runs from any
    folder)."""
    def beside(path: str) -> str | None:
        if os.path.isabs(path) or os.path.exists(path) or not (folder / path).exists():
            return None
        return str((folder / path).resolve())

    def fix(params: Mapping) -> dict:
        out = dict(params)
        name, pattern = params.get("scene"), params.get("pattern")
        if isinstance(name, str) and name.endswith((".yaml", ".yml")) and beside(name):
            out["scene"] = beside(name)
        if isinstance(pattern, str) and pattern.startswith("file:") and beside(pattern[5:]):
            out["pattern"] = "file:" + beside(pattern[5:])
        return out

    def fix_value(axis: str, v):
        if isinstance(v, Bundle):
            return Bundle(v.name, fix(v.params))
        return fix({axis: v})[axis] if axis in ("scene", "pattern") else v

    grids = tuple({axis: [fix_value(axis, v) for v in values] for axis, values in g.items()}
                  for g in config.grids)
    return dataclasses.replace(config, fixed=fix(config.fixed), grids=grids,
                               points=tuple(fix(pt) for pt in config.points))


def load_sweep(path: str | os.PathLike) -> SweepConfig:
    """Read and parse a sweep YAML file (:func:`scenes.yaml_loader.parse_yaml`: no alias bombs or
    duplicate keys); SweepConfigError (one line) if it is malformed. A scene file named by a
    relative path is looked up from the current folder, then beside the sweep file."""
    p = Path(path)
    source = f"sweep file {str(p)!r}"
    data, sha256 = read_point_file(p, source)
    return _scene_files_beside(parse_sweep(data, source, sha256, default_name=p.stem),
                               p.resolve().parent)
