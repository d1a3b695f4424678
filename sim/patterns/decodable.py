"""Pattern sets made to be decoded into projector coordinates (structured light), registered
beside the stripe families of :mod:`sim.patterns.sets`.

Every set ends with an all-black and an all-white frame (per-pixel shadow masks and, for grey
patterns, the linearisation of the projector's response), and every binary plane is followed
by its inverse (a per-pixel threshold that does not depend on albedo), as OpenCV contrib's
``GrayCodePattern`` projects them:

``gray-complementary``
    The binary-reflected Gray code of each stripe of ``stripe_px`` columns, ``ceil(log2 N)``
    planes for N = ceil(W / stripe_px) stripes, each plane then its inverse; ``rows=1`` adds
    the row planes (stripes of ``stripe_px`` rows) the same way. With ``stripe_px=1`` and
    ``rows=1`` the frames before black and white are exactly OpenCV's ``generate()``.
``xor-02``, ``xor-04``
    Gupta et al., "Structured light 3D scanning in the presence of global illumination"
    (CVPR 2011): the Gray planes XOR-ed with a high-frequency base plane (the last Gray plane,
    stripes 2 wide, for XOR-02; the second to last, 4 wide, for XOR-04; the planes finer than
    the base are projected as they are), so that every projected plane is of high frequency;
    decoding XORs the base bit back. The narrowest stripes: 1 code stripe (XOR-02), 2 (XOR-04),
    2 (Gray). (Not the ``xor``
    family, which is Zhang et al.'s colour-transition code of Fig. 10d.)
``snb-complementary``
    The project's SNB(2, k) stripes (``snb``'s planes, symbol s -> code s) made decodable:
    each plane then its inverse, black and white last. A pixel reads its stripe's symbol; the
    symbol of the neighbouring stripe names its place in the k(k-1)-stripe period (every
    ordered pair of distinct symbols occurs once in a period); the repetition of the period is
    the geometry's (the working range).
``phase-shift``
    ``steps`` sinusoids of light ``s_n(u) = 0.5 + 0.5 cos(2 pi (u + 0.5) / P - 2 pi n / N)`` of
    period P = ``period_px`` projector columns u (phase 0 at the left edge of each period),
    then the complementary Gray code of the half-period index ``floor(2 (u + 0.5) / P)`` (one
    plane more than the periods need: its last plane changes only in the middle of a period,
    so that unwrapping near a period's edge reads a bit that does not change there, Zhang et
    al.'s complementary Gray code; none when P >= W: one period). ``precompensate=1`` (the
    default) sends ``s_n ** (1 / 2.2)``, so that a projector of the default gamma
    (``Projector.response``) casts sinusoids of light; decoders undo any other gamma with the
    black and white frames.

``PatternSet.params["decode"]`` records the frame layout a decoder needs (frame indices of
the planes and inverses, the black and white frames, the code and its stripes, the phase
steps and period): JSON-ready, so ``capture.json`` carries it to ``activestereo decode``.
"""

from __future__ import annotations

import numpy as np

from sim.geometry.cameras import DEFAULT_GAMMA
from sim.patterns.codes import MAX_SEQUENCE_LENGTH, snb, symbols_to_bitplanes
from sim.patterns.families import FamilyParameter, register_family
from sim.patterns.sets import _MAX_K, PatternSet, _check_image_size, _freeze

__all__ = ["DECODABLE_FAMILIES", "XOR_BASE_STRIPE"]


#: the XOR codes by name: the stripe width (in code stripes) of their base plane
XOR_BASE_STRIPE = {"xor-02": 2, "xor-04": 4}
#: the families of this module, by name
DECODABLE_FAMILIES = ("gray-complementary", *XOR_BASE_STRIPE, "snb-complementary",
                      "phase-shift")


def _gray_planes(n_stripes: int) -> np.ndarray:
    """uint8 (B, n_stripes): the binary-reflected Gray code of each stripe, MSB in plane 0,
    B = ceil(log2 n_stripes) (0 planes for one stripe)."""
    n_bits = (n_stripes - 1).bit_length()
    i = np.arange(n_stripes, dtype=np.int64)
    g = i ^ (i >> 1)
    return ((g[None, :] >> np.arange(n_bits - 1, -1, -1)[:, None]) & 1).astype(np.uint8)


