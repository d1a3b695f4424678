"""Point files: the YAML that names a grid or a list of points (fixed, grid, points), read by
sweeps and benchmark suites alike; parsed, expanded and checked before any work."""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from sim.io import json_text

__all__ = ["SweepConfigError", "SweepConfig", "Point", "PointAPI", "runner_api", "parse_sweep",
           "load_sweep", "expand", "plan_points", "describe_point"]

TOP_KEYS = ("name", "description", "fixed", "grid", "points")


#: a larger sweep is refused before its points are built (split it into several files)
MAX_POINTS = 100_000


class SweepConfigError(ValueError):
    """A sweep file that cannot run: one line naming the file, the place and what to write."""


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A parsed sweep file: ``grids`` are the grids (each maps a parameter to its values, in
    order; their products are taken one after another), ``points`` the explicit points (each a
    mapping), ``source`` names the file in messages."""

    name: str
    description: str
    fixed: dict
    grids: tuple
    points: tuple
    source: str = "sweep"
    sha256: str = ""

    def to_dict(self) -> dict:
        """Plain, JSON-able form (what sweep.json records)."""
        grids = [{k: list(v) for k, v in g.items()} for g in self.grids]
        return {"name": self.name, "description": self.description, "fixed": self.fixed,
                "grid": grids[0] if len(grids) == 1 else grids,
                "points": [dict(p) for p in self.points], "source": self.source,
                "sha256": self.sha256}


def _short(value, limit: int = 60) -> str:
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _plain(value, where: str, source: str):
    """``value`` with tuples as lists; SweepConfigError for what a parameter cannot be (a
    mapping, a date, None inside a list)."""
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{where}[{i}]", source) for i, v in enumerate(value)]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise SweepConfigError(f"{source}: {where}: expected a number, a string, true/false or a "
                           f"list of numbers, got {_short(value)}")


def _param_mapping(value, where: str, source: str) -> dict:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise SweepConfigError(f"{source}: {where}: expected a mapping of parameter: value, "
                               f"got {_short(value)}")
    out = {}
    for k, v in value.items():
        if not isinstance(k, str):
            raise SweepConfigError(f"{source}: {where}: parameter names are strings, got "
                                   f"{_short(k)}")
        out[k] = _plain(v, f"{where}: {k}", source)
    return out


def parse_sweep(data, source: str = "sweep", sha256: str = "",
                default_name: str = "sweep") -> SweepConfig:
    """The sweep described by the mapping ``data`` (a parsed YAML document); SweepConfigError
    (one line naming ``source``) for a malformed one: unknown top-level keys, a grid value that
    is not a non-empty list, a parameter set twice, nothing to run. Parameter names and values
    are checked by :func:`plan_points`."""
    if not isinstance(data, Mapping):
        raise SweepConfigError(f"{source}: expected a mapping with keys {', '.join(TOP_KEYS)}, "
                               f"got {_short(data)}")
    unknown = [k for k in data if k not in TOP_KEYS]
    if unknown:
        raise SweepConfigError(f"{source}: unknown key {_short(unknown[0])}; a sweep file has "
                               f"{', '.join(TOP_KEYS)}")
    name = data.get("name", default_name)
    description = data.get("description", "")
    for key, value in (("name", name), ("description", description)):
        if not isinstance(value, str):
            raise SweepConfigError(f"{source}: {key}: expected a string, got {_short(value)}")
    fixed = _param_mapping(data.get("fixed"), "fixed", source)
    grid_raw = data.get("grid")
    if isinstance(grid_raw, list):
        if not grid_raw:
            raise SweepConfigError(f"{source}: empty grid: an empty list of grids; give at "
                                   "least one grid (param: [values])")
        grids = [_grid(g, f"grid[{i}]", fixed, source) for i, g in enumerate(grid_raw)]
    elif grid_raw is None:
        grids = []
    else:
        grids = [_grid(grid_raw, "grid", fixed, source)]
    grids = [g for g in grids if g] or ([{}] if grids else [])
    grid_keys = {k for g in grids for k in g}
    points_raw = data.get("points")
    if points_raw is not None and not isinstance(points_raw, list):
        raise SweepConfigError(f"{source}: points: expected a list of mappings, got "
                               f"{_short(points_raw)}")
    points = []
    for i, p in enumerate(points_raw or ()):
        point = _param_mapping(p, f"points[{i}]", source)
        both = [k for k in point if k in grid_keys]
        if both:
            raise SweepConfigError(f"{source}: {both[0]} is set in both points[{i}] and grid; "
                                   "set it in one")
        points.append(point)
    if points_raw is not None and not points:
        raise SweepConfigError(f"{source}: points: empty list; give at least one point or "
                               "leave points out")
    if not grid_keys and not points:
        raise SweepConfigError(f"{source}: empty grid: nothing to run; give a grid "
                               "(param: [values]) or a list of points")
    n = (sum(math.prod(len(v) for v in g.values()) for g in grids) or 1) * max(1, len(points))
    if n > MAX_POINTS:
        raise SweepConfigError(f"{source}: {n} points, more than {MAX_POINTS}; split the grid "
                               "into several sweeps")
    _note_deprecated([*fixed, *(k for g in grids for k in g), *(k for q in points for k in q)],
                     source)
    return SweepConfig(name, description, fixed, tuple(grids), tuple(points), source, sha256)


def _note_deprecated(names, source: str) -> None:
    """One line on stderr for each deprecated parameter a point file names."""
    import sys

    from experiments.harness.parameters import DEPRECATED_PARAMETERS

    for name in dict.fromkeys(names):
        if name in DEPRECATED_PARAMETERS:
            print(f"note: {source}: parameter {name} is deprecated; write "
                  f"{DEPRECATED_PARAMETERS[name]} (it is read until 0.3.0)", file=sys.stderr)


def _grid(value, where: str, fixed: Mapping, source: str) -> dict:
    """One grid {param: (values...)}; SweepConfigError for what is not a mapping of non-empty
    lists, or a parameter also in ``fixed``."""
    if not isinstance(value, Mapping):
        raise SweepConfigError(f"{source}: {where}: expected a mapping of parameter: [values], "
                               f"got {_short(value)}")
    grid = {}
    for k, values in value.items():
        if not isinstance(k, str):
            raise SweepConfigError(f"{source}: {where}: parameter names are strings, got "
                                   f"{_short(k)}")
        if not isinstance(values, list):
            raise SweepConfigError(f"{source}: {where}: {k}: expected a list of values, got "
                                   f"{_short(values)}; write {k}: [{_short(values, 20)}] or "
                                   "move it to fixed")
        if not values:
            raise SweepConfigError(f"{source}: {where}: {k}: empty list; give at least one "
                                   "value")
        if k in fixed:
            raise SweepConfigError(f"{source}: {k} is set in both fixed and {where}; set it in "
                                   "one")
        grid[k] = tuple(_plain(v, f"{where}: {k}[{i}]", source) for i, v in enumerate(values))
    return grid


def load_sweep(path: str | os.PathLike) -> SweepConfig:
    """Read and parse a sweep YAML file (:func:`scenes.yaml_loader.parse_yaml`: no alias bombs or
    duplicate keys); SweepConfigError (one line) if it is malformed."""
    from scenes.yaml_loader import parse_yaml

    p = Path(path)
    source = f"sweep file {str(p)!r}"
    raw = p.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise SweepConfigError(f"{source}: not UTF-8 text; pass a YAML sweep file") from None
    try:
        data = parse_yaml(text, source)
    except ValueError as exc:
        raise SweepConfigError(str(exc)) from None
    if data is None:
        raise SweepConfigError(f"{source}: empty file; write a grid (param: [values]) or a "
                               "list of points")
    return parse_sweep(data, source, hashlib.sha256(raw).hexdigest(), default_name=p.stem)


def expand(config: SweepConfig) -> list[dict]:
    """The points of ``config`` as raw parameter mappings (``fixed``, then a listed point, then
    one grid combination), in the expansion order: listed points outer, then the grids one
    after another, each with its last key fastest."""
    combos = []
    for grid in config.grids or ({},):
        names = list(grid)
        combos += [dict(zip(names, values, strict=True))
                   for values in itertools.product(*grid.values())]
    out = []
    for point in config.points or ({},):
        for combo in combos:
            out.append({**config.fixed, **point, **combo})
    return out


def _varying(config: SweepConfig, raw: Mapping) -> str:
    """"pattern=gray, wt=3": the values of ``raw`` that its grids and listed points set."""
    keys = list(dict.fromkeys([*(k for p in config.points for k in p),
                               *(k for g in config.grids for k in g)]))
    shown = [f"{k}={raw[k] if isinstance(raw[k], str) else json_text(raw[k], indent=None)}"
             for k in keys if k in raw]
    return ", ".join(shown)


def describe_point(config: SweepConfig, point: Point) -> str:
    """"pattern=gray, wt=3": the filled-in values of the parameters that ``config``'s grid and
    listed points set."""
    return _varying(config, point.params)


@dataclasses.dataclass(frozen=True)
class Point:
    """One point of a sweep: its place in the expansion order, its key and its filled-in
    parameters (every default present)."""

    index: int
    key: str
    params: dict


def plan_points(config: SweepConfig, api: PointAPI) -> list[Point]:
    """Every point of ``config`` checked and filled in, in the expansion order, before any
    work. SweepConfigError (one line naming the file, the place and the runner's message) for
    an unknown parameter (naming fixed, the grid or the listed point), a point the runner
    refuses (naming its number and grid values) and two points with the same parameters."""
    src = config.source

    def check(params: dict, where: str) -> dict:
        try:
            return api.check(dict(params))
        except (ValueError, TypeError) as exc:
            raise SweepConfigError(f"{src}: {where}: {' '.join(str(exc).split())}") from None

    if api.parameters is not None:  # unknown names first: the message names the section
        known = list(api.parameters)
        sections = [("fixed", config.fixed)]
        sections += [("grid" if len(config.grids) == 1 else f"grid[{n}]", g)
                     for n, g in enumerate(config.grids)]
        sections += [(f"points[{i}]", p) for i, p in enumerate(config.points)]
        for where, mapping in sections:
            for k in mapping:
                if k not in api.parameters:
                    raise SweepConfigError(f"{src}: {where}: unknown parameter {k!r}; known: "
                                           f"{', '.join(known)}")
    raws = expand(config)
    points, seen = [], {}
    for i, raw in enumerate(raws):
        where = f"point {i + 1} of {len(raws)}" + (f" ({_varying(config, raw)})"
                                                    if _varying(config, raw) else "")
        filled = check(raw, where)
        key = api.key(filled)
        if key in seen:
            raise SweepConfigError(f"{src}: {where} has the same parameters as point "
                                   f"{seen[key] + 1}; remove the repeated value")
        seen[key] = i
        points.append(Point(i, key, filled))
    return points


@dataclasses.dataclass(frozen=True)
class PointAPI:
    """What a sweep calls: ``check(params) -> filled-in params`` (ValueError, one line),
    ``key(filled) -> str``, ``run(filled) -> row`` (picklable: it runs in workers) and,
    optionally, the known ``parameters`` (names)."""

    check: Callable[[dict], dict]
    key: Callable[[dict], str]
    run: Callable[[dict], dict]
    parameters: Sequence[str] | None = None  # the known parameter names, if the API has them


def runner_api(*, cache: bool = True) -> PointAPI:
    """The project's point runner (:mod:`experiments.harness.point`); ``cache``: use the render
    cache."""
    import functools

    from experiments.harness.parameters import PARAMETERS, check_point, point_key
    from experiments.harness.point import run_point

    run = run_point if cache else functools.partial(run_point, cache=False)
    return PointAPI(check_point, point_key, run, tuple(PARAMETERS))
