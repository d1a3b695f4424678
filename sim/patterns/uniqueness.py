"""Uniqueness analysis of projection patterns along the epipolar line (x).

A matching window at position ``x`` sees a *codeword*: the pattern values inside
``window_x`` positions along x (stripes or pixels), ``window_y`` rows and ``w_t`` consecutive
frames, the frames cycling through the set (frame ``(t0 + i) % T``). Correspondence along the
epipolar line is unambiguous within a disparity range ``R`` when no codeword equals the one at
``x + d`` for ``0 < d <= R``. This module counts the positions that break that rule and reports
the smallest distance between *distinct* codewords within range (a robustness margin: the
Hamming distance for binary patterns, the L1 distance in general). Every start frame ``t0`` is
analysed and the worst one is reported.

The row is taken as it is (not cyclic): positions ``x`` run over every window that fits in the
image row, shifts ``x + d`` stay inside the row.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from scenes.limits import check_memory, memory_limit

__all__ = ["UniquenessReport", "analyze_uniqueness", "window_codewords"]


@dataclass(frozen=True)
class UniquenessReport:
    """Result of :func:`analyze_uniqueness` (all counts for the worst start frame).

    Attributes
    ----------
    unit : str
        ``"stripe"`` or ``"px"``: the unit of ``window_x``, ``search_range`` and positions.
    window_x, window_y, w_t, search_range : int
        The analysed window (x extent, rows, frames) and the shifts ``1..search_range``.
    n_positions : int
        Window positions along the row.
    n_repeating : int
        Positions ``x`` whose codeword equals the one at some ``x + d``, ``0 < d <= range``.
    n_repeat_pairs : int
        Pairs ``(x, x + d)`` with equal codewords.
    min_distance : float or None
        Smallest distance between distinct codewords within range (None if none exist).
    min_distance_shift : int or None
        A shift ``d`` at which ``min_distance`` occurs.
    first_repeat : tuple (start_frame, x, d) or None
        The first repeat found, for diagnostics.
    repeating_per_phase : tuple of int
        ``n_repeating`` for each start frame ``t0 = 0..T-1``.
    """

    unit: str
    window_x: int
    window_y: int
    w_t: int
    search_range: int
    n_positions: int
    n_repeating: int
    n_repeat_pairs: int
    min_distance: float | None
    min_distance_shift: int | None
    first_repeat: tuple[int, int, int] | None
    repeating_per_phase: tuple[int, ...]

    @property
    def unique(self) -> bool:
        """True when no codeword repeats within the search range (for every start frame)."""
        return self.n_repeating == 0

    def to_dict(self) -> dict:
        """JSON-ready dict of the report (plus ``unique``)."""
        d = asdict(self)
        d["unique"] = self.unique
        return d


def _int_at_least(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def _frame_signals(patterns, unit: str, row: int, window_y: int) -> np.ndarray:
    """(T, C, X) signal per frame: C channels per position X along the row."""
    images = getattr(patterns, "images", None)
    if unit == "stripe":
        codewords = getattr(patterns, "codewords", None)
        if codewords is None:
            raise ValueError("unit='stripe' needs a PatternSet (with codewords); for an image "
                             "stack pass unit='px'")
        cw = np.asarray(codewords, dtype=np.float32)
        if patterns.params.get("single_shot"):
            return cw.T[None]  # one frame whose channels are the y bands
        return cw.T[:, None, :]
    arr = np.asarray(images if images is not None else patterns, dtype=np.float32)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3:
        raise ValueError(f"images must be (T, H, W) or (H, W), got shape {arr.shape}")
    h = arr.shape[1]
    if window_y > h:
        raise ValueError(f"window_y={window_y} rows (--window-y) is taller than the pattern "
                         f"({h} rows); pass window_y <= {h}")
    if row + window_y > h:
        raise ValueError(f"rows {row}..{row + window_y - 1} do not fit in an image of height "
                         f"{h}; pass 0 <= row (--row) <= {h - window_y} (or a smaller "
                         "window_y)")
    return arr[:, row : row + window_y, :]


def _check_args(unit, window_x, w_t, window_y, row):
    if unit not in ("px", "stripe"):
        raise ValueError(f"unit must be 'px' or 'stripe', got {unit!r}")
    return (_int_at_least("window_x", window_x, 1), _int_at_least("w_t", w_t, 1),
            _int_at_least("window_y", window_y, 1), _int_at_least("row", row, 0))


def _check_window(sig: np.ndarray, window_x: int, w_t: int, unit: str, copies: int) -> None:
    """Refuse (ValueError) a window wider than the row, or codewords too large for memory.

    ``copies``: codeword arrays (P, w_t * C * window_x) float32 alive at once.
    """
    _, n_channels, n_x = sig.shape
    if window_x > n_x:
        raise ValueError(f"window_x={window_x} (--window-px / --window-stripes) is wider than "
                         f"the row ({n_x} {unit}); pass window_x <= {n_x}")
    n_positions = n_x - window_x + 1
    bytes_per_frame = 4 * n_channels * (copies * n_positions * window_x + n_x)
    largest_w_t = int(min(memory_limit(), 2.0**62) // bytes_per_frame)
    extent = f"{unit} x {n_channels} row(s)" if unit == "px" else f"{unit}(s)"
    check_memory(w_t * bytes_per_frame,
                 f"a window of {window_x} {extent} x {w_t} frame(s) at {n_positions} positions",
                 (f"pass w_t (--wt) <= {largest_w_t} or " if largest_w_t >= 1 else "pass ")
                 + "a smaller window_x (--window-px / --window-stripes) or window_y "
                 "(--window-y)")


def _codes(sig: np.ndarray, window_x: int, w_t: int, start_frame: int, unit: str) -> np.ndarray:
    n_frames, _, n_x = sig.shape
    _check_window(sig, window_x, w_t, unit, copies=1)
    frames = (int(start_frame) + np.arange(w_t)) % n_frames
    s = sig[frames].reshape(-1, n_x)  # (w_t*C, X)
    win = np.lib.stride_tricks.sliding_window_view(s, window_x, axis=1)  # (w_t*C, P, wx)
    return np.ascontiguousarray(win.transpose(1, 0, 2).reshape(win.shape[1], -1))


def window_codewords(
    patterns, *, window_x: int, w_t: int, start_frame: int = 0, unit: str = "px",
    window_y: int = 1, row: int = 0,
) -> np.ndarray:
    """Codewords of every window position along one row.

    Returns
    -------
    codes : float32 array (n_positions, w_t * C * window_x)
        Row ``x`` holds frames ``start_frame .. start_frame + w_t - 1`` (cycling through the
        set), rows ``row .. row + window_y - 1`` (px unit; C = window_y) or the stripe bits
        (stripe unit; C = 1, or the bands of a single-shot set), positions ``x .. x+window_x-1``.
    """
    window_x, w_t, window_y, row = _check_args(unit, window_x, w_t, window_y, row)
    sig = _frame_signals(patterns, unit, row, window_y)
    return _codes(sig, window_x, w_t, start_frame, unit)


def analyze_uniqueness(
    patterns,
    *,
    window_x: int = 2,
    w_t: int = 3,
    search_range: int = 16,
    unit: str = "stripe",
    window_y: int = 1,
    row: int = 0,
    atol: float = 0.0,
) -> UniquenessReport:
    """Count codewords that repeat within a search range, and the minimum distinct distance.

    Parameters
    ----------
    patterns : PatternSet or array (T, H, W) / (H, W)
        A pattern set (either unit) or its images (``unit='px'`` only).
    window_x : int
        Window width along x, in ``unit`` (stripes or pixels).
    w_t : int
        Temporal window length; frames cycle through the set, every start frame is tried.
    search_range : int
        Largest shift ``d`` (in ``unit``) compared; shifts ``1..search_range``.
    unit : {"stripe", "px"}
        ``"stripe"`` uses ``patterns.codewords`` (one value per stripe; a single-shot set
        contributes all its bands), ``"px"`` uses image row(s) ``row .. row + window_y - 1``.
    window_y : int
        Rows in the window (px unit; 1 is enough for vertical stripes, use
        ``n_bits * band_px`` or more for the single-shot image).
    atol : float
        Two codewords are equal when no element differs by more than ``atol``.

    Returns
    -------
    UniquenessReport
    """
    window_x, w_t, window_y, row = _check_args(unit, window_x, w_t, window_y, row)
    search_range = _int_at_least("search_range", search_range, 1)
    atol = float(atol)
    if not atol >= 0:
        raise ValueError(f"atol must be >= 0, got {atol}")
    sig = _frame_signals(patterns, unit, row, window_y)
    _check_window(sig, window_x, w_t, unit, copies=2)  # the codewords and one difference
    n_frames = sig.shape[0]

    per_phase = []
    total_pairs = []
    best: tuple[float, int] | None = None
    first_repeat = None
    n_positions = 0
    for t0 in range(n_frames):
        codes = _codes(sig, window_x, w_t, t0, unit)
        n_positions = codes.shape[0]
        repeating = np.zeros(n_positions, dtype=bool)
        pairs = 0
        buffer = np.empty_like(codes)  # every shift's differences, in place
        for d in range(1, min(search_range, n_positions - 1) + 1):
            diff = np.subtract(codes[:-d], codes[d:], out=buffer[:-d])
            np.abs(diff, out=diff)
            equal = diff.max(axis=1) <= atol
            repeating[:-d] |= equal
            n_eq = int(equal.sum())
            pairs += n_eq
            if n_eq and first_repeat is None:
                first_repeat = (t0, int(np.argmax(equal)), d)
            if n_eq < equal.size:
                dist = diff.sum(axis=1)[~equal]
                m = float(dist.min())
                if best is None or m < best[0]:
                    best = (m, d)
        per_phase.append(int(repeating.sum()))
        total_pairs.append(pairs)
        codes = diff = buffer = None  # freed before the next start frame's codewords
    worst = int(np.argmax(per_phase))
    return UniquenessReport(
        unit=unit, window_x=int(window_x), window_y=int(window_y), w_t=int(w_t),
        search_range=search_range, n_positions=n_positions, n_repeating=per_phase[worst],
        n_repeat_pairs=total_pairs[worst],
        min_distance=None if best is None else best[0],
        min_distance_shift=None if best is None else best[1],
        first_repeat=first_repeat, repeating_per_phase=tuple(per_phase),
    )