def _stripes(length: int, stripe_px: int, what: str) -> int:
    n = -(-length // stripe_px)
    if n < 2:
        raise ValueError(f"a code over {what} {length} px in stripes of {stripe_px} px has one "
                         f"stripe: nothing to decode; pass a stripe_px below {length}")
    if n > MAX_SEQUENCE_LENGTH:
        raise ValueError(f"{n} stripes of {stripe_px} px over {what} {length} px is more than "
                         f"{MAX_SEQUENCE_LENGTH}; pass a wider stripe_px")
    return n


class _Frames:
    """The frames of a set as they are appended, with their decode layout."""

    def __init__(self, height: int, width: int):
        self.h, self.w = height, width
        self.rows: list[np.ndarray] = []  # each (H, W) float32

    def add(self, image: np.ndarray) -> int:
        self.rows.append(np.broadcast_to(np.asarray(image, np.float32), (self.h, self.w)))
        return len(self.rows) - 1

    def binary_code(self, bits: np.ndarray, stripe_px: int, axis: str, code: str,
                    xor_base: int | None) -> dict:
        """Add each plane of ``bits`` (B, n_stripes) and its inverse; returns the layout."""
        n_stripes = bits.shape[1]
        length = self.w if axis == "column" else self.h
        of_pixel = np.arange(length) // stripe_px
        planes, inverses = [], []
        for plane in bits:
            values = plane[of_pixel].astype(np.float32)
            shaped = values[None, :] if axis == "column" else values[:, None]
            planes.append(self.add(shaped))
            inverses.append(self.add(1.0 - shaped))
        return {"code": code, "axis": axis, "planes": planes, "inverses": inverses,
                "n_stripes": int(n_stripes), "stripe_px": int(stripe_px), "xor_base": xor_base}

    def finish(self, family: str, stripe_px: int, decode: dict, parameters: dict,
               extra: dict) -> PatternSet:
        decode["black"] = self.add(np.zeros((1, 1)))
        decode["white"] = self.add(np.ones((1, 1)))
        _check_image_size(len(self.rows), self.h, self.w)
        images = np.stack(self.rows).astype(np.float32)
        firsts = np.arange(0, self.w, stripe_px)
        codewords = np.ascontiguousarray((images[:, 0, firsts] > 0.5).T.astype(np.uint8))
        params = {"family": family, "width": self.w, "height": self.h, "stripe_px": stripe_px,
                  "n_planes": len(self.rows), "decode": decode, **extra,
                  "codewords": "row 0 of each frame at each stripe's first column, > 0.5"}
        return PatternSet(family=family, images=_freeze(images), stripe_px=stripe_px,
                          codewords=_freeze(codewords), sequence=None, params=params,
                          parameters=parameters)


def _build_gray_complementary(*, width: int, height: int, stripe_px: int, rows: int
                              ) -> PatternSet:
    frames = _Frames(height, width)
    decode = {"columns": frames.binary_code(_gray_planes(_stripes(width, stripe_px, "a width of")),
                                            stripe_px, "column", "gray", None)}
    if rows:
        decode["rows"] = frames.binary_code(_gray_planes(_stripes(height, stripe_px,
                                                                  "a height of")),
                                            stripe_px, "row", "gray", None)
    parameters = {"width": width, "height": height, "stripe_px": stripe_px, "rows": rows}
    return frames.finish("gray-complementary", stripe_px, decode, parameters,
                         {"code_map": "stripe i -> Gray i ^ (i >> 1), MSB plane first, each "
                                      "plane then its inverse; black, white last"})


def _xor_builder(name: str):
    base_stripe = XOR_BASE_STRIPE[name]

    def build(*, width: int, height: int, stripe_px: int) -> PatternSet:
        gray = _gray_planes(_stripes(width, stripe_px, "a width of"))
        # the Gray plane whose stripes are base_stripe wide is plane B - log2(base_stripe)
        base = gray.shape[0] - base_stripe.bit_length() + 1
        if base < 1:
            raise ValueError(f"{name} needs a Gray code of at least {base_stripe.bit_length()}"
                             f" planes; {width} projector px in stripes of {stripe_px} px give "
                             f"{gray.shape[0]}: pass a smaller stripe_px")
        bits = gray.copy()
        coarser = np.arange(gray.shape[0]) < base  # the finer plane of XOR-04 stays as it is
        bits[coarser] ^= gray[base]
        frames = _Frames(height, width)
        decode = {"columns": frames.binary_code(bits, stripe_px, "column", name, int(base))}
        parameters = {"width": width, "height": height, "stripe_px": stripe_px}
        return frames.finish(name, stripe_px, decode, parameters, {
            "code_map": f"the Gray planes coarser than the plane of {base_stripe}-stripe-wide "
                        f"stripes (plane {base}) XOR it, that plane and finer ones as they are, "
                        "each then its inverse; black, white last"})

    return build


def _build_snb_complementary(*, width: int, height: int, stripe_px: int, k: int
                             ) -> PatternSet:
    sequence = snb(k)
    n_bits = max(1, (k - 1).bit_length())
    period = symbols_to_bitplanes(sequence, n_bits=n_bits)  # (n_bits, k(k-1))
    n_img = -(-width // stripe_px)
    bits = period[:, np.arange(n_img) % sequence.size]
    frames = _Frames(height, width)
    columns = frames.binary_code(bits, stripe_px, "column", "snb", None)
    columns.update(sequence=[int(s) for s in sequence], n_symbols=int(k),
                   period_stripes=int(sequence.size))
    parameters = {"width": width, "height": height, "stripe_px": stripe_px, "k": k}
    return frames.finish("snb-complementary", stripe_px, {"columns": columns}, parameters, {
        "k": int(k), "code_map": "SNB(2, k): symbol s -> code s (MSB plane first), each plane "
                                 "then its inverse; black, white last"})


def _build_phase_shift(*, width: int, height: int, stripe_px: int, steps: int,
                       period_px: int, precompensate: int) -> PatternSet:
    if period_px % 2:
        raise ValueError(f"phase-shift needs an even period_px (its Gray code counts half "
                         f"periods), got {period_px}; pass {period_px + 1}")
    frames = _Frames(height, width)
    u = np.arange(width, dtype=np.float64)
    sent_gamma = DEFAULT_GAMMA if precompensate else 1.0
    step_frames = [frames.add((0.5 + 0.5 * np.cos(2 * np.pi * (u + 0.5) / period_px
                                                  - 2 * np.pi * n / steps))[None, :]
                              ** (1 / sent_gamma)) for n in range(steps)]
    decode = {"phase": {"steps": step_frames, "period_px": int(period_px),
                        "precompensated_gamma": sent_gamma}}
    n_periods = -(-width // period_px)
    if n_periods > 1:
        half = period_px // 2
        decode["columns"] = frames.binary_code(_gray_planes(_stripes(width, half, "a width of")),
                                               half, "column", "gray", None)
    parameters = {"width": width, "height": height, "stripe_px": stripe_px, "steps": steps,
                  "period_px": period_px, "precompensate": precompensate}
    return frames.finish("phase-shift", period_px, decode, parameters, {
        "code_map": f"{steps} sinusoids 0.5 + 0.5 cos(2 pi (u + 0.5) / {period_px} - 2 pi n / "
                    f"{steps}) ** (1 / {sent_gamma:g}), then the complementary Gray code of the "
                    f"{2 * n_periods} half periods; black, white last",
        "n_periods": int(n_periods)})


_STRIPE_NOTE = "stripe_px projector px per code stripe"
register_family(
    "gray-complementary", _build_gray_complementary, kind="image", label="GRAY+INV",
    default_planes=2 * 8 + 2,
    description="complementary Gray code for decoding: each plane then its inverse, black and "
                f"white last ({_STRIPE_NOTE}; OpenCV's generate() at stripe_px 1, rows 1)",
    parameters=(FamilyParameter("rows", 0, "1 adds the row planes (projector rows, projector "
                                "calibration); 0 columns only (0)", minimum=0, maximum=1),))
for _name, _stripe in XOR_BASE_STRIPE.items():
    register_family(
        _name, _xor_builder(_name), kind="image", label=_name.upper(), default_planes=2 * 8 + 2,
        description=f"Gupta et al.'s {_name.upper()} code: the coarser Gray planes XOR the plane "
                    f"of {_stripe}-stripe-wide stripes, with inverses, black, white "
                    f"({_STRIPE_NOTE})")
register_family(
    "snb-complementary", _build_snb_complementary, kind="image", label="SNB+INV",
    default_planes=2 * 3 + 2,
    description="the SNB(2, k) stripes made decodable: each plane then its inverse, black and "
                f"white; a stripe's neighbour names its place in the period ({_STRIPE_NOTE})",
    parameters=(FamilyParameter("k", 7, f"prime alphabet size <= {_MAX_K} (7)", maximum=_MAX_K),))
register_family(
    "phase-shift", _build_phase_shift, kind="image", label="PS", default_planes=4 + 2 * 6 + 2,
    description="N-step phase shifting, period period_px, Gray-coded period index with inverses, "
                "black, white (stripe_px does not apply)",
    parameters=(FamilyParameter("steps", 4, "phase steps N >= 3 (4)", minimum=3, maximum=64),
                FamilyParameter("period_px", 32, "fringe period in projector px, even (32)",
                                minimum=4, maximum=1 << 16),
                FamilyParameter("precompensate", 1, "1 sends the sinusoids through the inverse "
                                "of the default projector gamma 2.2; 0 sends them as they are "
                                "(1)", minimum=0, maximum=1)))

