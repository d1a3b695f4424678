"""Stereo and space-time stereo engines for rectified image pairs.

Left image is the reference; disparity d = x_left - x_right >= 0, float32, NaN where invalid.
This package never imports :mod:`sim` or Mitsuba: it runs on any rectified pair.

Disparities searched are d = min_disp .. max_disp - 1 (``max_disp`` is OpenCV's
minDisparity + numDisparities, Middlebury's ndisp when min_disp = 0).
:data:`COSTS` ({name: :class:`~stereo.costs.CostSpec`}) lists the matching costs,
:data:`ENGINES` ({name: :class:`~stereo.engines.Engine`}) the engines.
"""

from .numba_policy import apply_thread_policy

apply_thread_policy()  # before any kernel starts numba's threads

from .costs import COSTS  # noqa: E402
from .dp import scanline_dp  # noqa: E402
from .engines import ENGINES, register_engine, run_engine  # noqa: E402
from .local import block_match, spacetime_match, spacetime_sequence  # noqa: E402
from .opencv import opencv_bm, opencv_sgbm  # noqa: E402
from .sgm import sgm  # noqa: E402

__all__ = [
    "COSTS",
    "ENGINES",
    "apply_thread_policy",
    "register_engine",
    "run_engine",
    "block_match",
    "spacetime_match",
    "spacetime_sequence",
    "sgm",
    "scanline_dp",
    "opencv_bm",
    "opencv_sgbm",
]
