"""The codings behind the patterns: De Bruijn, non-recurring and symmetric non-recurring De
Bruijn sequences, Gray codes, random codes, De Bruijn with separators, XOR transition coding, and
their bit planes.

Symbols are integers ``0..k-1``; sequences are cyclic 1-D ``int64`` arrays. A *stripe code* is
the integer whose bits (most significant bit first) are the values of one stripe in the bit
planes, so bit plane ``t`` of a code ``c`` with ``b`` bits is ``(c >> (b - 1 - t)) & 1``.
:mod:`sim.patterns` turns them into projector images.
"""

from __future__ import annotations

import math

import numpy as np

from scenes.limits import check_memory

__all__ = [
    "MAX_SEQUENCE_LENGTH",
    "de_bruijn",
    "non_recurring_de_bruijn",
    "snb",
    "is_prime",
    "symbols_to_bitplanes",
    "bitplanes_to_codes",
    "gray_code",
    "gray_bitplanes",
    "random_bitplanes",
    "debruijn_separator_codes",
    "xor_codes",
]

#: Longest sequence the generators will build (symbols).
MAX_SEQUENCE_LENGTH = 1 << 22


# ---------------------------------------------------------------------------------------------
# validation helpers
# ---------------------------------------------------------------------------------------------

def int_at_least(name: str, value, minimum: int, hint: str = "") -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}{hint}")
    value = int(value)
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}{hint}")
    return value


def _check_length(what: str, length: int, remedy: str = "pass a smaller k or n") -> None:
    if length > MAX_SEQUENCE_LENGTH:
        raise ValueError(
            f"{what} would have {length} symbols, more than the {MAX_SEQUENCE_LENGTH} this "
            f"library builds; {remedy}"
        )


def is_prime(k: int) -> bool:
    """Return True if the integer ``k`` is prime."""
    k = int(k)
    if k < 2:
        return False
    return all(k % d for d in range(2, math.isqrt(k) + 1))


# ---------------------------------------------------------------------------------------------
# sequences
# ---------------------------------------------------------------------------------------------

def de_bruijn(k: int, n: int) -> np.ndarray:
    """De Bruijn sequence B(n, k) over symbols ``0..k-1``.

    Built with the Fredricksen-Kessler-Maiorana construction (concatenation of the Lyndon words
    whose length divides ``n``, in lexicographic order); it starts with ``n`` zeros.

    Returns
    -------
    seq : int64 array, shape (k**n,)
        Cyclic sequence in which every length-``n`` word over ``k`` symbols appears exactly once.
    """
    k = int_at_least("k", k, 1, " (number of symbols)")
    n = int_at_least("n", n, 1, " (word length)")
    _check_length(f"B({n}, {k})", k**n)
    if k == 1:
        return np.zeros(1, dtype=np.int64)
    out: list[int] = []
    a = [0] * (n + 1)
    # iterative FKM: generate Lyndon words in lexicographic order
    t = 1
    a[1] = 0
    while True:
        if n % t == 0:
            out.extend(a[1 : t + 1])
        # next prefix: increment the last non-maximal symbol and extend periodically
        t = n
        while t > 0 and a[t] == k - 1:
            t -= 1
        if t == 0:
            break
        a[t] += 1
        for j in range(t + 1, n + 1):
            a[j] = a[j - t]
    return np.asarray(out, dtype=np.int64)


def _nb2(k: int) -> np.ndarray:
    """NB(2, k) by the paper's reduction: drop one symbol of every equal adjacent pair."""
    seq = de_bruijn(k, 2)
    keep = np.ones(seq.size, dtype=bool)
    keep[1:] = seq[1:] != seq[:-1]
    out = seq[keep]
    # cyclic wrap: a run split across the end
    if out.size > 1 and out[-1] == out[0]:
        out = out[:-1]
    return out


