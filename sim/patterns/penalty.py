"""The window-size penalty model of the paper's Fig. 7.

The paper scores a coding by the window it needs to identify one of ``N`` projector rays:
``penalty = p_x**w_x * p_y**w_y * p_t**w_t`` (``p_x``/``p_y`` per spatial window unit, ``p_t``
per frame; colour channels count like frames, "spectral penalty is same as temporal
penalty"). All codings here are vertical stripes, so ``w_y = 0``; the spatial exponent counts
stripes, the temporal one bit planes. Word length ``n = 2`` as in the paper's plot.

Exponents (``k`` = alphabet size, integer mode rounds bit planes up):

============================  ==============  =========================================
coding                        w_x             w_t
============================  ==============  =========================================
``gray``  Gray code           0  (stated)     ``ceil(log2 N)``  (stated)
``xor``   XOR transitions     3  (stated)     ``ceil(log2 k)``, ``k**2 >= N``  (reconstr.)
``debruijn-separator``        4  (stated)     ``ceil(log2 k)``, ``k**2 >= N``  (reconstr.)
``nb``    NB / SNB (proposed) 2  (reconstr.)  ``ceil(log2 k)``, ``k(k-1) >= N``  (reconstr.)
============================  ==============  =========================================

What survives of the paper's text, and how it was read:

- Gray: "the gray code requires log N bit-planes, thus the penalty is p_t^(log N) (no penalty
  on spatial axis)": stated.
- XOR: "has p_s^3 for two color transition needs to be detected"; separators: "has p_s^4
  since actual spatial resolution is half": both spatial exponents are stated. Their temporal
  factor survives only as a displaced "p_t^(log N)" whose lost digits and root sign we read
  as ``log2 sqrt(N)``: a B(2, k) sequence has ``N = k**2`` words, so ``k = sqrt(N)`` symbols
  and ``log2 k`` planes (reconstructed).
- Proposed: the surviving fragment "p_t^(log ( + sqrt(+4N)) )" with the digits 1 and 2 lost
  reads ``log2((1 + sqrt(1 + 4N)) / 2)``: the ``k`` solving ``k(k-1) = N`` (reconstructed). Its
  spatial exponent is lost; two stripes are the unique signature of NB(2, k) ("only two
  stripes are enough", "the search window must contain the projected substring"), so
  ``w_x = 2``, one less than XOR, which needs three stripes for two transitions. A ``3``
  printed near the formula cannot be the exponent: with ``w_x = 3`` and a temporal term
  ``log2 k_NB > log2 sqrt(N)`` the proposed coding could never beat XOR, against the
  paper's claim that it gives the least penalty (reconstructed).

``continuous=True`` drops the rounding (real ``log2``), the form of the paper's formulas.
``reserve_code=True`` counts the one code per plane set each non-Gray coding cannot use
(separator colour, zero transition, 000 vs 111): planes ``ceil(log2(k + 1))``. Word length
``n`` other than 2 generalises the stripe counts (NB: ``n``, XOR: ``n + 1``, separators:
``2n``) and alphabets (``k(k-1)**(n-1) >= N``, ``k**n >= N``); the paper only treats n = 2.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CODINGS", "LABELS", "RECONSTRUCTED", "alphabet_size", "exponents", "penalty"]

CODINGS = ("gray", "debruijn-separator", "xor", "nb")

LABELS = {
    "gray": "Gray code",
    "debruijn-separator": "De Bruijn + separators",
    "xor": "XOR coding",
    "nb": "non-recurring De Bruijn (NB/SNB)",
}

#: Which exponents are stated by the paper and which we reconstructed (for plots and docs).
RECONSTRUCTED = {
    "gray": "w_x = 0 stated, w_t = ceil(log2 N) stated",
    "debruijn-separator": "w_x = 4 stated, w_t = ceil(log2 k), k^2 >= N reconstructed",
    "xor": "w_x = 3 stated, w_t = ceil(log2 k), k^2 >= N reconstructed",
    "nb": "w_x = 2 reconstructed, w_t = ceil(log2 k), k(k-1) >= N reconstructed",
}


def _check(coding: str, n_rays, n: int) -> np.ndarray:
    if coding not in CODINGS:
        raise ValueError(f"unknown coding {coding!r}; pass one of {', '.join(CODINGS)}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"word length n must be an integer >= 1, got {n!r}")
    rays = np.asarray(n_rays, dtype=np.float64)
    if rays.size == 0 or not np.all(np.isfinite(rays)) or np.any(rays < 2):
        raise ValueError("n_rays must be finite numbers >= 2 (the number of projector rays N)")
    return rays


def _nb_real_k(rays: np.ndarray, n: int) -> np.ndarray:
    """Real k >= 2 with k (k-1)**(n-1) = N (closed form for n = 2, bisection otherwise)."""
    if n == 1:
        return rays
    if n == 2:
        return (1.0 + np.sqrt(1.0 + 4.0 * rays)) / 2.0
    lo = np.ones_like(rays)
    hi = rays + 1.0
    for _ in range(200):
        mid = (lo + hi) / 2
        big = mid * (mid - 1) ** (n - 1) >= rays
        hi = np.where(big, mid, hi)
        lo = np.where(big, lo, mid)
    return hi


def alphabet_size(coding: str, n_rays, *, n: int = 2, continuous: bool = False) -> np.ndarray:
    """Alphabet size k each coding needs for ``N`` rays (Gray: N itself).

    Integer mode: the smallest integer ``k >= 2`` with ``k(k-1)**(n-1) >= N`` (nb) or
    ``k**n >= N`` (xor, debruijn-separator). Returns float64 array shaped like ``n_rays``.
    """
    rays = _check(coding, n_rays, n)
    if coding == "gray":
        return rays if continuous else np.ceil(rays)
    if coding == "nb":
        k = _nb_real_k(rays, n)

        def count(x):
            return x * (x - 1) ** (n - 1)
    else:
        k = rays ** (1.0 / n)

        def count(x):
            return x**n
    if continuous:
        return k
    k = np.maximum(np.ceil(k - 1e-9), 2.0)
    k = np.where(count(k - 1) >= rays, k - 1, k)  # guard against rounding up too far
    k = np.maximum(k, 2.0)
    return np.where(count(k) < rays, k + 1, k)


def exponents(
    coding: str, n_rays, *, n: int = 2, continuous: bool = False, reserve_code: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Window exponents ``(w_x, w_y, w_t)`` of a coding for ``N`` rays (see module table).

    Returns
    -------
    w_x, w_y, w_t : float64 arrays shaped like ``n_rays``
        Stripes in the spatial window, rows (always 0, stripes are vertical), bit planes.
    """
    rays = _check(coding, n_rays, n)
    k = alphabet_size(coding, rays, n=n, continuous=continuous)
    if coding == "gray":
        symbols, w_x = k, 0
    else:
        symbols = k + 1 if reserve_code else k
        w_x = {"nb": n, "xor": n + 1, "debruijn-separator": 2 * n}[coding]
    w_t = np.log2(symbols)
    if not continuous:
        w_t = np.ceil(w_t - 1e-9)
    shape = rays.shape
    return (np.full(shape, float(w_x)), np.zeros(shape), np.asarray(w_t, dtype=np.float64))


def penalty(
    coding: str,
    n_rays,
    *,
    p_x: float = 1.1,
    p_y: float = 1.1,
    p_t: float = 1.1,
    n: int = 2,
    continuous: bool = False,
    reserve_code: bool = False,
) -> np.ndarray:
    """Penalty ``p_x**w_x * p_y**w_y * p_t**w_t`` of a coding for ``N`` rays.

    Parameters
    ----------
    coding : one of :data:`CODINGS`
    n_rays : number or array of numbers >= 2
        Rays N to distinguish (the length of the whole sequence).
    p_x, p_y, p_t : float >= 1
        Penalty per stripe of spatial window, per row, per frame (or colour channel).

    Returns
    -------
    float64 array shaped like ``n_rays``
    """
    for name, p in (("p_x", p_x), ("p_y", p_y), ("p_t", p_t)):
        if not np.isfinite(p) or p <= 0:
            raise ValueError(f"{name} must be a positive number (e.g. 1.1), got {p!r}")
    w_x, w_y, w_t = exponents(coding, n_rays, n=n, continuous=continuous,
                              reserve_code=reserve_code)
    return p_x**w_x * p_y**w_y * p_t**w_t
