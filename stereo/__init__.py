"""Stereo and space-time stereo engines for rectified image pairs.

Left image is the reference; disparity d = x_left - x_right >= 0, float32, NaN where invalid.
This package never imports :mod:`sim` or Mitsuba: it runs on any rectified pair.

Disparities searched are d = min_disp .. max_disp - 1 (``max_disp`` is OpenCV's
minDisparity + numDisparities, Middlebury's ndisp when min_disp = 0).
"""

from .dp import scanline_dp
from .local import block_match, spacetime_match, spacetime_sequence
from .opencv import opencv_bm, opencv_sgbm
from .sgm import sgm
from .validation import COSTS

__all__ = [
    "COSTS",
    "block_match",
    "spacetime_match",
    "spacetime_sequence",
    "sgm",
    "scanline_dp",
    "opencv_bm",
    "opencv_sgbm",
]