def _nb_euler(k: int, n: int) -> np.ndarray:
    """NB(n, k), n >= 3, as an Euler cycle (iterative Hierholzer) of the reduced graph.

    Node = non-recurring word of length n-1, stored as (first symbol, offsets d_1..d_{n-2})
    with d_i = (w_{i+1} - w_i) mod k in 1..k-1, numbered ``first * M + offsets`` in base k-1
    (d_1 most significant), M = (k-1)**(n-2). Edge label e in 1..k-1 appends
    ``(last + e) mod k``.
    """
    m = (k - 1) ** (n - 2)
    m2 = m // (k - 1)  # (k-1)**(n-3)
    n_nodes = k * m
    ids = np.arange(n_nodes)
    first = ids // m
    offs = ids % m
    digits = np.empty((n_nodes, n - 2), dtype=np.int64)
    rem = offs.copy()
    for i in range(n - 3, -1, -1):
        digits[:, i] = rem % (k - 1) + 1
        rem //= k - 1
    last = ((first + digits.sum(axis=1)) % k).tolist()
    succ_first = ((first + digits[:, 0]) % k).tolist()
    tail = ((offs % m2) * (k - 1)).tolist()
    ptr = [0] * n_nodes

    stack_node = [0]
    stack_sym = [-1]
    circuit: list[int] = []
    while stack_node:
        v = stack_node[-1]
        e = ptr[v]
        if e < k - 1:
            ptr[v] = e + 1
            stack_node.append(succ_first[v] * m + tail[v] + e)
            stack_sym.append((last[v] + e + 1) % k)
        else:
            stack_node.pop()
            circuit.append(stack_sym.pop())
    circuit.pop()  # the start marker
    return np.asarray(circuit[::-1], dtype=np.int64)


def non_recurring_de_bruijn(k: int, n: int) -> np.ndarray:
    """Non-recurring De Bruijn sequence NB(n, k) over symbols ``0..k-1``.

    No symbol equals its neighbour (cyclically) and every non-recurring word of length ``n``
    (no two equal adjacent symbols) appears exactly once.

    Construction and what is guaranteed
    -----------------------------------
    - ``n == 1``: ``0, 1, ..., k-1``.
    - ``n == 2``: the paper's reduction: take B(2, k) and drop one symbol of every equal
      adjacent pair (each ``aa`` occurs once in B(2, k), so runs have length <= 2 and
      ``x a a y -> x a y`` keeps every other pair exactly once).
    - ``n >= 3``: an Euler cycle (iterative Hierholzer, linear time) of the graph whose nodes
      are the non-recurring words of length ``n-1`` and whose edges are the non-recurring
      words of length ``n`` (edge ``w_1..w_n`` goes from ``w_1..w_{n-1}`` to ``w_2..w_n``).

      *Degrees.* From node ``u_1..u_{n-1}`` the edges are ``u_1..u_{n-1} c`` with
      ``c != u_{n-1}``: exactly ``k-1`` of them, each ending in the non-recurring node
      ``u_2..u_{n-1} c``. Symmetrically the in-edges are ``c u_1..u_{n-1}``, ``c != u_1``:
      ``k-1``. So in-degree = out-degree = ``k-1`` everywhere.

      *Strong connectivity.* To go from ``u`` to ``v``: if ``u_{n-1} != v_1`` append
      ``v_1..v_{n-1}``; otherwise first append one symbol ``c != v_1`` (exists for k >= 2),
      then ``v_1..v_{n-1}``. The appended string is non-recurring and joins ``u`` without a
      repeat, so every intermediate window is a node: a path ``u -> v`` exists.

      A strongly connected graph with in = out degree has an Euler circuit; it uses every edge
      (every non-recurring n-word) once, and the symbols it appends form the cyclic sequence.

    Hence NB(n, k) exists for every ``k >= 3`` and ``n >= 1``, with length
    ``k * (k-1)**(n-1)``. For ``k == 2`` the only non-recurring words are ``0101..`` and
    ``1010..``, so NB(n, 2) is the degenerate cyclic sequence ``0 1`` (length 2) for every
    ``n``; for ``n >= 3`` its windows wrap around the sequence more than once. ``k == 1`` has
    no non-recurring cyclic sequence and raises ValueError.

    Returns
    -------
    seq : int64 array, shape (k * (k-1)**(n-1),)
    """
    k = int_at_least("k", k, 2, " (NB needs at least 2 symbols; pass k >= 3 for a useful one)")
    n = int_at_least("n", n, 1, " (word length)")
    length = k * (k - 1) ** (n - 1)
    _check_length(f"NB({n}, {k})", length)
    if n == 1:
        return np.arange(k, dtype=np.int64)
    if k == 2:
        return np.array([0, 1], dtype=np.int64)
    if n == 2:
        return _nb2(k)
    return _nb_euler(k, n)


