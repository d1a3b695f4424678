"""Decoding a stripe *sequence* code, the project's SNB (symmetric non-recurring De Bruijn):
each stripe's symbol is read per pixel from its bit planes (:func:`~.binary.decode_binary`
with a symbol table), and a stripe's place in the period from its symbol and its
neighbour's: in SNB(2, k) every ordered pair of distinct symbols occurs once in the k(k-1)
stripes of a period, so the pair names the stripe. The period itself repeats across the
projector; which repetition a pixel sees is a matter of geometry (the working range,
``experiments.harness.decode``), not of the code.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from numba import prange

from .binary import BinaryCode, check_frames, decode_binary

__all__ = ["SequenceDecoding", "pair_table", "decode_sequence"]


class SequenceDecoding(NamedTuple):
    """What :func:`decode_sequence` returns; every array is (H, W). symbol: int32 the symbol
    read at the pixel, -1 where undecided. index: int32 the stripe's place in the period
    (0 .. period - 1), -1 where no neighbour names it. valid: bool, index >= 0."""

    symbol: np.ndarray
    index: np.ndarray
    valid: np.ndarray


def pair_table(sequence, n_symbols: int) -> np.ndarray:
    """int32 (n_symbols, n_symbols): the place j in the cyclic ``sequence`` of symbol a where
    b follows it (``sequence[j] = a``, ``sequence[j + 1] = b``), -1 for pairs that do not
    occur. ValueError when a pair occurs twice (the sequence names no stripe by its pairs) or
    two neighbours are equal."""
    seq = np.asarray(sequence, np.int64)
    if seq.ndim != 1 or seq.size < 2 or seq.min() < 0 or seq.max() >= n_symbols:
        raise ValueError(f"sequence must be 1-D symbols 0..{n_symbols - 1} (at least 2), got "
                         f"shape {seq.shape}")
    table = np.full((n_symbols, n_symbols), -1, np.int32)
    for j, (a, b) in enumerate(zip(seq, np.roll(seq, -1), strict=True)):
        if a == b:
            raise ValueError(f"stripes {j} and {j + 1} of the sequence show the same symbol "
                             f"{a}: their edge cannot be seen; pass a non-recurring sequence")
        if table[a, b] >= 0:
            raise ValueError(f"the pair ({a}, {b}) occurs twice in the sequence (at {table[a, b]}"
                             f" and {j}); pass a sequence whose neighbour pairs are unique")
        table[a, b] = j
    return table


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _index_kernel(symbols, table, period, max_gap, index):  # pragma: no cover - numba
    h, w = symbols.shape
    for y in prange(h):
        start = np.empty(w, np.int64)
        end = np.empty(w, np.int64)
        sym = np.empty(w, np.int64)
        n = 0
        x = 0
        while x < w:
            s = symbols[y, x]
            if s < 0:
                index[y, x] = -1
                x += 1
                continue
            x0 = x
            while x < w and symbols[y, x] == s:
                x += 1
            start[n], end[n], sym[n] = x0, x - 1, s
            n += 1
        for r in range(n):
            right = -1
            left = -1
            if r + 1 < n and start[r + 1] - end[r] - 1 <= max_gap:
                right = table[sym[r], sym[r + 1]]
            if r > 0 and start[r] - end[r - 1] - 1 <= max_gap:
                j = table[sym[r - 1], sym[r]]
                left = (j + 1) % period if j >= 0 else -1
            found = right if right >= 0 else left
            if right >= 0 and left >= 0 and right != left:
                found = -1  # the two neighbours disagree: a misread symbol
            for x in range(start[r], end[r] + 1):
                index[y, x] = found


def decode_sequence(frames, code: BinaryCode, sequence, n_symbols: int, *,
                    white_threshold: float = 5 / 255, black_threshold: float = 10 / 255,
                    max_gap: int = 2) -> SequenceDecoding:
    """Decode a stripe-sequence code from a float (T, H, W) stack in [0, 1].

    ``code``: the symbol's bit planes (MSB first) with their inverses or white and black
    frames; its lookup maps a bit word to a symbol (-1: no symbol), its stripe_px is unused.
    ``sequence``: the symbols of one period of stripes (:func:`pair_table`). A pixel's stripe
    is placed by the symbol of the next stripe along the row, or of the previous one (within
    ``max_gap`` undecided pixels); where both neighbours are read and disagree, it is left
    out. Rows are assumed to run across the stripes (columns: a rectified or any camera whose
    rows cross the projector's columns in order).
    """
    frames = check_frames(frames)
    if isinstance(max_gap, bool) or not isinstance(max_gap, (int, np.integer)) or max_gap < 0:
        raise ValueError(f"max_gap must be an integer >= 0 (undecided pixels between two "
                         f"stripes), got {max_gap!r}")
    table = pair_table(sequence, int(n_symbols))
    found = decode_binary(frames, code, white_threshold=white_threshold,
                          black_threshold=black_threshold)
    symbols = np.where(found.valid, found.stripe, -1).astype(np.int32)
    index = np.empty(symbols.shape, np.int32)
    _index_kernel(symbols, table, len(np.asarray(sequence)), int(max_gap), index)
    return SequenceDecoding(symbols, index, index >= 0)
