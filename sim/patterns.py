"""Projection patterns: De Bruijn family sequences, bit encodings and projector images.

Symbols are integers ``0..k-1``; sequences are cyclic 1-D ``int64`` arrays. A *stripe code* is
the integer whose bits (most significant bit first) are the values of one stripe in the bit
planes, so bit plane ``t`` of a code ``c`` with ``b`` bits is ``(c >> (b - 1 - t)) & 1``.

Projector images are float32 ``(T, H, W)`` in ``[0, 1]``: projector pixels, row 0 = top,
column 0 = left as seen from the projector. Stripes are vertical (constant along y), stripe
``j`` covers columns ``j*stripe_px .. (j+1)*stripe_px - 1`` and the stripe codes of one period
are tiled cyclically along x (stripe ``j`` shows code ``sequence[j % period]``).

Families (:data:`FAMILIES`, a registry: name -> :class:`PatternFamily`; a new family is one
builder returning :class:`StripeBits` plus one :func:`register_family` call, and then works in
:func:`pattern_set`, :meth:`PatternSet.from_dict` and the ``activestereo`` commands):

``snb``
    The paper's symmetric non-recurring De Bruijn sequence SNB(2, k) (prime ``k``, default 7),
    one stripe per symbol, ``ceil(log2 k)`` bit planes (3 for k = 7), symbol ``s`` -> code ``s``.
``gray``
    Binary-reflected Gray code over N stripes, ``ceil(log2 N)`` planes. Default
    ``N = k(k-1)`` (42 for k = 7, the SNB period, so 6 planes as in the paper's GRAY set).
``random``
    Seeded random binary planes (default 7), one random bit per stripe per plane, over every
    stripe of the image (not tiled unless ``n_stripes`` asks for a period).
``debruijn-separator``
    Prior work (paper's Fig. 10c, Salvi et al.): B(2, k) with a separator stripe (code 0)
    after every symbol stripe; symbol ``s`` -> code ``s + 1``; ``ceil(log2(k+1))`` planes.
``xor``
    Prior work (Fig. 10d, Zhang/Curless/Seitz 2002): the *transitions* between neighbouring
    stripe colours form B(2, k) over the non-zero codes ``1..k``; stripe colour
    ``c_j = c_{j-1} XOR t_j``; ``ceil(log2(k+1))`` planes (the colour channels as bit planes).

The single-shot SNB image (:func:`single_shot_snb`, Fig. 6c) puts all bits of each stripe's
symbol into one image, stacked along y in bands of ``band_px`` rows (plane 0 on top),
repeating down the image.
"""

from __future__ import annotations

import hashlib
import inspect
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

__all__ = [
    "FAMILIES",
    "MAX_PATTERN_BYTES",
    "SINGLE_SHOT_FAMILY",
    "FamilyParameter",
    "PatternFamily",
    "PatternSet",
    "StripeBits",
    "get_family",
    "register_family",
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
    "pattern_set",
    "single_shot_snb",
]

#: Largest pattern stack (float32 bytes) :func:`pattern_set` will allocate.
MAX_PATTERN_BYTES = 2 * 1024**3

#: Longest sequence the generators will build (symbols).
MAX_SEQUENCE_LENGTH = 1 << 22


# ---------------------------------------------------------------------------------------------
# validation helpers
# ---------------------------------------------------------------------------------------------

def _int_at_least(name: str, value, minimum: int, hint: str = "") -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}{hint}")
    value = int(value)
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}{hint}")
    return value