def _nearest_primes(k: int) -> tuple[int | None, int]:
    below = next((p for p in range(k - 1, 2, -1) if is_prime(p)), None)
    above = next(p for p in range(max(k + 1, 3), 2 * k + 4) if is_prime(p))
    return below, above


def snb(k: int = 7) -> np.ndarray:
    """Symmetric non-recurring De Bruijn sequence SNB(2, k) of the paper, for prime ``k >= 3``.

    ``seq = [(a * b) mod k for a in 1..k-1 for b in 0..k-1]``. Every ordered pair of distinct
    symbols appears exactly once (cyclically), no symbol equals its neighbour, and the sequence
    is mirror symmetric about index 0 and index N/2: ``seq[(c+j) % N] == seq[(c-j) % N]``.

    Returns
    -------
    seq : int64 array, shape (k*(k-1),)
        For k = 7 it starts ``0 1 2 3 4 5 6 0 2 4 6 1 3 5 ...`` (42 symbols).
    """
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
        raise ValueError(f"snb needs an integer prime k >= 3, got {k!r}; pass e.g. k=7")
    k = int(k)
    if k < 3:
        raise ValueError(
            f"snb needs a prime k >= 3, got k={k}; the nearest valid choices are 3 and 5 "
            "(k=7 gives the paper's 3-bit SNB(2,7))"
        )
    _check_length(f"SNB(2, {k})", k * (k - 1))  # before the primality test, slow for huge k
    if not is_prime(k):
        below, above = _nearest_primes(k)
        choices = f"{below} or {above}" if below is not None else f"{above}"
        raise ValueError(f"snb needs a prime k, got k={k}; nearest primes: {choices}")
    a = np.arange(1, k, dtype=np.int64)[:, None]
    b = np.arange(k, dtype=np.int64)[None, :]
    return ((a * b) % k).ravel()


# ---------------------------------------------------------------------------------------------
# bit encodings
# ---------------------------------------------------------------------------------------------

def symbols_to_bitplanes(symbols, n_bits: int | None = None) -> np.ndarray:
    """Binary bit planes of integer stripe codes, most significant bit in plane 0.

    The identity mapping is used: symbol ``s`` -> code ``s``. The paper notes that for
    space-time matching the all-zeros and all-ones codes (``000`` and ``111``) cannot both be
    used (both are flat in time and differ only by albedo), so the default ``n_bits`` is the
    smallest count for which the all-ones code is never used: ``max(symbols) < 2**n_bits - 1``.
    For SNB(2, 7) the symbols 0..6 become 000..110 and ``111`` is the unused code; for any odd
    prime k, ``ceil(log2 k)`` bits already leave the all-ones code free.

    Parameters
    ----------
    symbols : 1-D array of non-negative ints
    n_bits : int, optional
        Bits per code. Given explicitly, only ``max(symbols) < 2**n_bits`` is required (Gray
        and random codes use every code).

    Returns
    -------
    planes : uint8 array, shape (n_bits, len(symbols)), values 0 or 1
    """
    sym = np.asarray(symbols)
    if sym.ndim != 1 or sym.size == 0 or not np.issubdtype(sym.dtype, np.integer):
        raise ValueError(f"symbols must be a non-empty 1-D integer array, got {sym.dtype} "
                         f"shape {sym.shape}")
    if sym.min() < 0:
        raise ValueError(f"symbols must be >= 0, got minimum {sym.min()}")
    top = int(sym.max())
    if n_bits is None:
        n_bits = max(1, (top + 1).bit_length())  # smallest b with top < 2**b - 1
    n_bits = int_at_least("n_bits", n_bits, 1)
    if n_bits > 62 or top >= 2**n_bits:
        raise ValueError(f"symbol {top} does not fit in {n_bits} bits; pass more bits")
    sym = sym.astype(np.int64)
    planes = np.empty((n_bits, sym.size), np.uint8)
    for t in range(n_bits):  # one plane at a time: no (n_bits, L) int64 temporaries
        planes[t] = (sym >> (n_bits - 1 - t)) & 1
    return planes


