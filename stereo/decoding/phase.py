"""N-step phase shifting, unwrapped with a Gray-coded period index.

Step n (n = 0 .. N-1) shows ``v_n(u) = 0.5 + 0.5 cos(2 pi (u + 0.5) / P - 2 pi n / N)`` at
projector column u (period P = ``period_px``; the phase is 0 at the left edge of each period,
whose index is ``floor((u + 0.5) / P)``). The projector maps a pattern value v to light
``black_level + (1 - black_level) v**gamma`` and the camera is linear, so with the all-white W
and all-black B frames ``(I - B) / (W - B) = v**gamma`` and ``v = clip(., 0, 1)**(1 / gamma)``.

With ``d_n = 2 pi n / N`` (N >= 3), ``sum_n v_n cos d_n = (N / 4) cos theta`` and
``sum_n v_n sin d_n = (N / 4) sin theta`` for ``theta = 2 pi (u + 0.5) / P``, so the wrapped
phase is ``atan2(sum v_n sin d_n, sum v_n cos d_n)`` taken into [0, 2 pi), the amplitude
``B = (2 / N) |sum v_n exp(i d_n)|`` and the offset ``A = mean v_n`` (B / A = 1 for the ideal
pattern).

Unwrapping picks the period k whose column ``P (k + phi / 2 pi) - 0.5`` is nearest the centre
``(s + 0.5) S - 0.5`` of the decoded Gray stripe s (S = the period code's ``stripe_px``):
``k = round((s + 0.5) S / P - phi / 2 pi)`` (halves round down). A Gray code one stripe off at
a stripe edge (where Gray decoding errs) then costs nothing as long as S < P: use stripes of
P / 2 (one Gray plane more than the periods need) for a margin of P / 4. With S = P (the Gray
stripes aligned with the periods) the rule is k = s, and a Gray error costs a whole period:
nothing per pixel tells a wrong period index from a right one at a period edge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np
from numba import prange

from .binary import (
    SLACK,
    BinaryCode,
    _index,
    _indices,
    check_frames,
    check_threshold,
    decode_binary,
    is_real,
    raise_bad_frames,
)

__all__ = ["PhaseCode", "PhaseDecoding", "decode_phase"]

def _positive(value, name: str, hint: str) -> float:
    if not is_real(value):
        raise ValueError(f"{name} must be a number > 0 ({hint}), got {value!r}")
    value = float(value)
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be finite and > 0 ({hint}), got {value}")
    return value


@dataclass(frozen=True)
class PhaseCode:
    """Where an N-step phase-shift code's frames are in a stack.

    steps: frame indices of the N >= 3 shifted sinusoids, n = 0 .. N-1. period_px: P,
    projector px per period. white, black: the all-white and all-black frames. periods: the
    binary code of the period index (its ``stripe_px`` in projector px: P for stripes aligned
    with the periods, P / 2 for robust unwrapping), None for one period (no unwrapping).
    gamma: the projector's gamma, used to linearise (1 = linear projector).
    """

    steps: tuple[int, ...]
    period_px: float
    white: int
    black: int
    periods: BinaryCode | None = None
    gamma: float = 1.0

    def __post_init__(self):
        steps = _indices(self.steps, "steps")
        if len(steps) < 3:
            raise ValueError(f"phase shifting needs N >= 3 steps, got {len(steps)}; pass "
                             "steps=(i0, i1, i2, ...)")
        white, black = _index(self.white, "white"), _index(self.black, "black")
        used = [*steps, white, black]
        if len(set(used)) != len(used):
            seen = sorted({i for i in used if used.count(i) > 1})
            raise ValueError(f"frame indices {seen} are used more than once among steps, white "
                             "and black; pass distinct frames")
        if self.periods is not None and not isinstance(self.periods, BinaryCode):
            raise ValueError(f"periods must be a BinaryCode (the Gray code of the period "
                             f"index) or None, got {type(self.periods).__name__}")
        object.__setattr__(self, "steps", steps)
        object.__setattr__(self, "white", white)
        object.__setattr__(self, "black", black)
        object.__setattr__(self, "period_px", _positive(self.period_px, "period_px",
                                                        "projector px per period"))
        object.__setattr__(self, "gamma", _positive(self.gamma, "gamma",
                                                    "the projector's gamma, 1 = linear"))

    def check(self, n_frames: int) -> None:
        """Raise ValueError unless every frame index (periods' too) is below ``n_frames``."""
        for i, v in enumerate(self.steps):
            if v >= n_frames:
                raise ValueError(f"steps[{i}] = {v} is out of range for a stack of {n_frames} "
                                 f"frames; pass indices 0 .. {n_frames - 1}")
        for name in ("white", "black"):
            v = getattr(self, name)
            if v >= n_frames:
                raise ValueError(f"{name} = {v} is out of range for a stack of {n_frames} "
                                 f"frames; pass an index 0 .. {n_frames - 1}")
        if self.periods is not None:
            self.periods.check(n_frames)


class PhaseDecoding(NamedTuple):
    """What :func:`decode_phase` returns; every array is (H, W).

    column: float32 sub-pixel projector column u (OpenCV's convention), NaN where invalid.
    wrapped: float32 phase in [0, 2 pi), 2 pi (u + 0.5) / P mod 2 pi; NaN in shadow.
    period: int32 period index k (u = P (k + wrapped / 2 pi) - 0.5), -1 where invalid.
    modulation: float32 B / A of the linearised sinusoid (1 ideal, 0 none; at most 2), 0 in
    shadow. valid: bool. shadow: bool, white - black <= black_threshold.
    """

    column: np.ndarray
    wrapped: np.ndarray
    period: np.ndarray
    modulation: np.ndarray
    valid: np.ndarray
    shadow: np.ndarray


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _phase_kernel(frames, steps, white, black, period_px, inv_gamma, black_thr, mod_thr,
                  stripes, stripe_px, use_periods, column, wrapped, period, modulation, valid,
                  shadow, bad):
    n = steps.shape[0]
    h, w = frames.shape[1], frames.shape[2]
    cos_d = np.empty(n)
    sin_d = np.empty(n)
    for i in range(n):
        cos_d[i] = math.cos(2.0 * math.pi * i / n)
        sin_d[i] = math.sin(2.0 * math.pi * i / n)
    two_pi = 2.0 * math.pi
    two_pi32 = np.float32(two_pi)
    linear = inv_gamma == 1.0
    for y in prange(h):
        check = 0.0
        for x in range(w):
            wv = np.float64(frames[white, y, x])
            bv = np.float64(frames[black, y, x])
            check += wv * 0.0 + bv * 0.0
            span = wv - bv
            shad = not (span > black_thr)
            shadow[y, x] = shad
            column[y, x] = np.nan
            period[y, x] = -1
            valid[y, x] = False
            if shad:
                for i in range(n):
                    check += frames[steps[i], y, x] * 0.0
                wrapped[y, x] = np.nan
                modulation[y, x] = 0.0
                continue
            s_sum = 0.0
            c_sum = 0.0
            a_sum = 0.0
            for i in range(n):
                iv = np.float64(frames[steps[i], y, x])
                check += iv * 0.0
                v = min(max((iv - bv) / span, 0.0), 1.0)
                if not linear and v > 0:  # exp-log: numba's pow slows the whole loop
                    v = math.exp(math.log(v) * inv_gamma)
                s_sum += v * sin_d[i]
                c_sum += v * cos_d[i]
                a_sum += v
            phi = math.atan2(s_sum, c_sum)
            if phi < 0:
                phi += two_pi
            if phi >= two_pi:
                phi = 0.0
            f = phi / two_pi
            w32 = np.float32(phi)
            wrapped[y, x] = w32 if w32 < two_pi32 else np.float32(0.0)
            amp = 2.0 / n * math.sqrt(s_sum * s_sum + c_sum * c_sum)
            mod = amp / (a_sum / n) if a_sum > 0 else 0.0
            modulation[y, x] = mod
            if not mod >= mod_thr:
                continue
            k = 0
            if use_periods:
                s = stripes[y, x]
                if s < 0:
                    continue
                # nearest period to the Gray stripe's centre; halves round down
                k = int(math.ceil((s + 0.5) * stripe_px / period_px - f - 0.5))
                if k < 0:
                    continue
            column[y, x] = period_px * (k + f) - 0.5
            period[y, x] = k
            valid[y, x] = True
        if check != 0.0:
            bad[y] = True


def decode_phase(frames, code: PhaseCode, *, black_threshold: float = 10 / 255,
                 modulation_threshold: float = 0.2,
                 white_threshold: float = 5 / 255) -> PhaseDecoding:
    """Decode an N-step phase-shift code from a float (T, H, W) stack in [0, 1].

    Returns a :class:`PhaseDecoding` of (H, W) maps in the camera's pixel grid: the sub-pixel
    projector column u (px, OpenCV's convention), the wrapped phase, the period index, the
    modulation B / A and the validity and shadow masks. A pixel is valid when it is not in
    shadow (white - black > black_threshold), its modulation is >= modulation_threshold and,
    with ``code.periods``, its Gray period code decodes (:func:`decode_binary` with
    ``white_threshold`` and ``black_threshold``) to a period k >= 0 (see the module notes on
    unwrapping).
    """
    if not isinstance(code, PhaseCode):
        raise ValueError(f"code must be a PhaseCode, got {type(code).__name__}")
    frames = check_frames(frames)
    code.check(frames.shape[0])
    bt = check_threshold(black_threshold, "black_threshold")
    mt = check_threshold(modulation_threshold, "modulation_threshold")
    wt = check_threshold(white_threshold, "white_threshold")
    _, h, w = frames.shape
    if code.periods is not None:
        gray = decode_binary(frames, code.periods, white_threshold=wt, black_threshold=bt)
        stripes, stripe_px = gray.stripe, float(code.periods.stripe_px)
    else:
        stripes, stripe_px = np.zeros((1, 1), np.int32), 1.0
    column = np.empty((h, w), np.float32)
    wrapped = np.empty((h, w), np.float32)
    period = np.empty((h, w), np.int32)
    modulation = np.empty((h, w), np.float32)
    valid = np.empty((h, w), np.bool_)
    shadow = np.empty((h, w), np.bool_)
    bad = np.zeros(h, np.bool_)
    _phase_kernel(frames, np.asarray(code.steps, np.int64), code.white, code.black,
                  code.period_px, 1.0 / code.gamma, bt + SLACK, mt, stripes, stripe_px,
                  code.periods is not None, column, wrapped, period, modulation, valid,
                  shadow, bad)
    if bad.any():
        raise_bad_frames(frames, (*code.steps, code.white, code.black))
    return PhaseDecoding(column, wrapped, period, modulation, valid, shadow)
