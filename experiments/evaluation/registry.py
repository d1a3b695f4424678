"""The registry of metrics: one :class:`Metric` per key of a scored region, with its
computation, unit, direction and default tolerance. Every consumer reads it: the scoring
(:func:`experiments.evaluation.metrics.evaluate_pixels` computes every registered metric), the
regions of a point's row (``region``), ``activestereo compare`` (``better``, ``tolerance``, how a
value is shown), ``eval``'s summaries and the lab sweeps (``summary``), and the plots (rates in
percent). Adding a metric is one :func:`register_metric` call here and its definition in
``docs/evaluation.md``.

A metric is computed from the :class:`PixelErrors` of one region's evaluated pixels. Metrics
with a threshold (``bad_T``, ``bad_all_T``, ``totbad_T``) are families: one key per threshold
asked for (``bad_1_0`` for 1 px, :func:`threshold_key`); the registry holds their entries at the
default thresholds, and :func:`metric` describes any other.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = ["QUANTILES", "KITTI_ABS_PX", "KITTI_REL", "threshold_key", "Metric", "PixelErrors",
           "METRICS", "THRESHOLD_FAMILIES", "DEFAULT_THRESHOLDS", "register_metric", "metric",
           "region_keys", "summary_keys", "default_tolerances", "UNITS", "FAMILY_KEYS"]

#: the bad-pixel thresholds of a result unless others are asked for, px
DEFAULT_THRESHOLDS = (0.5, 1.0, 2.0, 4.0)
QUANTILES = (50, 90, 95, 99)  # a50, a90, a95, a99 (percent)
KITTI_ABS_PX = 3.0
KITTI_REL = 0.05
#: unit -> (factor, decimals, suffix of a value, suffix of a tolerance): how a comparison shows
#: a value (``activestereo compare``)
UNITS = {"fraction": (100.0, 2, " %", " pt"), "px": (1.0, 3, " px", " px"),
         "m": (1000.0, 1, " mm", " mm"), "ratio": (1.0, 4, "", ""),
         "pixels": (1.0, 0, " px", " px")}
#: unit -> (factor, decimals, suffix): how a summary shows a value (``activestereo eval``)
SUMMARY_UNITS = {"fraction": (100.0, 1, " %"), "px": (1.0, 3, " px"), "m": (1.0, 4, " m"),
                 "ratio": (1.0, 4, ""), "pixels": (1.0, 0, " px")}

nan, inf = float("nan"), float("inf")


def threshold_key(t: float) -> str:
    """Metric-name suffix of threshold ``t``: 0.5 -> ``"0_5"``, 1 -> ``"1_0"``."""
    return f"{float(t)}".replace(".", "_").replace("-", "m")


@dataclass(frozen=True, eq=False)
class PixelErrors:
    """What a metric is computed from, over one region's evaluated pixels: the estimates
    (float64, px, clipped when a clip was asked for) and their ground truth at the estimated
    pixels, ``error = estimate - gt``, the sorted ``|error|``, the counts, and the camera-z
    depths of both (metres; None without a calibration) where ``d + doffs > 0`` for both."""

    estimate: np.ndarray
    gt: np.ndarray
    error: np.ndarray
    abs_error: np.ndarray
    n_evaluated: int
    n_estimated: int
    depth_estimate: np.ndarray | None = None
    depth_gt: np.ndarray | None = None
    depth_within_1: np.ndarray | None = None  # of the depths: |error| <= 1 px

    @property
    def n_missing(self) -> int:
        return self.n_evaluated - self.n_estimated

    def share(self, num: int, of: str, empty: float) -> float:
        """``num`` / n_estimated (``of="estimated"``) or / n_evaluated, ``empty`` if 0."""
        den = self.n_estimated if of == "estimated" else self.n_evaluated
        return float(num) / den if den > 0 else empty

    @cached_property
    def sorted_abs_error(self) -> np.ndarray:
        return np.sort(self.abs_error)

    @property
    def depth_error(self) -> np.ndarray | None:
        return None if self.depth_estimate is None else self.depth_estimate - self.depth_gt


@dataclass(frozen=True)
class Metric:
    """One key of a scored region: its ``label`` (a short heading), ``unit`` ("fraction":
    shown in percent; "px"; "m"; "pixels": a count; "ratio"), ``better`` (+1 higher is better,
    -1 lower, 0 neither), the one-line ``definition`` (as docs/evaluation.md), its ``compute``
    (PixelErrors -> float; None for the counts, which evaluate_pixels sets itself), the default
    absolute ``tolerance`` of ``activestereo compare`` (in the unit; None: not compared unless a
    tolerances file names it), ``region`` (kept in every region of a point's row: runner,
    bench, sweep), ``summary`` (a column of eval's summaries and the lab sweeps), ``depth``
    (needs a calibration)."""

    name: str
    label: str
    unit: str
    better: int
    definition: str
    compute: Callable[[PixelErrors], float] | None = None
    tolerance: float | None = None
    region: bool = False
    summary: bool = False
    depth: bool = False

    def __post_init__(self):
        if self.unit not in UNITS:
            raise ValueError(f"metric {self.name}: unit must be one of {', '.join(UNITS)}, got "
                             f"{self.unit!r}")
        if self.better not in (-1, 0, 1):
            raise ValueError(f"metric {self.name}: better must be +1, -1 or 0")

    @property
    def percent(self) -> bool:
        """Whether the metric is a rate in [0, 1], shown in percent."""
        return self.unit == "fraction"

    def show(self, value: float | None, *, summary: bool = False, suffix: bool = True) -> str:
        """``value`` as a comparison shows it ("97.90 %", "0.123 px", "6.1 mm") or, with
        ``summary``, as a summary does ("97.9 %", "0.123 px", "0.0061 m"); ``suffix``: with
        its unit. "-" for None."""
        if value is None:
            return "-"
        factor, digits, unit = (SUMMARY_UNITS[self.unit] if summary else UNITS[self.unit][:3])
        return f"{value * factor:.{digits}f}{unit if suffix else ''}"

    @property
    def heading(self) -> str:
        """The column heading of a summary table: label and unit ("coverage %", "rms px")."""
        return f"{self.label}{SUMMARY_UNITS[self.unit][2]}"

    def show_tolerance(self, tolerance: float | None) -> str:
        """A tolerance as compare shows it ("0.5 pt", "0.05 px", "2 mm")."""
        if tolerance is None:
            return "-"
        factor, _, _, suffix = UNITS[self.unit]
        return f"{tolerance * factor:g}{suffix}"


@dataclass(frozen=True)
class ThresholdFamily:
    """Metrics with a threshold ``t`` px: key ``{prefix}_{threshold_key(t)}``, computed by
    ``compute(errors, t)``; ``region`` / ``summary`` / ``tolerance`` hold for the thresholds in
    ``region_at`` / ``summary_at`` (None: every threshold asked for) / ``tolerance_at``;
    ``{t}`` in ``definition`` stands for the threshold."""

    prefix: str
    label: str
    better: int
    definition: str
    compute: Callable[[PixelErrors, float], float]
    region_at: tuple[float, ...] = ()
    summary_at: tuple[float, ...] | None = ()
    tolerance_at: tuple[tuple[float, float], ...] = ()

    def key(self, t: float) -> str:
        return f"{self.prefix}_{threshold_key(t)}"

    def at(self, t: float) -> Metric:
        """The Metric of threshold ``t``."""
        tol = dict(self.tolerance_at).get(float(t))
        summary = self.summary_at is None or float(t) in self.summary_at
        return Metric(self.key(t), f"{self.label}-{t:g}", "fraction", self.better,
                      self.definition.replace("{t}", f"{t:g}"),
                      compute=lambda e, t=float(t): self.compute(e, t), tolerance=tol,
                      region=float(t) in self.region_at, summary=summary)


def _quantile(q: int) -> Callable[[PixelErrors], float]:
    def compute(e: PixelErrors) -> float:
        n = e.n_estimated
        return float(e.sorted_abs_error[min(n * q // 100, n - 1)]) if n else inf
    return compute


def _kitti_outliers(e: PixelErrors) -> int:
    with np.errstate(divide="ignore", invalid="ignore"):
        outlier = (e.abs_error > KITTI_ABS_PX) & (e.abs_error / np.abs(e.gt) > KITTI_REL)
    return int(np.count_nonzero(outlier))


def _depth(fn: Callable[[np.ndarray, np.ndarray], float]) -> Callable[[PixelErrors], float]:
    def compute(e: PixelErrors) -> float:
        dz = e.depth_error
        return fn(dz, e.depth_gt) if dz.size else inf
    return compute


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values * values))) if values.size else inf


def _bad(e: PixelErrors, t: float) -> int:
    return int(np.count_nonzero(e.abs_error > t))


THRESHOLD_FAMILIES: dict[str, ThresholdFamily] = {f.prefix: f for f in (
    ThresholdFamily("bad", "bad", -1, "#(|e| > {t}) / n_estimated (ETH3D); 1 when nothing is "
                    "estimated", lambda e, t: e.share(_bad(e, t), "estimated", 1.0),
                    region_at=DEFAULT_THRESHOLDS, summary_at=None,
                    tolerance_at=((1.0, 0.005), (2.0, 0.005))),
    ThresholdFamily("bad_all", "bad-all", -1, "#(|e| > {t}) / n_evaluated (Middlebury bad, holes "
                    "not counted)", lambda e, t: e.share(_bad(e, t), "evaluated", nan)),
    ThresholdFamily("totbad", "totbad", -1, "bad-all-{t} + invalid (Middlebury totbad, holes "
                    "count as errors)",
                    lambda e, t: e.share(_bad(e, t) + e.n_missing, "evaluated", nan),
                    region_at=(1.0,)),
)}

#: name -> Metric, in the order reports show them (threshold families at the default
#: thresholds); :func:`register_metric` adds one
METRICS: dict[str, Metric] = {}


def register_metric(m: Metric) -> Metric:
    """Add ``m`` to :data:`METRICS` (every result then holds it; ValueError for a name in
    use). Returns it."""
    if m.name in METRICS or any(m.name.startswith(p + "_") for p in THRESHOLD_FAMILIES):
        raise ValueError(f"metric {m.name!r} is already registered; pick another name")
    METRICS[m.name] = m
    return m


def metric(name: str) -> Metric:
    """The Metric ``name``: a registered one, or a threshold family's (``bad_3_0``). KeyError
    naming the known ones otherwise."""
    if name in METRICS:
        return METRICS[name]
    for prefix in sorted(THRESHOLD_FAMILIES, key=len, reverse=True):
        rest = name[len(prefix) + 1:] if name.startswith(prefix + "_") else None
        if rest and all(c.isdigit() or c == "_" for c in rest) and rest.count("_") == 1:
            return THRESHOLD_FAMILIES[prefix].at(float(rest.replace("_", ".")))
    raise KeyError(f"unknown metric {name!r}; known: {', '.join(METRICS)}")


def region_keys() -> tuple[str, ...]:
    """The keys a point's row keeps per region."""
    return tuple(k for k, m in METRICS.items() if m.region)


def summary_keys(thresholds=DEFAULT_THRESHOLDS, *, depth: bool = True) -> tuple[str, ...]:
    """The columns of a summary (eval, the lab sweeps), bad-T at ``thresholds``; the depth
    metrics only with ``depth``."""
    out = []
    for k, m in METRICS.items():
        if k == "coverage" and m.summary:
            out.append(k)
            out += [THRESHOLD_FAMILIES["bad"].key(t) for t in thresholds]
        elif m.summary and k not in out and not k.startswith("bad_") and (depth or not m.depth):
            out.append(k)
    return tuple(out)


def default_tolerances() -> dict[str, float]:
    """{metric: absolute tolerance} of ``activestereo compare`` (in each metric's unit)."""
    return {k: m.tolerance for k, m in METRICS.items() if m.tolerance is not None}


for _m in (
    Metric("correct", "correct", "fraction", +1, "1 - totbad_1_0: evaluated pixels estimated "
           "within 1 px, holes count as wrong",
           lambda e: 1.0 - e.share(_bad(e, 1.0) + e.n_missing, "evaluated", nan)
           if e.n_evaluated else nan, tolerance=0.005, region=True),
    Metric("coverage", "coverage", "fraction", +1, "n_estimated / n_evaluated",
           lambda e: e.share(e.n_estimated, "evaluated", nan), tolerance=0.005, region=True,
           summary=True),
    *(THRESHOLD_FAMILIES["bad"].at(t) for t in DEFAULT_THRESHOLDS),
    Metric("rms", "rms", "px", -1, "sqrt(mean e^2) over estimated pixels; inf when nothing is "
           "estimated", lambda e: float(np.sqrt(np.mean(e.error * e.error))) if e.n_estimated
           else inf, tolerance=0.05, region=True, summary=True),
    Metric("rms_within_1", "rms within 1", "px", -1, "sqrt(mean e^2) over estimated pixels "
           "with |e| <= 1 px (the sub-pixel error of the right matches); inf when none",
           lambda e: _rms(e.error[e.abs_error <= 1.0]), region=True),
    Metric("avgerr", "avgerr", "px", -1, "mean |e| over estimated pixels; inf when nothing is "
           "estimated", lambda e: float(e.abs_error.mean()) if e.n_estimated else inf,
           tolerance=0.02, region=True, summary=True),
    Metric("bias", "bias", "px", 0, "mean e (signed: estimate - gt) over estimated pixels; NaN "
           "when none", lambda e: float(e.error.mean()) if e.n_estimated else nan, region=True),
    Metric("invalid", "invalid", "fraction", -1, "n_missing / n_evaluated (Middlebury invalid)",
           lambda e: e.share(e.n_missing, "evaluated", nan), region=True),
    *(THRESHOLD_FAMILIES[p].at(t) for p in ("bad_all", "totbad") for t in DEFAULT_THRESHOLDS),
    *(Metric(f"a{q}", f"a{q}", "px", -1, f"sorted |e| at index floor(n_estimated * {q} / 100), "
             "clamped to n - 1", _quantile(q), region=q == 90) for q in QUANTILES),
    Metric("d1", "D1", "fraction", -1, "#(|e| > 3 and |e| / |gt| > 0.05) / n_estimated (KITTI "
           "D1)", lambda e: e.share(_kitti_outliers(e), "estimated", 1.0), region=True),
    Metric("d1_total", "D1 total", "fraction", -1, "(#D1 outliers + n_missing) / n_evaluated "
           "(holes count as outliers)",
           lambda e: e.share(_kitti_outliers(e) + e.n_missing, "evaluated", nan)),
    Metric("depth_rms_m", "depth rms", "m", -1, "sqrt(mean (Z_est - Z_gt)^2), Z = f B / (d + "
           "doffs)", _depth(lambda dz, z: float(np.sqrt(np.mean(dz * dz)))), tolerance=0.002,
           region=True, summary=True, depth=True),
    Metric("depth_rms_within_1_m", "depth rms within 1", "m", -1, "sqrt(mean (Z_est - "
           "Z_gt)^2) over the pixels of rms_within_1 (|e| <= 1 px)",
           lambda e: inf if e.depth_estimate is None else _rms(
               e.depth_error[e.depth_within_1]), region=True, depth=True),
    Metric("depth_avgerr_m", "depth avgerr", "m", -1, "mean |Z_est - Z_gt|",
           _depth(lambda dz, z: float(np.mean(np.abs(dz)))), depth=True),
    Metric("depth_rel", "depth rel", "ratio", -1, "mean |Z_est - Z_gt| / Z_gt",
           _depth(lambda dz, z: float(np.mean(np.abs(dz) / z))), depth=True),
    Metric("n_evaluated", "evaluated px", "pixels", 0, "evaluated pixels (finite GT, in the "
           "mask)", region=True),
    Metric("n_estimated", "estimated px", "pixels", 0, "evaluated pixels with an estimate",
           region=True),
):
    METRICS[_m.name] = _m
del _m
#: the registry's entries of the threshold families (at the default thresholds)
FAMILY_KEYS = frozenset(f.key(t) for f in THRESHOLD_FAMILIES.values() for t in DEFAULT_THRESHOLDS)
