"""Structured-light decoding: camera frames -> projector columns -> depth or disparity.

Camera frames are float32 (or float64) (T, H, W) stacks in sensor units scaled to [0, 1];
projector coordinates follow OpenCV's convention (projector pixel j covers columns
[j - 0.5, j + 0.5), so stripe s of ``stripe_px`` columns has its centre at
(s + 0.5) * stripe_px - 0.5). Float outputs are NaN where invalid.

- :mod:`.binary`: Gray and XOR-02 / XOR-04 codes (:class:`BinaryCode`, :func:`decode_binary`,
  :func:`gray_lookup`, :func:`gray_bits`, :func:`xor_bits`), OpenCV ``GrayCodePattern``
  semantics;
- :mod:`.phase`: N-step phase shifting with a Gray-coded period (:class:`PhaseCode`,
  :func:`decode_phase`);
- :mod:`.correspond`: camera-projector triangulation (:func:`depth_from_columns`,
  :func:`pinhole_rays`) and two-camera matching of column maps (:func:`match_columns`).

Pure numpy + numba; never imports :mod:`sim` or Mitsuba.
"""

from .binary import BinaryCode, BinaryDecoding, decode_binary, gray_bits, gray_lookup, xor_bits
from .correspond import depth_from_columns, match_columns, pinhole_rays
from .phase import PhaseCode, PhaseDecoding, decode_phase
from .sequence import SequenceDecoding, decode_sequence, pair_table

__all__ = ["BinaryCode", "BinaryDecoding", "decode_binary", "gray_bits", "gray_lookup",
           "xor_bits", "PhaseCode", "PhaseDecoding", "decode_phase", "SequenceDecoding",
           "decode_sequence", "pair_table", "depth_from_columns",
           "match_columns", "pinhole_rays"]