def bitplanes_to_codes(planes) -> np.ndarray:
    """Inverse of :func:`symbols_to_bitplanes`: (n_bits, L) bits -> int64 codes (L,)."""
    p = np.asarray(planes).astype(np.int64)
    if p.ndim != 2:
        raise ValueError(f"planes must be (n_bits, L), got shape {p.shape}")
    weights = (1 << np.arange(p.shape[0] - 1, -1, -1, dtype=np.int64))[:, None]
    return (p * weights).sum(axis=0)


def gray_code(n_stripes: int) -> np.ndarray:
    """Binary-reflected Gray code values ``i ^ (i >> 1)`` for stripes ``i = 0..N-1`` (int64)."""
    n_stripes = int_at_least("n_stripes", n_stripes, 2, " (Gray code over N stripes)")
    _check_length("a Gray code", n_stripes, "pass fewer stripes (n_stripes)")
    i = np.arange(n_stripes, dtype=np.int64)
    return i ^ (i >> 1)


def gray_bitplanes(n_stripes: int) -> np.ndarray:
    """Gray-code bit planes over N stripes: uint8 (ceil(log2 N), N), MSB in plane 0.

    All N stripe codes are distinct and neighbouring stripes differ in exactly one bit
    (not across the wrap from N-1 to 0 unless N is a power of two).
    """
    codes = gray_code(n_stripes)
    return symbols_to_bitplanes(codes, n_bits=max(1, (n_stripes - 1).bit_length()))


def random_bitplanes(n_stripes: int, n_planes: int = 7, seed: int = 0) -> np.ndarray:
    """Seeded random binary planes: uint8 (n_planes, n_stripes), one fair bit per entry."""
    n_stripes = int_at_least("n_stripes", n_stripes, 1)
    n_planes = int_at_least("n_planes", n_planes, 1, " (number of random planes)")
    seed = int_at_least("seed", seed, 0, " (random seed)")
    _check_length("a random code", n_stripes, "pass fewer stripes (n_stripes)")
    check_memory(n_planes * n_stripes, f"{n_planes} random planes of {n_stripes} stripes",
                 "pass fewer planes or stripes")
    rng = np.random.default_rng(seed)
    return rng.integers(0, 2, size=(n_planes, n_stripes), dtype=np.uint8)


def debruijn_separator_codes(k: int = 7, n: int = 2) -> np.ndarray:
    """Stripe codes of B(n, k) with separator stripes (prior work, paper Fig. 10c).

    Symbol ``s`` -> code ``s + 1``, each followed by a separator stripe of code 0, so equal
    neighbouring symbols stay visible. Needs ``ceil(log2(k+1))`` bit planes.

    Returns
    -------
    codes : int64 array, shape (2 * k**n,)
    """
    k = int_at_least("k", k, 2, " (number of symbols)")
    seq = de_bruijn(k, n)
    codes = np.zeros(2 * seq.size, dtype=np.int64)
    codes[0::2] = seq + 1
    return codes


def xor_codes(k: int = 7, n: int = 2) -> np.ndarray:
    """Stripe colour codes of XOR transition coding (Zhang, Curless, Seitz 2002; Fig. 10d).

    The transitions ``t_j = c_{j-1} XOR c_j`` between neighbouring stripe colours run through
    B(n, k) over the non-zero codes ``1..k`` (so neighbours always differ). ``c_0`` = the first
    transition. If the XOR of all transitions is not zero the colour cycle would not close, so
    the transition sequence is used twice (period ``2 k**n``); for k = 7 it closes after
    ``k**n`` stripes. Needs ``ceil(log2(k+1))`` bit planes.

    Returns
    -------
    codes : int64 array, shape (k**n,) or (2 * k**n,)
    """
    k = int_at_least("k", k, 1, " (number of transition codes)")
    t = de_bruijn(k, n) + 1
    if np.bitwise_xor.reduce(t) != 0:
        t = np.concatenate([t, t])
    return np.bitwise_xor.accumulate(t)
