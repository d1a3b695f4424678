"""Stereo and space-time stereo engines for rectified image pairs.

Left image is the reference; disparity d = x_left - x_right >= 0, float32, NaN where invalid.
This package never imports :mod:`sim` or Mitsuba: it runs on any rectified pair.
"""
