"""Planning a sweep: a parsed point file (:class:`~experiments.harness.pointfile.SweepConfig`)
expanded into its points in a fixed order, each checked, filled in and keyed by the point API
before any work, with the words that name a point in messages."""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Mapping, Sequence

from experiments.harness.pointfile import Bundle, SweepConfig, SweepConfigError, is_bundle_axis
from sim.io import json_text

__all__ = ["Point", "PointAPI", "runner_api", "expand", "expand_labelled", "check_names",
           "plan_points", "describe_point", "varying_keys"]


def expand_labelled(config: SweepConfig) -> list[tuple[dict, dict]]:
    """(raw parameters, labels) of every point of ``config``, in the expansion order of
    :func:`expand`; labels map each bundle axis to the name of the point's bundle ({} for a
    point of no bundle axis)."""
    combos = []
    for grid in config.grids or ({},):
        names = list(grid)
        for values in itertools.product(*grid.values()):
            params, labels = {}, {}
            for axis, v in zip(names, values, strict=True):
                if isinstance(v, Bundle):
                    labels[axis] = v.name
                    params.update(v.params)
                else:
                    params[axis] = v
            combos.append((params, labels))
    out = []
    for point in config.points or ({},):
        for combo, labels in combos:
            out.append(({**config.fixed, **point, **combo}, dict(labels)))
    return out


def expand(config: SweepConfig) -> list[dict]:
    """The points of ``config`` as raw parameter mappings (``fixed``, then a listed point, then
    one grid combination: its bundles merged in axis order, and its values), in the expansion
    order: listed points outer, then the grids one after another, each with its last key
    fastest."""
    return [raw for raw, _ in expand_labelled(config)]


def _text(value) -> str:
    return value if isinstance(value, str) else json_text(value, indent=None)


def varying_keys(config: SweepConfig) -> list[str]:
    """The parameters that ``config``'s listed points and its grids' plain axes set, in that
    order, each once."""
    return list(dict.fromkeys([*(k for p in config.points for k in p),
                               *(k for g in config.grids for k in g
                                 if not is_bundle_axis(g[k]))]))


def _varying(config: SweepConfig, raw: Mapping, labels: Mapping | None = None) -> str:
    """"pattern=gray, wt=3": the labels of a point and the values of ``raw`` that its grids'
    plain axes and the listed points set."""
    shown = [f"{k}={_text(v)}" for k, v in (labels or {}).items()]
    shown += [f"{k}={_text(raw[k])}" for k in varying_keys(config) if k in raw]
    return ", ".join(shown)


def describe_point(config: SweepConfig, point: Point) -> str:
    """"case=wall-snb, pattern=gray, wt=3": the labels and the filled-in values of the
    parameters that ``config``'s grid and listed points set."""
    return _varying(config, point.params, point.labels)


@dataclasses.dataclass(frozen=True)
class Point:
    """One point of a sweep: its place in the expansion order, its key, its filled-in
    parameters (every default present) and its labels ({bundle axis: bundle name})."""

    index: int
    key: str
    params: dict
    labels: dict = dataclasses.field(default_factory=dict)


def check_names(config: SweepConfig, known: Sequence[str], hint: str | None = None) -> None:
    """SweepConfigError naming the section (fixed, the grid or its bundle, the listed point)
    of the first parameter of ``config`` not in ``known`` (and ``hint``, default "known:
    NAMES")."""
    src = config.source
    sections = [("fixed", config.fixed)]
    for n, g in enumerate(config.grids):
        where = "grid" if len(config.grids) == 1 else f"grid[{n}]"
        plain = {k: v for k, v in g.items() if not is_bundle_axis(v)}
        sections.append((where, plain))
        for axis, values in g.items():
            if is_bundle_axis(values):
                sections += [(f"{where}: {axis}[{i}] ({b.name!r})", b.params)
                             for i, b in enumerate(values)]
    sections += [(f"points[{i}]", p) for i, p in enumerate(config.points)]
    for where, mapping in sections:
        for k in mapping:
            if k not in known:
                raise SweepConfigError(f"{src}: {where}: unknown parameter {k!r}; "
                                       + (hint or f"known: {', '.join(known)}"))


def plan_points(config: SweepConfig, api: PointAPI) -> list[Point]:
    """Every point of ``config`` checked and filled in, in the expansion order, before any
    work. SweepConfigError (one line naming the file, the place and the runner's message) for
    an unknown parameter (naming fixed, the grid, its bundle or the listed point), a point the
    runner refuses (naming its number, labels and grid values) and two points with the same
    parameters."""
    src = config.source

    def check(params: dict, where: str) -> dict:
        try:
            return api.check(dict(params))
        except (ValueError, TypeError) as exc:
            raise SweepConfigError(f"{src}: {where}: {' '.join(str(exc).split())}") from None

    if api.parameters is not None:  # unknown names first: the message names the section
        check_names(config, list(api.parameters))
    raws = expand_labelled(config)
    points, seen = [], {}
    for i, (raw, labels) in enumerate(raws):
        varying = _varying(config, raw, labels)
        where = f"point {i + 1} of {len(raws)}" + (f" ({varying})" if varying else "")
        filled = check(raw, where)
        key = api.key(filled)
        if key in seen:
            raise SweepConfigError(f"{src}: {where} has the same parameters as point "
                                   f"{seen[key] + 1}; remove the repeated value")
        seen[key] = i
        points.append(Point(i, key, filled, labels))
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
