"""Engine registry for the command line and the harness (see notes: rig contract).

``run_engine(name, left, right, max_disp=..., **options)`` returns float32 (H, W) left
disparity, NaN = invalid. ``left`` / ``right`` are float32 (H, W) images or (T, H, W) stacks;
spatial engines match frame 0 of a stack, space-time engines (:data:`SPACETIME_ENGINES`)
use every frame (or the first wt of a (wx, wy, wt) window). Options are the keyword
arguments of the engine's function; the OpenCV engines take ``window=(b, b)`` for their block
size and ``lr_check`` / ``lr_tolerance`` for disp12MaxDiff, like the others.
"""

from __future__ import annotations

import inspect

import numpy as np

from .dp import scanline_dp
from .local import block_match, spacetime_match
from .opencv import opencv_bm, opencv_sgbm
from .sgm import sgm

__all__ = ["ENGINES", "SPACETIME_ENGINES", "run_engine", "describe"]


def _frame0(img):
    return img[0] if isinstance(img, np.ndarray) and img.ndim == 3 else img


def _opencv_options(name, options):
    opts = dict(options)
    window = opts.pop("window", None)
    if window is not None:
        if (not isinstance(window, (tuple, list)) or len(window) != 2
                or window[0] != window[1]):
            raise ValueError(f"{name}: OpenCV blocks are square; pass window=(b, b), got "
                             f"{window!r}")
        if "block_size" in opts:
            raise ValueError(f"{name}: pass window or block_size, not both")
        opts["block_size"] = window[0]
    cost = opts.pop("cost", "sad")
    if cost != "sad":
        raise ValueError(f"{name}: OpenCV's cost is fixed (SAD / Birchfield-Tomasi); drop "
                         f"cost={cost!r}")
    if opts.pop("subpixel", True) is not True:
        raise ValueError(f"{name}: OpenCV always refines to 1/16 px; drop subpixel")
    lr = opts.pop("lr_check", True)
    tol = opts.pop("lr_tolerance", 1)
    opts["lr_tolerance"] = tol if lr else None
    return opts


def _bm(left, right, *, max_disp, **options):
    return block_match(_frame0(left), _frame0(right), max_disp, **options)


def _spacetime(left, right, *, max_disp, **options):
    return spacetime_match(left, right, max_disp, **options)


def _sgm(left, right, *, max_disp, **options):
    return sgm(_frame0(left), _frame0(right), max_disp, **options)


def _spacetime_sgm(left, right, *, max_disp, **options):
    return sgm(left, right, max_disp, **options)


def _dp(left, right, *, max_disp, **options):
    return scanline_dp(_frame0(left), _frame0(right), max_disp, **options)


def _opencv_bm(left, right, *, max_disp, **options):
    return opencv_bm(_frame0(left), _frame0(right), max_disp,
                     **_opencv_options("opencv-bm", options))


def _opencv_sgbm(left, right, *, max_disp, **options):
    return opencv_sgbm(_frame0(left), _frame0(right), max_disp,
                       **_opencv_options("opencv-sgbm", options))


ENGINES = {
    "bm": _bm,
    "spacetime": _spacetime,
    "sgm": _sgm,
    "spacetime-sgm": _spacetime_sgm,
    "dp": _dp,
    "opencv-bm": _opencv_bm,
    "opencv-sgbm": _opencv_sgbm,
}
SPACETIME_ENGINES = ("spacetime", "spacetime-sgm")

_FUNCTIONS = {"bm": block_match, "spacetime": spacetime_match, "sgm": sgm,
              "spacetime-sgm": sgm, "dp": scanline_dp, "opencv-bm": opencv_bm,
              "opencv-sgbm": opencv_sgbm}
_OPENCV_EXTRA = {"window", "cost", "subpixel", "lr_check"}
_DESCRIPTIONS = {
    "bm": "window stereo, winner-take-all (SAD/SSD/ZNCC/census), L/R check, sub-pixel; "
          "frame 0",
    "spacetime": "space-time stereo: (wx, wy, wt) windows over the first wt frames",
    "sgm": "semi-global matching (4, 5 or 8 paths, P1/P2) over window costs; frame 0",
    "spacetime-sgm": "semi-global matching over space-time window costs (all frames)",
    "dp": "scanline dynamic programming (Potts or truncated L1); frame 0",
    "opencv-bm": "cv2.StereoBM baseline (NaN where OpenCV marks invalid); frame 0",
    "opencv-sgbm": "cv2.StereoSGBM baseline (MODE_SGBM by default); frame 0",
}


def options_of(name: str) -> tuple[str, ...]:
    """The option names engine ``name`` accepts."""
    params = inspect.signature(_FUNCTIONS[name]).parameters
    names = [p for p, v in params.items()
             if p not in ("left", "right", "max_disp") and v.kind != v.VAR_KEYWORD]
    if name.startswith("opencv"):
        names += sorted(_OPENCV_EXTRA)
    return tuple(names)


def run_engine(name, left, right, *, max_disp, **options) -> np.ndarray:
    """Run engine ``name``; float32 (H, W) left disparity, NaN = invalid.

    Raises ValueError for an unknown engine or option (the message lists the choices).
    """
    if name not in ENGINES:
        raise ValueError(f"unknown engine {name!r}; choose one of {', '.join(ENGINES)}")
    allowed = options_of(name)
    for key in options:
        if key not in allowed:
            raise ValueError(f"engine {name!r} has no option {key!r}; it takes "
                             f"{', '.join(allowed)}")
    return ENGINES[name](left, right, max_disp=max_disp, **options)


def describe() -> dict[str, str]:
    """{engine name: one-line description}."""
    return dict(_DESCRIPTIONS)
