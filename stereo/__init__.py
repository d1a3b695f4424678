"""Stereo and space-time stereo engines for rectified image pairs.

Left image is the reference; disparity d = x_left - x_right >= 0, float32, NaN where invalid.
This package never imports :mod:`sim` or Mitsuba: it runs on any rectified pair.

Disparities searched are d = min_disp .. max_disp - 1 (``max_disp`` is OpenCV's
minDisparity + numDisparities, Middlebury's ndisp when min_disp = 0).
:data:`COSTS` ({name: :class:`~stereo.cost_catalog.CostSpec`}) lists the matching costs,
:data:`ENGINES` ({name: :class:`~stereo.engines.Engine`}) the engines.

The engines are imported on first use (``stereo.sgm``, ``from stereo import block_match``), so that
importing :mod:`stereo.numba_policy` alone (as :mod:`sim` does) stays cheap.
"""

import importlib

from .numba_policy import apply_policy, apply_thread_policy

apply_policy()  # before numba is imported and starts its threads

# public name -> the submodule that defines it
_LAZY = {
    "COSTS": "cost_catalog",
    "ENGINES": "engines",
    "register_engine": "engines",
    "run_engine": "engines",
    "block_match": "local",
    "spacetime_match": "local",
    "spacetime_sequence": "local",
    "sgm": "semiglobal",
    "scanline_dp": "dp",
    "opencv_bm": "opencv",
    "opencv_sgbm": "opencv",
}

__all__ = ["apply_policy", "apply_thread_policy", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'stereo' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
