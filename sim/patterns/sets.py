"""Pattern sets: projector images of the codings in :mod:`sim.patterns.codes`, the registered
families, and pattern sets that describe themselves.

Projector images are float32 ``(T, H, W)`` in ``[0, 1]``: projector pixels, row 0 = top,
column 0 = left as seen from the projector. Stripes are vertical (constant along y), stripe
``j`` covers columns ``j*stripe_px .. (j+1)*stripe_px - 1`` and the stripe codes of one period
are tiled cyclically along x (stripe ``j`` shows code ``sequence[j % period]``; codes as in
:mod:`sim.patterns.codes`, most significant bit in plane 0).

Families (:data:`FAMILIES`, the registry of :mod:`sim.patterns.families`: name ->
:class:`PatternFamily`; a new family is one builder returning :class:`StripeBits` plus one
:func:`register_family` call, here, and then works in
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
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from scenes.limits import check_memory
from sim.patterns.codes import (
    MAX_SEQUENCE_LENGTH,
    debruijn_separator_codes,
    gray_code,
    int_at_least,
    random_bitplanes,
    snb,
    symbols_to_bitplanes,
    xor_codes,
)
from sim.patterns.families import (
    FAMILIES,
    SINGLE_SHOT_FAMILY,
    FamilyParameter,
    PatternFamily,
    StripeBits,
    checked_bits,
    family_arguments,
    get_family,
    register_family,
)

__all__ = [
    "FAMILIES",
    "SINGLE_SHOT_FAMILY",
    "FamilyParameter",
    "PatternFamily",
    "PatternSet",
    "StripeBits",
    "array_sha256",
    "get_family",
    "register_family",
    "pattern_set",
    "single_shot_snb",
]

def array_sha256(a: np.ndarray) -> str:
    """Hex sha256 of an array's dtype, shape and C-order bytes (how the render cache and
    ``capture.json`` identify pattern images)."""
    a = np.ascontiguousarray(a)
    digest = hashlib.sha256(f"{a.dtype}{a.shape}".encode())
    digest.update(a)  # the buffer itself: no copy of a large stack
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
        return array_sha256(self.images)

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
        if family == "file":  # images from a file: read it again
            from sim.patterns.files import pattern_file_from_record

            return pattern_file_from_record(record)
        name = "single-shot" if family == SINGLE_SHOT_FAMILY else family
        taken = {"width", "height", "stripe_px", *get_family(name).parameter_names}
        unknown = sorted(set(parameters) - taken)
        if unknown:
            raise ValueError(f"{family} takes no parameter(s) {', '.join(unknown)}; pass only "
                             f"{', '.join(sorted(taken))}")
        rebuilt = pattern_set(name, **parameters)
        if rebuilt is None:
            raise ValueError(f"a {family} record describes no pattern set (the projector is "
                             "off); pass the record of a pattern set")
        if "sha256" in record and record["sha256"] != rebuilt.sha256:
            raise ValueError(f"the {family} pattern set rebuilt from {parameters} has sha256 "
                             f"{rebuilt.sha256[:12]}..., the record says "
                             f"{str(record['sha256'])[:12]}...; it was made by another version "
                             "of sim.patterns")
        return rebuilt


def _check_image_size(n_frames: int, height: int, width: int) -> None:
    """Refuse (ValueError) a (T, H, W) float32 stack larger than scenes.limits allows."""
    check_memory(4 * n_frames * height * width,
                 f"a pattern of {n_frames} x {height} x {width} float32",
                 "pass a smaller width/height (the default projector is 1024 x 768) or fewer "
                 "planes")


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
    width = int_at_least("width", width, 1, " (projector width in pixels)")
    height = int_at_least("height", height, 1, " (projector height in pixels)")
    stripe_px = int_at_least("stripe_px", stripe_px, 1, " (stripe width in projector pixels)")
    if stripe_px > width:
        raise ValueError(f"stripe_px (--stripe-px) = {stripe_px} is wider than the {width}-px "
                         f"projector image (one stripe would cover it); pass at most {width}")
    return width, height, stripe_px


def _fixed_planes(name: str, n_planes, needed: int) -> int:
    if n_planes is not None and n_planes != needed:
        raise ValueError(
            f"{name} with these parameters has {needed} bit planes, got n_planes={n_planes}; "
            "leave n_planes out"
        )
    return needed


def pattern_set(
    family: str,
    *,
    width: int = 1024,
    height: int = 768,
    stripe_px: int = 4,
    seed: int | None = None,
    **parameters,
) -> PatternSet | None:
    """Build a whole pattern set of a registered family for a W x H projector (None for
    ``none``, the projector off).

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
    arguments = family_arguments(record, seed, parameters)
    if record.kind == "off":
        return None
    if record.kind == "image":
        return record.build(width=width, height=height, stripe_px=stripe_px, **arguments)
    bits = checked_bits(record.name, record.build(width=width, height=height,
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

#: Largest k of the k-symbol families: k(k-1) (SNB) and k**2 (B(2, k)) stripes stay within
#: MAX_SEQUENCE_LENGTH; largest Gray plane count: 2**planes stripes within it.
_MAX_K = math.isqrt(MAX_SEQUENCE_LENGTH)
_MAX_PLANES = MAX_SEQUENCE_LENGTH.bit_length() - 1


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
    "snb", _build_snb, default_planes=3, label="SNB",
    description="the paper's SNB(2, k): k(k-1) stripes, ceil(log2 k) planes (42 and 3 at k = 7)",
    parameters=(FamilyParameter("k", 7, f"prime alphabet size <= {_MAX_K} (7)", maximum=_MAX_K),
                _fixed_planes_parameter("ceil(log2 k)")))
register_family(
    "gray", _build_gray, default_planes=6, label="GRAY",
    description="binary-reflected Gray code over N = k(k-1) stripes, ceil(log2 N) planes",
    parameters=(FamilyParameter("k", 7, f"default N = k(k-1) stripes, k <= {_MAX_K} (7)",
                                maximum=_MAX_K),
                FamilyParameter("n_planes", None, f"planes <= {_MAX_PLANES}, N = 2**planes "
                                "stripes", cli_flag="--planes", maximum=_MAX_PLANES),
                FamilyParameter("n_stripes", None, f"stripes N the code spans, <= "
                                f"{MAX_SEQUENCE_LENGTH} (k(k-1))", maximum=MAX_SEQUENCE_LENGTH)))
register_family(
    "random", _build_random, default_planes=7, label="RAND",
    description="seeded random planes, one fair bit per stripe (untiled)",
    parameters=(FamilyParameter("seed", 0, "seed of the random bits (0)", minimum=0),
                FamilyParameter("n_planes", 7, "number of planes (7)", cli_flag="--planes"),
                FamilyParameter("n_stripes", None, f"tiling period in stripes, <= "
                                f"{MAX_SEQUENCE_LENGTH} (none)", maximum=MAX_SEQUENCE_LENGTH)))
register_family(
    "debruijn-separator", _build_debruijn_separator, default_planes=3, label="DB+SEP",
    description="prior work (Fig. 10c): B(2, k) with separator stripes, ceil(log2(k+1)) planes",
    parameters=(FamilyParameter("k", 7, f"symbols of B(2, k), <= {_MAX_K} (7)", maximum=_MAX_K),
                _fixed_planes_parameter("ceil(log2(k+1))")))
register_family(
    "xor", _build_xor, default_planes=3, label="XOR",
    description="prior work (Fig. 10d): XOR transition coding over B(2, k), ceil(log2(k+1)) "
                "planes",
    parameters=(FamilyParameter("k", 7, f"transition codes of B(2, k), <= {_MAX_K} (7)",
                                maximum=_MAX_K),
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
    band_px = int_at_least("band_px", band_px, 1, " (rows per bit band)")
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


register_family(
    "single-shot", single_shot_snb, default_planes=1, kind="image", label="SNB single-shot",
    description="the SNB(2, k) in one image (Fig. 6c): each stripe's bits stacked in y bands "
                "(records itself as snb-single-shot)",
    parameters=(FamilyParameter("k", 7, f"prime alphabet size <= {_MAX_K} (7)", maximum=_MAX_K),
                FamilyParameter("band_px", 2, "rows per bit band (2)")))
register_family(
    "none", None, default_planes=0, kind="off", label="passive",
    description="the projector off (passive stereo under the room's light)")
