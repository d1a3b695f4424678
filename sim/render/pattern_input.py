"""Pattern images as the renderer takes them: validation for a projector, packed bit planes of
binary sets, projector defocus, and the record of a set in ``capture.json``.
"""

from __future__ import annotations

import numba
import numpy as np

from sim.geometry import Rig
from sim.patterns import PatternSet, array_sha256

__all__ = ["pattern_images", "binary_planes", "blurred", "patterns_meta"]


def pattern_images(patterns, rig: Rig, *, response: bool = True) -> np.ndarray:
    """Validate patterns for ``rig``'s projector: returns float32 (T, Hp, Wp), C-contiguous:
    the light each pattern pixel casts, relative to a white one (through the projector's
    gamma and black level, ``Projector.response``; the pattern values themselves with
    ``response=False``).

    ``patterns``: a PatternSet (anything with ``.images``), an (Hp, Wp) or (T, Hp, Wp) array of
    values >= 0 (1 = full brightness), or None for the projector switched off (one black image).
    """
    hp, wp = rig.projector.height, rig.projector.width
    if patterns is None:
        return np.zeros((1, hp, wp), np.float32)
    images = getattr(patterns, "images", patterns)
    arr = np.asarray(images, dtype=np.float32)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[0] < 1:
        raise ValueError(f"patterns must be (T, H, W) images, got shape {arr.shape}")
    if arr.shape[1:] != (hp, wp):
        raise ValueError(f"patterns are {arr.shape[2]}x{arr.shape[1]} px but the projector is "
                         f"{wp}x{hp}; generate them with width={wp}, height={hp}")
    arr = np.ascontiguousarray(arr)
    if _count_invalid(arr.reshape(-1)):
        raise ValueError("pattern values must be finite and >= 0 (1 = full brightness)")
    return np.ascontiguousarray(rig.projector.response(arr)) if response else arr


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _count_invalid(values):  # pragma: no cover - numba
    """Number of float32 ``values`` that are negative, infinite or NaN (one pass)."""
    n = 0
    for i in numba.prange(values.shape[0]):
        v = values[i]
        n += 0 if (v >= 0) & (v <= np.float32(3.4028234663852886e38)) else 1
    return n


def binary_planes(flat: np.ndarray) -> np.ndarray:
    """uint32 (Hp*Wp,): bit t of pixel k = pattern t of ``flat`` (T, Hp*Wp) at k, for up to
    32 patterns of values 0.0 and 1.0 only; otherwise an empty array (lookups then gather the
    float patterns)."""
    planes = np.empty(flat.shape[1] if flat.shape[0] <= 32 else 0, np.uint32)
    if len(planes) and _pack_planes(flat, planes):
        return planes[:0]
    return planes


@numba.njit(parallel=True, cache=True, error_model="numpy")
def _pack_planes(flat, planes):  # pragma: no cover - numba
    """Bits of binary patterns into ``planes``; returns how many values are not 0 or 1."""
    n = flat.shape[1]
    chunk = 4096
    bad = 0
    for c in numba.prange((n + chunk - 1) // chunk):
        lo, hi = c * chunk, min((c + 1) * chunk, n)
        out = planes[lo:hi]
        for k in range(hi - lo):
            out[k] = 0
        for t in range(flat.shape[0]):
            row = flat[t, lo:hi]
            bit = np.uint32(1) << np.uint32(t)
            for k in range(hi - lo):
                v = row[k]
                out[k] |= bit if v == 1.0 else np.uint32(0)
                bad += 0 if (v == 0.0) | (v == 1.0) else 1
    return bad


def blurred(pats: np.ndarray, sigma: float) -> np.ndarray:
    """``pats`` (T, Hp, Wp) defocused by a Gaussian of ``sigma`` projector px (edges
    replicated); ``pats`` itself when sigma is 0."""
    if sigma <= 0:
        return pats
    widest = max(pats.shape[1:])
    if not sigma <= widest:  # OpenCV's kernel is 8 sigma + 1 taps wide
        raise ValueError(f"projector blur sigma {sigma:g} px is wider than the "
                         f"{pats.shape[2]} x {pats.shape[1]} patterns; pass at most {widest}")
    import cv2

    return np.stack([cv2.GaussianBlur(p, (0, 0), sigmaX=sigma, sigmaY=sigma,
                                      borderType=cv2.BORDER_REPLICATE) for p in pats])


def upsampled(pats: np.ndarray, up: int) -> np.ndarray:
    """float32 (T, up*Hp, up*Wp): each projector pixel of ``pats`` (T, Hp, Wp) split into up x
    up equal ones (the same image on a finer grid)."""
    return np.repeat(np.repeat(np.asarray(pats, np.float32), up, axis=1), up, axis=2)


def patterns_meta(patterns, pats: np.ndarray) -> dict:
    """The ``capture.json`` record of a pattern set: a :class:`~sim.patterns.PatternSet`'s own
    record (family, parameters, sequence, ...: ``PatternSet.from_dict`` rebuilds it), else the
    sha256 and shape of the validated images ``pats`` (family 'none' for the projector off)."""
    if isinstance(patterns, PatternSet):
        return patterns.to_dict()
    meta = {"sha256": array_sha256(pats), "shape": list(pats.shape)}
    if patterns is None:
        meta["family"] = "none"
    for name in ("family", "stripe_px", "params"):
        if hasattr(patterns, name):
            meta[name] = getattr(patterns, name)
    return meta

