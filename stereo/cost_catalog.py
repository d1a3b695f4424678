"""The matching costs: what each is, its kernel code, the largest window cost of integer grey
levels, its sub-pixel fit, the window statistics its kernels need and its default SGM
penalties (the kernels that compute them: :mod:`stereo.costs`; no numba here, so that
``stereo.COSTS`` is cheap to import).

For a left pixel (x, y) and disparity d, the window cost sums over the (wx, wy) window
centred on (x, y) in every one of the wt frames:

- ``sad``: sum |L - R|;  ``ssd``: sum (L - R)^2 (grey levels, squared for ssd);
- ``zncc``: 1 - zero-mean normalised cross-correlation over the whole (wx, wy, wt) window,
  in [0, 2]; a window whose grey-level variance is below 1e-6 counts as flat (correlation 0,
  cost 1);
- ``census``: per frame, the census code of the (wx, wy) window (one bit per neighbour,
  set where neighbour < centre; at most 64 bits), cost = Hamming distance of the left and
  right codes summed over the frames (no further aggregation).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["SAD", "SSD", "ZNCC", "CENSUS", "CostSpec", "COSTS", "cost_spec",
           "default_penalties", "worst_window_cost"]

# kernel codes of the costs (numba kernels branch on these; see COSTS)
SAD, SSD, ZNCC, CENSUS = 0, 1, 2, 3
_SUBPIXEL_FITS = ("equiangular", "parabola")


@dataclass(frozen=True)
class CostSpec:
    """Everything the engines need to know about one matching cost.

    name: the ``cost=`` option; kind: its kernel code (SAD, SSD, ZNCC or CENSUS: the
    branch of :func:`stereo.costs.accumulate` and :func:`stereo.costs.row_cost` that computes
    it).
    worst(wx, wy, wt, grey_max): the largest window cost over a (wx, wy, wt) window of
    integer grey levels whose range is at most grey_max, or None when the cost is not an
    integer there (then no key bits carry the disparity, see :func:`stereo.costs.row_cost`).
    subpixel: the fit ``subpixel=True`` means ("equiangular" or "parabola").
    needs_stats: the kernels take zncc window sums and inverse norms
    (:func:`stereo.costs.zncc_stats`).
    needs_census: the kernels take census codes (:func:`stereo.costs.census_codes`); such costs are
    already window costs, so they are not box-aggregated again.
    penalties(wx, wy, wt): default SGM (P1, P2) in the cost's units (window sums).
    summary: one line for help texts.
    """

    name: str
    kind: int
    worst: Callable[[int, int, int, int], int | None]
    subpixel: str
    needs_stats: bool
    needs_census: bool
    penalties: Callable[[int, int, int], tuple[float, float]]
    summary: str

    def __post_init__(self):
        if self.subpixel not in _SUBPIXEL_FITS:
            raise ValueError(f"cost {self.name!r}: subpixel={self.subpixel!r}; pass one of "
                             f"{', '.join(_SUBPIXEL_FITS)}")


# Default SGM penalties: SAD P1 = 8 n, P2 = 32 n for n = wx * wy * wt window pixels (OpenCV's
# advice); the other costs take the same fractions (8/85, 32/85) of a random mismatch's
# expected cost: SSD 255^2 / 6 per pixel (rounded to integers, like the SAD values), census
# half the code bits per frame, zncc 1.

def _sad_penalties(wx, wy, wt):
    n = wx * wy * wt
    return 8.0 * n, 32.0 * n


def _ssd_penalties(wx, wy, wt):
    m = 255.0 ** 2 / 6.0 * (wx * wy * wt)
    return float(round(8.0 / 85.0 * m)), float(round(32.0 / 85.0 * m))


def _zncc_penalties(wx, wy, wt):
    m = 1.0
    return 8.0 / 85.0 * m, 32.0 / 85.0 * m


def _census_penalties(wx, wy, wt):
    m = 0.5 * (wx * wy - 1) * wt
    return 8.0 / 85.0 * m, 32.0 / 85.0 * m


COSTS: dict[str, CostSpec] = {
    spec.name: spec for spec in (
        CostSpec("sad", SAD, lambda wx, wy, wt, g: g * wx * wy * wt, "equiangular", False,
                 False, _sad_penalties, "sum of absolute differences (the paper's)"),
        CostSpec("ssd", SSD, lambda wx, wy, wt, g: g * g * wx * wy * wt, "parabola", False,
                 False, _ssd_penalties, "sum of squared differences"),
        CostSpec("zncc", ZNCC, lambda wx, wy, wt, g: None, "parabola", True, False,
                 _zncc_penalties, "1 - zero-mean normalised cross-correlation, in [0, 2]"),
        CostSpec("census", CENSUS, lambda wx, wy, wt, g: (wx * wy - 1) * wt, "equiangular",
                 False, True, _census_penalties,
                 "Hamming distance of census codes, summed over frames"),
    )
}


def cost_spec(name: str, engine: str = "engine") -> CostSpec:
    """The :class:`CostSpec` of cost ``name``; ValueError listing :data:`COSTS` if unknown."""
    spec = COSTS.get(name) if isinstance(name, str) else None
    if spec is None:
        raise ValueError(f"{engine}: unknown cost {name!r}; pass one of {', '.join(COSTS)}")
    return spec


def default_penalties(cost: str, wx: int, wy: int, wt: int) -> tuple[float, float]:
    """Default SGM (P1, P2) of ``cost`` for a (wx, wy, wt) window, in the cost's units
    (window sums); see :attr:`CostSpec.penalties`."""
    return cost_spec(cost, "default_penalties").penalties(wx, wy, wt)


def worst_window_cost(pb) -> int | None:
    """The largest window cost of a validated problem's integer grey levels (None: the cost
    is not an integer)."""
    return COSTS[pb.cost].worst(pb.wx, pb.wy, pb.wt, int(np.ceil(pb.grey_range)))