def _check_length(what: str, length: int) -> None:
    if length > MAX_SEQUENCE_LENGTH:
        raise ValueError(
            f"{what} would have {length} symbols, more than the {MAX_SEQUENCE_LENGTH} this "
            "library builds; pass a smaller k or n"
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
    k = _int_at_least("k", k, 1, " (number of symbols)")
    n = _int_at_least("n", n, 1, " (word length)")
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
    k = _int_at_least("k", k, 2, " (NB needs at least 2 symbols; pass k >= 3 for a useful one)")
    n = _int_at_least("n", n, 1, " (word length)")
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
    if not is_prime(k):
        below, above = _nearest_primes(k)
        choices = f"{below} or {above}" if below is not None else f"{above}"
        raise ValueError(f"snb needs a prime k, got k={k}; nearest primes: {choices}")
    _check_length(f"SNB(2, {k})", k * (k - 1))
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
    n_bits = _int_at_least("n_bits", n_bits, 1)
    if n_bits > 62 or top >= 2**n_bits:
        raise ValueError(f"symbol {top} does not fit in {n_bits} bits; pass more bits")
    shifts = np.arange(n_bits - 1, -1, -1, dtype=np.int64)[:, None]
    return ((sym.astype(np.int64)[None, :] >> shifts) & 1).astype(np.uint8)


def bitplanes_to_codes(planes) -> np.ndarray:
    """Inverse of :func:`symbols_to_bitplanes`: (n_bits, L) bits -> int64 codes (L,)."""
    p = np.asarray(planes).astype(np.int64)
    if p.ndim != 2:
        raise ValueError(f"planes must be (n_bits, L), got shape {p.shape}")
    weights = (1 << np.arange(p.shape[0] - 1, -1, -1, dtype=np.int64))[:, None]
    return (p * weights).sum(axis=0)


def gray_code(n_stripes: int) -> np.ndarray:
    """Binary-reflected Gray code values ``i ^ (i >> 1)`` for stripes ``i = 0..N-1`` (int64)."""
    n_stripes = _int_at_least("n_stripes", n_stripes, 2, " (Gray code over N stripes)")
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
    n_stripes = _int_at_least("n_stripes", n_stripes, 1)
    n_planes = _int_at_least("n_planes", n_planes, 1, " (number of random planes)")
    seed = _int_at_least("seed", seed, 0, " (random seed)")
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
    k = _int_at_least("k", k, 2, " (number of symbols)")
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
    k = _int_at_least("k", k, 1, " (number of transition codes)")
    t = de_bruijn(k, n) + 1
    if np.bitwise_xor.reduce(t) != 0:
        t = np.concatenate([t, t])
    return np.bitwise_xor.accumulate(t)


# ---------------------------------------------------------------------------------------------
# projector images
# ---------------------------------------------------------------------------------------------

#: ``PatternSet.family`` of the single-shot SNB image (:func:`single_shot_snb`).
SINGLE_SHOT_FAMILY = "snb-single-shot"


def _array_sha256(a: np.ndarray) -> str:
    """Hex sha256 of an array's dtype, shape and C-order bytes (as sim.render hashes images)."""
    a = np.ascontiguousarray(a)
    digest = hashlib.sha256(f"{a.dtype}{a.shape}".encode())
    digest.update(a.tobytes())
    return digest.hexdigest()


@dataclass(frozen=True)
class PatternSet:
    """A set of projector images and the codes behind them.

    Attributes
    ----------
    family : str
        A name in :data:`FAMILIES`, or ``"snb-single-shot"`` (:data:`SINGLE_SHOT_FAMILY`).
    images : float32 array (T, H, W), values 0.0 or 1.0, read-only
        Projector pixels, row 0 = top, column 0 = left as seen from the projector.
    stripe_px : int
        Stripe width in projector pixels.
    codewords : uint8 array (n_stripes_in_image, T), read-only
        Bits of each stripe of the image (stripe j = columns j*stripe_px ...), frame order.
        For the single-shot image (T = 1) the columns are the y bands (plane 0 = top band).
    sequence : int64 array or None
        Stripe codes of one period (stripe j shows ``sequence[j % period]``); None for
        random planes.
    params : dict
        JSON-ready description (family, width, height, stripe_px, n_planes, period_stripes,
        k, seed, code mapping ...).
    parameters : dict
        The keyword arguments that built the set (width, height, stripe_px and the family's
        own, defaults filled in; None = the family's own choice): ``pattern_set(family,
        **parameters)`` (``single_shot_snb(**parameters)`` for the single-shot image) rebuilds it.
    """

    family: str
    images: np.ndarray
    stripe_px: int
    codewords: np.ndarray
    sequence: np.ndarray | None
    params: dict = field(default_factory=dict)
    parameters: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        """Number of projector images T."""
        return int(self.images.shape[0])

    @property
    def n_stripes(self) -> int:
        """Number of (possibly partial) stripes across the image width."""
        return int(self.codewords.shape[0])

    @cached_property
    def sha256(self) -> str:
        """Hex sha256 of the images' dtype, shape and bytes (the hash sim.render records)."""
        return _array_sha256(self.images)

    def to_dict(self) -> dict:
        """JSON-ready record of the set; :meth:`from_dict` rebuilds the identical set from it.

        Keys: ``family``, ``parameters`` (every argument that made it), ``sequence`` (stripe
        codes of one period as ints, None for random planes), ``n_patterns`` (T), ``shape``
        ([T, H, W]), ``sha256`` (of the images), ``stripe_px`` and ``params`` (the
        description in :attr:`params`).
        """
        return {
            "family": self.family,
            "parameters": dict(self.parameters),
            "sequence": None if self.sequence is None else [int(s) for s in self.sequence],
            "n_patterns": self.n_frames,
            "shape": [int(n) for n in self.images.shape],
            "sha256": self.sha256,
            "stripe_px": int(self.stripe_px),
            "params": dict(self.params),
        }

    @classmethod
    def from_dict(cls, record: Mapping) -> PatternSet:
        """The pattern set a :meth:`to_dict` record describes, rebuilt from its parameters.

        A record with a ``sha256`` must rebuild to exactly those images (else ValueError: it
        was made by a different version of this module).
        """
        if not isinstance(record, Mapping) or not isinstance(record.get("family"), str) \
                or not isinstance(record.get("parameters"), Mapping):
            got = sorted(record) if isinstance(record, Mapping) else type(record).__name__
            raise ValueError(f"a pattern set record needs 'family' and a 'parameters' dict, got "
                             f"{got}; pass what PatternSet.to_dict() returns")
        family, parameters = record["family"], dict(record["parameters"])
        if family == SINGLE_SHOT_FAMILY:
            allowed = set(inspect.signature(single_shot_snb).parameters)
            unknown = sorted(set(parameters) - allowed)
            if unknown:
                raise ValueError(f"{family} takes no parameter(s) {', '.join(unknown)}; pass "
                                 f"only {', '.join(sorted(allowed))}")
            rebuilt = single_shot_snb(**parameters)
        else:
            rebuilt = pattern_set(family, **parameters)
        if "sha256" in record and record["sha256"] != rebuilt.sha256:
            raise ValueError(f"the {family} pattern set rebuilt from {parameters} has sha256 "
                             f"{rebuilt.sha256[:12]}..., the record says "
                             f"{str(record['sha256'])[:12]}...; it was made by another version "
                             "of sim.patterns")
        return rebuilt


def _memory_limit() -> int:
    """MAX_PATTERN_BYTES, or the memory the OS says is available if that is less."""
    limit = MAX_PATTERN_BYTES
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    limit = min(limit, int(line.split()[1]) * 1024)
                    break
    except (OSError, ValueError, IndexError):
        pass
    return limit


def _check_image_size(n_frames: int, height: int, width: int) -> None:
    nbytes = 4 * n_frames * height * width
    limit = _memory_limit()
    if nbytes > limit:
        raise ValueError(
            f"a pattern of {n_frames} x {height} x {width} float32 needs "
            f"{nbytes / 2**30:.2f} GiB, more than the {limit / 2**30:.2f} GiB allowed; pass a "
            "smaller width/height (the default projector is 1024 x 768) or fewer planes"
        )


def _freeze(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def _stripe_planes(planes: np.ndarray, width: int, stripe_px: int) -> tuple[np.ndarray, np.ndarray]:
    """Tile (T, period) stripe bits along x: returns (row bits (T, W), codewords (S, T))."""
    period = planes.shape[1]
    n_img = -(-width // stripe_px)
    stripe_of_col = np.arange(width) // stripe_px
    row = planes[:, stripe_of_col % period]
    codewords = np.ascontiguousarray(planes[:, np.arange(n_img) % period].T)
    return row, codewords


def _check_common(width, height, stripe_px):
    width = _int_at_least("width", width, 1, " (projector width in pixels)")
    height = _int_at_least("height", height, 1, " (projector height in pixels)")
    stripe_px = _int_at_least("stripe_px", stripe_px, 1, " (stripe width in projector pixels)")
    return width, height, stripe_px


def _fixed_planes(name: str, n_planes, needed: int) -> int:
    if n_planes is not None and n_planes != needed:
        raise ValueError(
            f"{name} with these parameters has {needed} bit planes, got n_planes={n_planes}; "
            "leave n_planes out"
        )
    return needed


# ---------------------------------------------------------------------------------------------
# the family registry
# ---------------------------------------------------------------------------------------------

_COMMON_ARGUMENTS = ("width", "height", "stripe_px")
_NAME_RE = re.compile(r"^[a-z][a-z0-9]*(-[a-z0-9]+)*$")
#: Names the CLI uses for other things (``activestereo render --patterns single-shot|none``).
_RESERVED_NAMES = ("single-shot", "none", SINGLE_SHOT_FAMILY)


@dataclass(frozen=True)
class StripeBits:
    """What a family's builder returns: the stripe bits of one period, before tiling.

    Attributes
    ----------
    planes : uint8 array (T, period), values 0 or 1
        Bit ``t`` of stripe ``j`` of the period (plane 0 = frame 0).
    sequence : int64 array (period,) or None
        The stripe codes of the period (None where there is no code sequence, e.g. random).
    params : dict
        Family-specific JSON-ready entries of :attr:`PatternSet.params` (k, seed, code_map ...).
    """

    planes: np.ndarray
    sequence: np.ndarray | None
    params: dict = field(default_factory=dict)


@dataclass(frozen=True)
class FamilyParameter:
    """One integer keyword argument of a family's builder (also ``--flag`` of the CLI).

    ``default`` None means "the builder chooses" (e.g. planes that follow from k); ``minimum``
    is checked before the builder is called; ``help`` is one short phrase for this family.
    """

    name: str
    default: int | None
    help: str
    minimum: int = 1
    cli_flag: str = ""  # "" -> "--" + name with "_" -> "-"

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ValueError(f"a family parameter name must be a Python identifier, got "
                             f"{self.name!r}; pass e.g. 'n_levels'")
        if self.name in _COMMON_ARGUMENTS or self.name == "family":
            raise ValueError(f"parameter {self.name!r} is common to every family; declare only "
                             "the family's own parameters")
        if self.default is not None:
            _int_at_least(f"default of parameter {self.name}", self.default, self.minimum)
        if not self.cli_flag:
            object.__setattr__(self, "cli_flag", "--" + self.name.replace("_", "-"))
        elif not self.cli_flag.startswith("--"):
            raise ValueError(f"cli_flag must start with '--', got {self.cli_flag!r}")


@dataclass(frozen=True)
class PatternFamily:
    """One registered pattern family (see :func:`register_family`).

    Attributes
    ----------
    name : str
        Key in :data:`FAMILIES`, ``PatternSet.family``, the CLI's family argument.
    build : callable
        ``build(*, width, height, stripe_px, **parameters) -> StripeBits``; ``parameters`` are
        this family's :attr:`parameters`, checked and with defaults filled in.
    description : str
        One line for help texts.
    default_planes : int
        Number of images T with the default parameters.
    parameters : tuple of FamilyParameter
        The family's own keyword arguments of :func:`pattern_set`, in builder order.
    """

    name: str
    build: Callable[..., StripeBits]
    description: str
    default_planes: int
    parameters: tuple[FamilyParameter, ...] = ()

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the family's own keyword arguments."""
        return tuple(p.name for p in self.parameters)


#: The pattern families by name, in registration order; add one with :func:`register_family`.
FAMILIES: dict[str, PatternFamily] = {}


def register_family(
    name: str,
    build: Callable[..., StripeBits],
    *,
    description: str,
    default_planes: int,
    parameters: Sequence[FamilyParameter] = (),
) -> PatternFamily:
    """Add a pattern family to :data:`FAMILIES`; returns its record.

    The family then works in :func:`pattern_set`, :meth:`PatternSet.from_dict`,
    ``activestereo patterns|uniqueness NAME`` (one ``--flag`` per parameter) and
    ``activestereo render --patterns NAME``. ``name``: lower case words joined by "-".
    """
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise ValueError(f"family name must be lower-case words joined by '-', got {name!r}; "
                         "pass e.g. 'my-code'")
    if name in FAMILIES or name in _RESERVED_NAMES:
        raise ValueError(f"pattern family {name!r} is already taken; pick another name")
    if not callable(build):
        raise ValueError(f"build of family {name} must be callable, got {build!r}")
    if not isinstance(description, str) or not description.strip():
        raise ValueError(f"family {name} needs a one-line description, got {description!r}")
    default_planes = _int_at_least("default_planes", default_planes, 1,
                                   f" (images of {name} with default parameters)")
    parameters = tuple(parameters)
    if not all(isinstance(p, FamilyParameter) for p in parameters):
        raise ValueError(f"parameters of family {name} must be FamilyParameter records")
    names = [p.name for p in parameters]
    if len(set(names)) != len(names):
        raise ValueError(f"family {name} declares a parameter twice: {names}")
    for p in parameters:
        for other in FAMILIES.values():
            for q in other.parameters:
                if q.name == p.name and q.cli_flag != p.cli_flag:
                    raise ValueError(f"parameter {p.name} of {name} has flag {p.cli_flag} but "
                                     f"{other.name} uses {q.cli_flag}; pass cli_flag="
                                     f"{q.cli_flag!r}")
    family = PatternFamily(name=name, build=build, description=description.strip(),
                           default_planes=default_planes, parameters=parameters)
    FAMILIES[name] = family
    return family


def get_family(name: str) -> PatternFamily:
    """The registered :class:`PatternFamily` called ``name`` (ValueError naming the choices)."""
    family = FAMILIES.get(name) if isinstance(name, str) else None
    if family is None:
        raise ValueError(f"unknown pattern family {name!r}; pass one of {', '.join(FAMILIES)}")
    return family


def _family_arguments(family: PatternFamily, seed, given: dict) -> dict:
    """The family's keyword arguments: given values checked, the others at their defaults."""
    given = {n: v for n, v in given.items() if v is not None}
    for n in given:
        if n not in family.parameter_names:
            users = [f.name for f in FAMILIES.values() if n in f.parameter_names]
            takes = ", ".join(family.parameter_names) or "no parameters of its own"
            where = (f"{n} applies to {', '.join(users)} only" if users
                     else f"no registered family takes {n}")
            raise ValueError(f"{family.name} takes {takes}; {where}; leave {n} out")
    arguments = {}
    for p in family.parameters:
        value = seed if p.name == "seed" else given.get(p.name)
        if value is None:
            value = p.default
        else:
            value = _int_at_least(p.name, value, p.minimum, f" ({family.name}: {p.help})")
        arguments[p.name] = value
    return arguments


def _check_bits(name: str, bits) -> StripeBits:
    """The builder's result, checked: uint8 0/1 planes (T, period), int64 codes or None."""
    hint = ("; a family builder must return StripeBits(planes uint8 (T, period) of 0/1, "
            "sequence int64 (period,) or None, params dict)")
    if not isinstance(bits, StripeBits):
        raise ValueError(f"family {name}'s builder returned {type(bits).__name__}{hint}")
    planes = bits.planes
    if not isinstance(planes, np.ndarray) or planes.dtype != np.uint8 or planes.ndim != 2 \
            or 0 in planes.shape or planes.max() > 1:
        raise ValueError(f"family {name}'s builder returned bad planes{hint}")
    seq = bits.sequence
    if seq is not None and (not isinstance(seq, np.ndarray) or seq.dtype != np.int64
                            or seq.shape != (planes.shape[1],)):
        raise ValueError(f"family {name}'s builder returned a bad sequence{hint}")
    if not isinstance(bits.params, dict):
        raise ValueError(f"family {name}'s builder returned params that are not a dict{hint}")
    return bits


def pattern_set(
    family: str,
    *,
    width: int = 1024,
    height: int = 768,
    stripe_px: int = 4,
    seed: int | None = None,
    **parameters,
) -> PatternSet:
    """Build a whole pattern set of a registered family for a W x H projector.

    Parameters
    ----------
    family : str
        A name in :data:`FAMILIES` (see the module docstring).
    width, height : int
        Projector size in pixels.
    stripe_px : int
        Stripe width in projector pixels.
    seed : int, optional
        Seed of seeded families (``random``, default 0); families without random bits ignore
        it, so one capture seed can be passed to any family.
    **parameters
        The family's own integer arguments (``FAMILIES[family].parameters``); None = default.
        ``n_planes``: ``random``'s plane count (7); ``gray``'s planes, N = 2**n_planes stripes
        when ``n_stripes`` is not given; fixed by k for the other families (leave it out).
        ``k``: alphabet size: prime for ``snb``; symbols (``debruijn-separator``) or transition
        codes (``xor``), at most 2**planes - 1; ``gray``'s default N = k(k-1).
        ``n_stripes``: ``gray``'s N (then tiled); ``random``'s tiling period (default: every
        stripe of the image gets its own random bits). A parameter the family does not take
        is a ValueError.

    Returns
    -------
    PatternSet
        ``images`` float32 (T, H, W) in {0, 1}; ``codewords`` uint8 (ceil(W/stripe_px), T).
    """
    record = get_family(family)
    width, height, stripe_px = _check_common(width, height, stripe_px)
    arguments = _family_arguments(record, seed, parameters)
    bits = _check_bits(record.name, record.build(width=width, height=height,
                                                 stripe_px=stripe_px, **arguments))
    planes = bits.planes
    n_img = -(-width // stripe_px)
    n_frames = planes.shape[0]
    _check_image_size(n_frames, height, width)
    row, codewords = _stripe_planes(planes, width, stripe_px)
    images = np.empty((n_frames, height, width), dtype=np.float32)
    images[:] = row[:, None, :]
    params: dict = {"family": record.name, "width": width, "height": height,
                    "stripe_px": stripe_px}
    params.update(bits.params)
    params.update(n_planes=int(n_frames), period_stripes=int(planes.shape[1]),
                  n_stripes_image=int(n_img), bit_order="plane 0 = most significant bit")
    parameters = {"width": width, "height": height, "stripe_px": stripe_px, **arguments}
    return PatternSet(family=record.name, images=_freeze(images), stripe_px=stripe_px,
                      codewords=_freeze(codewords), sequence=bits.sequence, params=params,
                      parameters=parameters)


# ---------------------------------------------------------------------------------------------
# the registered families (builders: see PatternFamily.build)
# ---------------------------------------------------------------------------------------------

def _fixed_planes_parameter(what: str) -> FamilyParameter:
    return FamilyParameter("n_planes", None, f"fixed by k ({what}); leave it out",
                           cli_flag="--planes")


def _build_snb(*, width: int, height: int, stripe_px: int, k: int, n_planes: int | None
               ) -> StripeBits:
    """SNB(2, k), symbol s -> code s, ceil(log2 k) planes."""
    sequence = snb(k)
    n_bits = _fixed_planes("snb", n_planes, max(1, (k - 1).bit_length()))
    planes = symbols_to_bitplanes(sequence, n_bits=n_bits)
    return StripeBits(planes, sequence, {
        "k": k, "code_map": "symbol s -> code s (MSB in plane 0); all-ones code unused"})


def _build_gray(*, width: int, height: int, stripe_px: int, k: int, n_planes: int | None,
                n_stripes: int | None) -> StripeBits:
    """Binary-reflected Gray code over N stripes, ceil(log2 N) planes."""
    if n_stripes is None:
        n_stripes = 2**n_planes if n_planes is not None else k * (k - 1)
    if n_stripes < 2:
        raise ValueError("gray needs n_stripes >= 2")
    needed = max(1, (n_stripes - 1).bit_length())
    if n_planes is not None and n_planes != needed:
        raise ValueError(f"a Gray code over {n_stripes} stripes has {needed} planes, got "
                         f"n_planes={n_planes}; pass only one of n_planes / n_stripes")
    sequence = gray_code(n_stripes)
    planes = symbols_to_bitplanes(sequence, n_bits=needed)
    return StripeBits(planes, sequence, {
        "code_map": "stripe i -> i ^ (i >> 1) (binary-reflected Gray, MSB plane 0)"})


def _build_random(*, width: int, height: int, stripe_px: int, seed: int, n_planes: int,
                  n_stripes: int | None) -> StripeBits:
    """Seeded fair random bits per stripe and plane, untiled unless n_stripes is given."""
    period = -(-width // stripe_px) if n_stripes is None else n_stripes
    _check_image_size(n_planes, height, width)
    planes = random_bitplanes(period, n_planes, seed)
    return StripeBits(planes, None, {
        "seed": int(seed), "tiled": n_stripes is not None,
        "code_map": "independent fair random bit per stripe per plane"})


def _build_debruijn_separator(*, width: int, height: int, stripe_px: int, k: int,
                              n_planes: int | None) -> StripeBits:
    """B(2, k) symbol s -> code s + 1 with a code-0 separator stripe after each symbol."""
    n_bits = _fixed_planes("debruijn-separator", n_planes, max(1, k.bit_length()))
    sequence = debruijn_separator_codes(k, 2)
    return StripeBits(symbols_to_bitplanes(sequence, n_bits=n_bits), sequence, {
        "k": k, "code_map": "B(2,k) symbol s -> code s+1, separator stripe code 0"})


def _build_xor(*, width: int, height: int, stripe_px: int, k: int, n_planes: int | None
               ) -> StripeBits:
    """XOR transition coding: colour c_j = c_(j-1) XOR t_j, transitions B(2, k) + 1."""
    n_bits = _fixed_planes("xor", n_planes, max(1, k.bit_length()))
    sequence = xor_codes(k, 2)
    return StripeBits(symbols_to_bitplanes(sequence, n_bits=n_bits), sequence, {
        "k": k, "code_map": "colour c_j = c_(j-1) XOR t_j, transitions t = B(2,k)+1"})


register_family(
    "snb", _build_snb, default_planes=3,
    description="the paper's SNB(2, k): k(k-1) stripes, ceil(log2 k) planes (42 and 3 at k = 7)",
    parameters=(FamilyParameter("k", 7, "prime alphabet size (7)"),
                _fixed_planes_parameter("ceil(log2 k)")))
register_family(
    "gray", _build_gray, default_planes=6,
    description="binary-reflected Gray code over N = k(k-1) stripes, ceil(log2 N) planes",
    parameters=(FamilyParameter("k", 7, "default N = k(k-1) stripes (7)"),
                FamilyParameter("n_planes", None, "planes, N = 2**planes stripes",
                                cli_flag="--planes"),
                FamilyParameter("n_stripes", None, "stripes N the code spans (k(k-1))")))
register_family(
    "random", _build_random, default_planes=7,
    description="seeded random planes, one fair bit per stripe (untiled)",
    parameters=(FamilyParameter("seed", 0, "seed of the random bits (0)", minimum=0),
                FamilyParameter("n_planes", 7, "number of planes (7)", cli_flag="--planes"),
                FamilyParameter("n_stripes", None, "tiling period in stripes (none)")))
register_family(
    "debruijn-separator", _build_debruijn_separator, default_planes=3,
    description="prior work (Fig. 10c): B(2, k) with separator stripes, ceil(log2(k+1)) planes",
    parameters=(FamilyParameter("k", 7, "symbols of B(2, k) (7)"),
                _fixed_planes_parameter("ceil(log2(k+1))")))
register_family(
    "xor", _build_xor, default_planes=3,
    description="prior work (Fig. 10d): XOR transition coding over B(2, k), ceil(log2(k+1)) "
                "planes",
    parameters=(FamilyParameter("k", 7, "transition codes of B(2, k) (7)"),
                _fixed_planes_parameter("ceil(log2(k+1))")))


def single_shot_snb(
    *, width: int = 1024, height: int = 768, stripe_px: int = 4, band_px: int = 2, k: int = 7
) -> PatternSet:
    """The single-shot SNB image for ordinary block stereo (paper Fig. 6c).

    Each stripe's ``ceil(log2 k)`` bits are stacked along y: rows ``[b*band_px, (b+1)*band_px)``
    show plane ``b`` (MSB on top), and the band pattern repeats down the image, so any window
    at least ``n_bits * band_px`` rows tall sees every bit of the stripes it covers.

    Returns
    -------
    PatternSet
        family ``"snb-single-shot"``, ``images`` float32 (1, H, W), ``codewords`` uint8
        (n_stripes_in_image, n_bits) with the band bits of each stripe.
    """
    width, height, stripe_px = _check_common(width, height, stripe_px)
    band_px = _int_at_least("band_px", band_px, 1, " (rows per bit band)")
    sequence = snb(k)
    n_bits = max(1, (k - 1).bit_length())
    planes = symbols_to_bitplanes(sequence, n_bits=n_bits)
    _check_image_size(1, height, width)
    row, codewords = _stripe_planes(planes, width, stripe_px)
    band_of_row = (np.arange(height) // band_px) % n_bits
    images = row[band_of_row].astype(np.float32)[None]
    params = {
        "family": "snb-single-shot", "width": width, "height": height, "stripe_px": stripe_px,
        "band_px": band_px, "k": int(k), "single_shot": True, "n_planes": 1,
        "n_bits": n_bits, "period_stripes": int(sequence.size),
        "n_stripes_image": int(codewords.shape[0]),
        "code_map": "symbol s -> code s; bit b (MSB first) in rows of band (y // band_px) % n_bits",
        "bit_order": "band 0 (top) = most significant bit",
    }
    parameters = {"width": width, "height": height, "stripe_px": stripe_px, "band_px": band_px,
                  "k": int(k)}
    return PatternSet(family=SINGLE_SHOT_FAMILY, images=_freeze(images), stripe_px=stripe_px,
                      codewords=_freeze(codewords), sequence=sequence, params=params,
                      parameters=parameters)
