"""Binary structured-light codes (Gray, XOR-02 / XOR-04) decoded per camera pixel.

A :class:`BinaryCode` names the frames of a stack that hold each bit plane (most significant
first), their inverses and the all-white / all-black frames; :func:`decode_binary` turns a
float32 (T, H, W) stack in [0, 1] into the projector stripe each pixel sees, in one numba pass
over the rows (planes inner, along the row). The semantics are OpenCV contrib's
``GrayCodePattern``: a bit is ``plane > inverse`` and is an error when
``|plane - inverse| < white_threshold``; a pixel is in shadow unless
``white - black > black_threshold`` (OpenCV's defaults: 5 and 40 grey levels; here 5/255
and 10/255 of full scale, as ``activestereo decode``'s: a simulated sensor's shadows differ
from their ambient by about 1 DN of noise, docs/decoding.md).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import NamedTuple

import numba
import numpy as np
from numba import prange

__all__ = ["BinaryCode", "BinaryDecoding", "decode_binary", "gray_bits", "gray_lookup",
           "xor_bits", "check_frames", "check_threshold", "is_real"]

#: comparisons against the thresholds allow this much (frame units), so that frames made from
#: 8-bit images (k / 255, rounded to float32) decide exactly as OpenCV does on the integers
SLACK = 1e-6
MAX_PLANES = 30


def _index(value, name: str, what: str = "frame index") -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer {what}, got {value!r}")
    if value < 0:
        raise ValueError(f"{name} must be a {what} >= 0, got {value}")
    return int(value)


def _indices(values, name: str) -> tuple[int, ...]:
    if isinstance(values, (int, np.integer, str, bytes)):
        raise ValueError(f"{name} must be a sequence of frame indices, got {values!r}")
    return tuple(_index(v, f"{name}[{i}]") for i, v in enumerate(values))


def _n_bits(n_stripes, n_bits) -> tuple[int, int]:
    if isinstance(n_stripes, (bool, np.bool_)) or not isinstance(n_stripes, (int, np.integer)):
        raise ValueError(f"n_stripes must be an integer, got {n_stripes!r}")
    if n_stripes < 1:
        raise ValueError(f"n_stripes must be >= 1, got {n_stripes}")
    n_stripes = int(n_stripes)
    need = max(1, (n_stripes - 1).bit_length())
    if n_bits is None:
        n_bits = need
    n_bits = _index(n_bits, "n_bits", "number of bits")
    if not need <= n_bits <= MAX_PLANES:
        raise ValueError(f"{n_stripes} stripes need {need} to {MAX_PLANES} bits, got "
                         f"n_bits={n_bits}; pass n_bits >= {need} (or None)")
    return n_stripes, n_bits


def gray_lookup(n_stripes: int, n_bits: int | None = None) -> np.ndarray:
    """int64 (2**n_bits,): the stripe i of each binary-reflected Gray code word
    ``i ^ (i >> 1)`` (bits MSB first, as an integer) for i < n_stripes, -1 for the other words.

    ``n_bits`` defaults to ceil(log2 n_stripes), at least 1.
    """
    n_stripes, n_bits = _n_bits(n_stripes, n_bits)
    table = np.full(1 << n_bits, -1, np.int64)
    i = np.arange(n_stripes, dtype=np.int64)
    table[i ^ (i >> 1)] = i
    return table


def gray_bits(n_stripes: int, n_bits: int | None = None) -> np.ndarray:
    """uint8 (n_bits, n_stripes): bit plane b (MSB first) of the Gray code of each stripe."""
    n_stripes, n_bits = _n_bits(n_stripes, n_bits)
    i = np.arange(n_stripes, dtype=np.int64)
    g = i ^ (i >> 1)
    return ((g[None, :] >> np.arange(n_bits - 1, -1, -1)[:, None]) & 1).astype(np.uint8)


def xor_bits(n_stripes: int, xor_base: int, n_bits: int | None = None) -> np.ndarray:
    """uint8 (n_bits, n_stripes): the projected planes of Gupta et al.'s XOR code: the Gray
    planes coarser than the base plane ``xor_base`` (n_bits - 1: XOR-02, n_bits - 2: XOR-04)
    XOR that plane; the base and any finer plane projected as they are. Decode with
    ``BinaryCode(..., xor_base=xor_base)``."""
    bits = gray_bits(n_stripes, n_bits)
    base = _index(xor_base, "xor_base", "plane position")
    if base >= bits.shape[0]:
        raise ValueError(f"xor_base {base} is out of range for {bits.shape[0]} planes; pass "
                         f"0 .. {bits.shape[0] - 1}")
    coarser = np.arange(bits.shape[0]) < base
    bits[coarser] ^= bits[base]
    return bits


@dataclass(frozen=True, eq=False)
class BinaryCode:
    """Where a binary code's frames are in a stack, and how code words map to stripes.

    planes: frame index of each bit plane, most significant bit first. inverses: frame index
    of each plane's inverse (same length), or (). white, black: the all-white / all-black
    frames (both or neither). xor_base: position in ``planes`` of an XOR code's base plane
    (each other bit is XORed with it before the lookup), None for a plain code. lookup: int64
    (2**len(planes),) stripe index of each code word (bits MSB first), -1 = not a code word;
    None: the Gray code of 2**len(planes) stripes. stripe_px: projector px per stripe.
    A bit needs a threshold: inverses, or white and black (threshold (white + black) / 2).
    Equal when every field is (lookups compared by value).
    """

    planes: tuple[int, ...]
    inverses: tuple[int, ...] = ()
    white: int | None = None
    black: int | None = None
    xor_base: int | None = None
    lookup: np.ndarray | None = None
    stripe_px: int = 1

    def __post_init__(self):
        planes = _indices(self.planes, "planes")
        inverses = _indices(self.inverses, "inverses")
        if not planes:
            raise ValueError("a BinaryCode needs at least one plane; pass planes=(i0, i1, ...)")
        if len(planes) > MAX_PLANES:
            raise ValueError(f"{len(planes)} planes is more than {MAX_PLANES}; pass fewer")
        if inverses and len(inverses) != len(planes):
            raise ValueError(f"inverses has {len(inverses)} frames for {len(planes)} planes; "
                             "pass one inverse per plane, or inverses=()")
        white = None if self.white is None else _index(self.white, "white")
        black = None if self.black is None else _index(self.black, "black")
        if (white is None) != (black is None):
            raise ValueError("pass both white and black frame indices, or neither")
        if not inverses and white is None:
            raise ValueError("a bit needs a threshold: pass inverses, or white and black "
                             "(threshold (white + black) / 2)")
        used = [*planes, *inverses, *(() if white is None else (white, black))]
        if len(set(used)) != len(used):
            seen = sorted({i for i in used if used.count(i) > 1})
            raise ValueError(f"frame indices {seen} are used more than once among planes, "
                             "inverses, white and black; pass distinct frames")
        xor_base = (None if self.xor_base is None
                    else _index(self.xor_base, "xor_base", "position in planes"))
        if xor_base is not None and xor_base >= len(planes):
            raise ValueError(f"xor_base {xor_base} is out of range for {len(planes)} planes; "
                             f"pass a position 0 .. {len(planes) - 1} in planes, or None")
        n = len(planes)
        if self.lookup is None:
            lookup = gray_lookup(1 << n)
        else:
            lookup = np.asarray(self.lookup)
            if lookup.ndim != 1 or lookup.shape[0] != 1 << n:
                raise ValueError(f"lookup has shape {lookup.shape} for {n} planes; pass one "
                                 f"stripe per code word, shape ({1 << n},) (e.g. gray_lookup("
                                 f"n_stripes, {n}))")
            if lookup.dtype.kind not in "iu" or (lookup.size and (lookup.min() < -1 or
                                                                 lookup.max() >= 2**31)):
                raise ValueError("lookup must hold integer stripes >= 0 or -1 (not a code "
                                 f"word), got dtype {lookup.dtype}")
            lookup = lookup.astype(np.int64)
        lookup.flags.writeable = False
        stripe_px = self.stripe_px
        if isinstance(stripe_px, (bool, np.bool_)) or not isinstance(
                stripe_px, (int, np.integer)) or stripe_px < 1:
            raise ValueError(f"stripe_px must be an integer >= 1 (projector px per stripe), got "
                             f"{stripe_px!r}")
        for name, value in (("planes", planes), ("inverses", inverses), ("white", white),
                            ("black", black), ("xor_base", xor_base), ("lookup", lookup),
                            ("stripe_px", int(stripe_px))):
            object.__setattr__(self, name, value)

    def __eq__(self, other):
        if not isinstance(other, BinaryCode):
            return NotImplemented
        return all(np.array_equal(getattr(self, f.name), getattr(other, f.name))
                   if f.name == "lookup" else getattr(self, f.name) == getattr(other, f.name)
                   for f in fields(self))

    def __hash__(self):
        return hash((self.planes, self.inverses, self.white, self.black, self.xor_base,
                     self.lookup.tobytes(), self.stripe_px))

    @property
    def frames(self) -> tuple[int, ...]:
        """Every frame index the code reads."""
        wb = () if self.white is None else (self.white, self.black)
        return (*self.planes, *self.inverses, *wb)

    def check(self, n_frames: int) -> None:
        """Raise ValueError unless every frame index is below ``n_frames``."""
        for name in ("planes", "inverses"):
            for i, v in enumerate(getattr(self, name)):
                if v >= n_frames:
                    raise ValueError(f"{name}[{i}] = {v} is out of range for a stack of "
                                     f"{n_frames} frames; pass indices 0 .. {n_frames - 1}")
        for name in ("white", "black"):
            v = getattr(self, name)
            if v is not None and v >= n_frames:
                raise ValueError(f"{name} = {v} is out of range for a stack of {n_frames} "
                                 f"frames; pass an index 0 .. {n_frames - 1}")


class BinaryDecoding(NamedTuple):
    """What :func:`decode_binary` returns; every array is (H, W).

    stripe: int32 stripe index, -1 where invalid. column: float32 stripe centre in projector
    px, (stripe + 0.5) * stripe_px - 0.5, NaN where invalid. valid: bool. shadow: bool,
    white - black <= black_threshold (all False without white and black frames).
    confidence: float32, the smallest bit margin over the planes in frame units
    (|plane - inverse|, or 2 |plane - (white + black) / 2| without inverses), 0 in shadow.
    """

    stripe: np.ndarray
    column: np.ndarray
    valid: np.ndarray
    shadow: np.ndarray
    confidence: np.ndarray


def check_frames(frames, what: str = "frames") -> np.ndarray:
    """The stack as a C-contiguous float32 / float64 (T, H, W) array, or ValueError."""
    if not isinstance(frames, np.ndarray):
        raise ValueError(f"{what} must be a numpy array (T, H, W), got {type(frames).__name__}")
    if frames.ndim != 3 or 0 in frames.shape:
        raise ValueError(f"{what} must be a non-empty (T, H, W) stack, got shape "
                         f"{frames.shape}; pass frames[None] for one frame")
    if frames.dtype not in (np.float32, np.float64):
        raise ValueError(f"{what} must be float32 or float64 in [0, 1], got {frames.dtype}; "
                         "pass e.g. frames.astype(np.float32) / 255 for 8-bit images")
    return np.ascontiguousarray(frames)


def is_real(value) -> bool:
    """Whether ``value`` is a real scalar: int, float, a numpy real or a 0-d real array (not
    a bool)."""
    if isinstance(value, np.ndarray):
        return value.ndim == 0 and value.dtype.kind in "fiu"
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, (bool, np.bool_)))


def check_threshold(value, name: str) -> float:
    """A finite float >= 0, or ValueError."""
    if not is_real(value):
        raise ValueError(f"{name} must be a number >= 0 in frame units, got {value!r}")
    value = float(value)
    if not (np.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be finite and >= 0 in frame units (e.g. 5/255), got "
                         f"{value}")
    return value


def raise_bad_frames(frames: np.ndarray, used, what: str = "frames") -> None:
    """ValueError naming the first frame among ``used`` that holds NaN or inf."""
    for t in used:
        if not np.isfinite(frames[t]).all():
            raise ValueError(f"{what}[{t}] holds NaN or inf; pass finite frames (replace "
                             "invalid samples with 0 first)")
    raise ValueError(f"{what} hold NaN or inf; pass finite frames")


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _binary_kernel(frames, planes, inverses, white, black, xor_base, lookup, white_thr,
                   black_thr, stripe_px, stripe, column, valid, shadow, confidence, bad):
    n = planes.shape[0]
    h, w = frames.shape[1], frames.shape[2]
    has_inv = inverses.shape[0] == n
    has_wb = white >= 0
    half = np.float32(0.5)
    scale = np.float32(1.0) if has_inv else np.float32(2.0)
    zero = np.float32(0.0)
    wthr = np.float32(white_thr - SLACK)
    bthr = np.float32(black_thr + SLACK)
    flip = 0
    if xor_base >= 0:  # the planes coarser than the base (MSB first: positions < xor_base)
        flip = ((1 << xor_base) - 1) << (n - xor_base)
    for y in prange(h):
        code = np.zeros(w, np.int64)
        conf = np.full(w, np.inf, np.float32)
        thr = np.empty(w, np.float32)
        shad = np.zeros(w, np.bool_)
        check = np.float32(0.0)
        if has_wb:
            for x in range(w):
                wv = frames[white, y, x]
                bv = frames[black, y, x]
                check += wv * zero + bv * zero
                shad[x] = not (wv - bv > bthr)
                thr[x] = (wv + bv) * half
        for i in range(n):
            p = planes[i]
            if has_inv:
                q = inverses[i]
                for x in range(w):
                    pv = frames[p, y, x]
                    qv = frames[q, y, x]
                    check += pv * zero + qv * zero
                    d = pv - qv
                    code[x] = (code[x] << 1) | (d > 0)
                    conf[x] = min(conf[x], abs(d))
            else:
                for x in range(w):
                    pv = frames[p, y, x]
                    check += pv * zero
                    d = pv - thr[x]
                    code[x] = (code[x] << 1) | (d > 0)
                    conf[x] = min(conf[x], abs(d) * scale)
        if check != 0:  # NaN or inf somewhere in the row
            bad[y] = True
        for x in range(w):
            c = code[x]
            if xor_base >= 0 and (c >> (n - 1 - xor_base)) & 1:
                c ^= flip
            s = lookup[c]
            ok = (not shad[x]) and conf[x] >= wthr and s >= 0
            shadow[y, x] = shad[x]
            confidence[y, x] = zero if shad[x] else conf[x]
            valid[y, x] = ok
            if ok:
                stripe[y, x] = s
                column[y, x] = (s + 0.5) * stripe_px - 0.5
            else:
                stripe[y, x] = -1
                column[y, x] = np.nan


def decode_binary(frames, code: BinaryCode, *, white_threshold: float = 5 / 255,
                  black_threshold: float = 10 / 255) -> BinaryDecoding:
    """Decode a binary code from a float (T, H, W) stack in [0, 1] (1 = full scale).

    Returns a :class:`BinaryDecoding` of (H, W) maps in the camera's pixel grid: the stripe,
    its centre column in projector px (OpenCV's convention: pixel j covers [j - 0.5, j + 0.5)),
    validity, shadow and the bit margin. A pixel is valid when it is not in shadow
    (white - black > black_threshold, with white and black frames), every bit is decided by
    at least ``white_threshold`` (|plane - inverse|, or 2 |plane - (white + black) / 2|
    without inverses) and its code word is one (lookup >= 0). The thresholds are OpenCV's
    whiteThreshold 5 and blackThreshold 40 over 255, compared with a 1e-6 slack so that
    8-bit frames divided by 255 decide like the integers.
    """
    if not isinstance(code, BinaryCode):
        raise ValueError(f"code must be a BinaryCode, got {type(code).__name__}")
    frames = check_frames(frames)
    code.check(frames.shape[0])
    wt = check_threshold(white_threshold, "white_threshold")
    bt = check_threshold(black_threshold, "black_threshold")
    _, h, w = frames.shape
    stripe = np.empty((h, w), np.int32)
    column = np.empty((h, w), np.float32)
    valid = np.empty((h, w), np.bool_)
    shadow = np.empty((h, w), np.bool_)
    confidence = np.empty((h, w), np.float32)
    bad = np.zeros(h, np.bool_)
    _binary_kernel(frames, np.asarray(code.planes, np.int64),
                   np.asarray(code.inverses, np.int64),
                   -1 if code.white is None else code.white,
                   -1 if code.black is None else code.black,
                   -1 if code.xor_base is None else code.xor_base, code.lookup, wt, bt,
                   float(code.stripe_px), stripe, column, valid, shadow, confidence, bad)
    if bad.any():
        raise_bad_frames(frames, code.frames)
    return BinaryDecoding(stripe, column, valid, shadow, confidence)
