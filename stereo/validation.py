"""Checks at the door, shared by every engine: one message per mistake, saying what to pass."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .cost_catalog import COSTS
from .numba_policy import FASTMATH

__all__ = ["COSTS", "Problem", "check_problem", "check_choice", "check_number"]

_DTYPES = (np.uint8, np.float32, np.float64)
_CENSUS_BITS = 64


@dataclass(frozen=True)
class Problem:
    """A validated matching problem.

    left, right: float32 (T, H, W) stacks in 8-bit grey levels (uint8 values kept, floats
    multiplied by 255); T = 1 for a single pair. wx, wy, wt: window (wt frames, the first wt
    of the stack). min_disp, max_disp: hypotheses d = min_disp .. max_disp - 1.
    integral: every grey level is an integer (8-bit data), so sums of costs are exact;
    grey_range: largest minus smallest grey level over both stacks.
    """

    left: np.ndarray
    right: np.ndarray
    wx: int
    wy: int
    wt: int
    min_disp: int
    max_disp: int
    cost: str
    integral: bool = False
    grey_range: float = 255.0

    @property
    def ndisp(self) -> int:
        return self.max_disp - self.min_disp

    @property
    def shape(self) -> tuple[int, int]:
        return self.left.shape[1], self.left.shape[2]


def _as_int(value, name: str) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    return int(value)


@njit(cache=True, fastmath=FASTMATH)
def _grey_kernel(src, out, scale):
    n_frac = 0
    for i in range(src.shape[0]):
        v = np.float32(src[i]) * np.float32(scale)
        out[i] = v
        n_frac += not (abs(v - np.rint(v)) <= np.float32(1e-3))  # NaN and inf count too
    return n_frac


def _to_grey(img: np.ndarray, name: str, engine: str):
    """float32 grey levels (floats times 255), whether all are integers, and their range.

    Floats within 1e-3 grey levels of an integer everywhere (8-bit data stored as k / 255)
    are snapped to the exact grey levels.
    """
    if img.dtype == np.uint8:  # exact grey levels already
        return img.astype(np.float32, order="C"), True, float(img.min()), float(img.max())
    src = np.ascontiguousarray(img).reshape(-1)
    out = np.empty(src.shape, np.float32)
    n_frac = _grey_kernel(src, out, 255.0)
    lo, hi = float(out.min()), float(out.max())
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise ValueError(f"{engine}: {name} contains NaN or inf; pass finite images "
                         "(fill holes first)")
    if n_frac == 0:
        np.rint(out, out=out)
    return out.reshape(img.shape), n_frac == 0, lo, hi


def check_problem(left, right, max_disp, window, *, min_disp=0, cost="sad",
                  spatial_only=False, default_wt=None, all_frames=False,
                  engine="engine") -> Problem:
    """Validate a matching call and return the :class:`Problem` the kernels take.

    Parameters
    ----------
    left, right : ndarray
        Rectified (H, W) images or (T, H, W) stacks, same shape and dtype: float32/float64
        in [0, 1] or uint8.
    max_disp : int
        One past the largest disparity: hypotheses d = min_disp .. max_disp - 1 (OpenCV's
        ``minDisparity + numDisparities``; Middlebury ``ndisp`` when min_disp = 0).
    window : tuple
        (wx, wy) or (wx, wy, wt); wx, wy odd. wt (frames, the first wt of the stack) may be
        None for "all frames".
    spatial_only : bool
        Reject stacks with more than one frame (for (H, W)-only engines).
    default_wt : int or None
        Frames used when ``window`` has two numbers (None: all frames).
    all_frames : bool
        Keep every frame of the stacks (else only the window's first wt).

    Raises
    ------
    ValueError
        With a message saying what was wrong and what to pass.
    """
    for name, img in (("left", left), ("right", right)):
        if not isinstance(img, np.ndarray):
            raise ValueError(f"{engine}: {name} must be a numpy array, got {type(img).__name__}")
        if img.dtype not in _DTYPES:
            raise ValueError(f"{engine}: {name} has dtype {img.dtype}; pass float32 images in "
                             "[0, 1] (float64 and uint8 are accepted too)")
    if left.dtype != right.dtype:
        raise ValueError(f"{engine}: left is {left.dtype} but right is {right.dtype}; pass "
                         "both images with the same dtype")
    if left.shape != right.shape:
        raise ValueError(f"{engine}: left has shape {left.shape} but right has {right.shape};"
                         " pass a rectified pair of the same size")
    allowed = (2,) if spatial_only else (2, 3)
    if left.ndim not in allowed:
        want = "(H, W) images" if spatial_only else "(H, W) images or (T, H, W) stacks"
        raise ValueError(f"{engine}: images have {left.ndim} dimensions {left.shape}; pass "
                         f"{want}")
    if left.ndim == 2:
        left, right = left[None], right[None]
    t_frames, h, w = left.shape
    if min(t_frames, h, w) < 1:
        raise ValueError(f"{engine}: empty images {left.shape}; pass non-empty images")

    if not isinstance(cost, str) or cost not in COSTS:
        raise ValueError(f"{engine}: unknown cost {cost!r}; pass one of {', '.join(COSTS)}")
    if not isinstance(window, (tuple, list)) or len(window) not in (2, 3):
        raise ValueError(f"{engine}: window must be (wx, wy) or (wx, wy, wt), got {window!r}")
    wx = _as_int(window[0], "window x size")
    wy = _as_int(window[1], "window y size")
    wt = window[2] if len(window) == 3 else default_wt
    wt = t_frames if wt is None else _as_int(wt, "window frame count")
    for name, size, limit in (("x", wx, w), ("y", wy, h)):
        if size < 1 or size % 2 == 0:
            raise ValueError(f"{engine}: window {name} size {size} must be odd and >= 1 "
                             "(e.g. 5)")
        if size > limit:
            raise ValueError(f"{engine}: window {name} size {size} is larger than the image "
                             f"({w}x{h}); pass a smaller window")
    if wt < 1 or wt > t_frames:
        raise ValueError(f"{engine}: window of {wt} frames but the stack has {t_frames}; pass "
                         f"1 <= wt <= {t_frames}")
    if COSTS[cost].needs_census and wx * wy - 1 > _CENSUS_BITS:
        raise ValueError(f"{engine}: census codes hold {_CENSUS_BITS} bits but a {wx}x{wy} "
                         "window needs " f"{wx * wy - 1}; pass a window of at most 65 pixels "
                         "(e.g. 7x9)")

    min_disp = _as_int(min_disp, "min_disp")
    max_disp = _as_int(max_disp, "max_disp")
    if min_disp < 0:
        raise ValueError(f"{engine}: min_disp={min_disp}; pass min_disp >= 0 (d = x_left - "
                         "x_right is never negative here)")
    if max_disp <= min_disp:
        raise ValueError(f"{engine}: max_disp={max_disp} must exceed min_disp={min_disp}; "
                         "disparities searched are min_disp .. max_disp - 1")
    if max_disp >= w:
        raise ValueError(f"{engine}: max_disp={max_disp} is not less than the image width {w};"
                         " pass a smaller max_disp")
    if not all_frames:
        left, right = left[:wt], right[:wt]
    gl, int_l, lo_l, hi_l = _to_grey(left, "left", engine)
    gr, int_r, lo_r, hi_r = _to_grey(right, "right", engine)
    return Problem(gl, gr, wx, wy, wt, min_disp, max_disp, cost, int_l and int_r,
                   max(hi_l, hi_r) - min(lo_l, lo_r))


def check_choice(value, name: str, choices, engine="engine"):
    """Raise ValueError unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{engine}: {name}={value!r}; pass one of "
                         f"{', '.join(repr(c) for c in choices)}")
    return value


def check_number(value, name: str, *, low=None, engine="engine", allow_none=False):
    """Raise ValueError unless ``value`` is a finite real number >= ``low``."""
    if value is None and allow_none:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise ValueError(f"{engine}: {name} must be a number, got {value!r}")
    value = float(value)
    if not np.isfinite(value) or (low is not None and value < low):
        lim = f" >= {low}" if low is not None else ""
        raise ValueError(f"{engine}: {name}={value}; pass a finite number{lim}")
    return value
