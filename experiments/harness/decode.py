"""Structured-light decoding of a capture or a dataset folder: the decoders of
:mod:`stereo.decoding` driven by the pattern set's own record (``params["decode"]`` of the sets
in :mod:`sim.patterns.decodable`), depth by camera-projector triangulation through the rig,
and disparity two ways: from that depth, and by matching the decoded columns of the two
cameras along rectified rows (``docs/decoding.md``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from sim.geometry import Rig
from sim.geometry.depth import depth_to_disparity
from sim.patterns.decodable import DECODABLE_FAMILIES
from stereo.decoding import (
    BinaryCode,
    PhaseCode,
    decode_binary,
    decode_phase,
    decode_sequence,
    depth_from_columns,
    gray_lookup,
    match_columns,
)

__all__ = ["DECODE_ENGINES", "DecodedPair", "camera_rays", "decode_layout", "decode_source",
           "is_decoder", "decoder_disparity"]

#: the decoders as engines of a point: how the left disparity is found from the decoded codes
DECODE_ENGINES = {
    "decode-projector": "decoded projector columns triangulated against the projector "
                        "(camera-projector depth, as a structured-light scanner)",
    "decode-stereo": "decoded projector columns of the two cameras matched along rectified "
                     "rows (two-camera structured light)",
}
#: the thresholds of OpenCV's GrayCodePattern as fractions of full scale: white 5 of 255 as
#: OpenCV's; black 10 of 255 where OpenCV's default is 40 (a brightly exposed real camera):
#: this sensor's shadows differ from their ambient by noise of about 1 DN, and 40 dropped a
#: third of the dim slanted wall's lit pixels (docs/decoding.md)
WHITE_THRESHOLD = 5 / 255
BLACK_THRESHOLD = 10 / 255
#: the white threshold of a phase-shift set's period code: every bit decided by its sign, as
#: the unwrapping tolerates a period code one half period off (docs/decoding.md)
PHASE_WHITE_THRESHOLD = 0.0


def is_decoder(engine: str) -> bool:
    """True for the names of :data:`DECODE_ENGINES`."""
    return engine in DECODE_ENGINES


@dataclass(frozen=True)
class DecodedPair:
    """Both views of a decoded capture, in each camera's own pixel grid.

    family: the pattern family decoded. column: float32 (2, H, W) projector columns of the
    left and right view (projector px, OpenCV convention), NaN where not decoded. row: float32
    (2, H, W) projector rows, or None (a set without row planes). confidence: float32 (2, H, W)
    the smallest bit margin (binary codes) or the fringe modulation (phase shifting), in frame
    units. depth: float32 (H, W) left camera-z depth (m) by camera-projector triangulation,
    NaN where none. disparity_projector: float32 (H, W) left disparity (px) of that depth on a
    rectified rig (None on an unrectified one). disparity_stereo: float32 (H, W) left disparity
    (px) of the two views' columns matched along rows (None on an unrectified rig). timing:
    seconds per stage.
    """

    family: str
    column: np.ndarray
    row: np.ndarray | None
    confidence: np.ndarray
    depth: np.ndarray
    disparity_projector: np.ndarray | None
    disparity_stereo: np.ndarray | None
    timing: dict = field(default_factory=dict)


def decode_layout(meta: dict, *, code: str | None = None) -> tuple[str, dict]:
    """(family, layout) of the pattern set recorded in a capture's ``meta`` (capture.json);
    ValueError (one line) for a capture without a decodable set, or when ``code`` names
    another family than the one rendered."""
    patterns = meta.get("patterns") if isinstance(meta, dict) else None
    family = patterns.get("family") if isinstance(patterns, dict) else None
    if family is None:
        raise ValueError("the dataset has no capture.json record of its patterns; decode needs a "
                         "dataset rendered by activestereo render with one of "
                         f"{', '.join(DECODABLE_FAMILIES)}")
    if code is not None and code != family:
        raise ValueError(f"--pattern {code} but the dataset was rendered with {family}; pass "
                         f"--pattern {family} or leave --pattern out")
    layout = (patterns.get("params") or {}).get("decode")
    if family not in DECODABLE_FAMILIES or not isinstance(layout, dict):
        raise ValueError(f"the dataset's pattern set {family} cannot be decoded into projector "
                         f"coordinates; render one of {', '.join(DECODABLE_FAMILIES)} (its "
                         "stripes are for stereo matching: activestereo match)")
    return family, layout


def _needed_frames(layout: dict) -> int:
    used = [layout["black"], layout["white"]]
    for part in ("columns", "rows"):
        if part in layout:
            used += layout[part]["planes"] + layout[part]["inverses"]
    if "phase" in layout:
        used += layout["phase"]["steps"]
    return max(used) + 1


def _binary(part: dict, layout: dict) -> BinaryCode:
    n_bits = len(part["planes"])
    if part["code"] == "snb":  # a bit word is a symbol 0 .. k-1
        words = np.arange(1 << n_bits)
        lookup = np.where(words < part["n_symbols"], words, -1)
    else:
        lookup = gray_lookup(part["n_stripes"], max(n_bits, 1))
    return BinaryCode(planes=tuple(part["planes"]), inverses=tuple(part["inverses"]),
                      white=layout["white"], black=layout["black"], xor_base=part["xor_base"],
                      lookup=lookup, stripe_px=part["stripe_px"])


def _sequence_columns(index: np.ndarray, part: dict, rig: Rig, camera) -> np.ndarray:
    """float32 (H, W) projector columns of a stripe-sequence code's places in the period
    (``index``, -1 = none): the one repetition of the period whose stripe lies within the
    columns that the camera ray's points between the rig's near and far working depths
    project to (one stripe of margin); NaN where none or several do."""
    h, w = index.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    near, far = rig.working_range
    u = [rig.projector.project(camera.backproject(xs, ys, np.full(xs.shape, z)))[..., 0]
         for z in (near, far)]
    s, period = part["stripe_px"], part["period_stripes"]
    lo = np.minimum(u[0], u[1]) - s
    hi = np.maximum(u[0], u[1]) + s
    j = index.astype(np.float64)
    with np.errstate(invalid="ignore"):
        m_lo = np.ceil(((lo + 0.5) / s - 0.5 - j) / period)
        m_hi = np.floor(((hi + 0.5) / s - 0.5 - j) / period)
        stripe = j + period * m_lo
        ok = (index >= 0) & (m_lo == m_hi) & (stripe >= 0) & (stripe < part["n_stripes"])
    return np.where(ok, (stripe + 0.5) * s - 0.5, np.nan).astype(np.float32)


def _decode_view(frames: np.ndarray, layout: dict, gamma: float, white_threshold: float,
                 black_threshold: float, rig: Rig, camera
                 ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """(column, row or None, confidence) of one view's float32 (T, H, W) frames, seen through
    ``camera`` of ``rig``."""
    if layout.get("columns", {}).get("code") == "snb":
        part = layout["columns"]
        found = decode_sequence(frames, _binary(part, layout), part["sequence"],
                                part["n_symbols"], white_threshold=white_threshold,
                                black_threshold=black_threshold)
        column = _sequence_columns(found.index, part, rig, camera)
        return column, None, np.where(found.valid, 1.0, 0.0).astype(np.float32)
    if "phase" in layout:
        periods = _binary(layout["columns"], layout) if "columns" in layout else None
        found = decode_phase(frames, PhaseCode(
            steps=tuple(layout["phase"]["steps"]), period_px=layout["phase"]["period_px"],
            white=layout["white"], black=layout["black"], periods=periods,
            gamma=gamma / layout["phase"].get("precompensated_gamma", 1.0)),
            black_threshold=black_threshold, white_threshold=white_threshold)
        column, confidence = found.column, found.modulation
    else:
        found = decode_binary(frames, _binary(layout["columns"], layout),
                              white_threshold=white_threshold, black_threshold=black_threshold)
        column, confidence = found.column, found.confidence
    row = None
    if "rows" in layout:
        row = decode_binary(frames, _binary(layout["rows"], layout),
                            white_threshold=white_threshold,
                            black_threshold=black_threshold).column
    return column, row, confidence


def camera_rays(cam) -> np.ndarray:
    """float64 (H, W, 3) camera-frame rays with z = 1 through each pixel centre of ``cam`` (a
    ``sim.geometry.Camera``; through its lens distortion, if any)."""
    ys, xs = np.mgrid[0:cam.height, 0:cam.width].astype(np.float64)
    xn, yn = cam.normalized(xs, ys)
    return np.stack([xn, yn, np.ones_like(xn)], -1)


def decoder_disparity(engine: str, decoded: DecodedPair) -> np.ndarray:
    """The left disparity a decoder engine reports: float32 (H, W) px, NaN where none."""
    found = (decoded.disparity_projector if engine == "decode-projector"
             else decoded.disparity_stereo)
    if found is None:
        raise ValueError(f"{engine}: the rig is not rectified, so its rows do not correspond "
                         "and a disparity means nothing; score the triangulated depth "
                         "(activestereo decode), or rectify the dataset first (activestereo "
                         "pipeline)")
    return found


def _full_scale(source) -> float:
    """The sensor's saturation level (DN) of a Capture or a loaded Dataset."""
    if hasattr(source, "sensor"):
        return float(source.sensor.max_dn)
    bits = ((source.meta or {}).get("sensor") or {}).get("bits", 8)
    return float((1 << int(bits)) - 1)


def decode_source(source, *, code: str | None = None, max_disp: int | None = None,
                  white_threshold: float | None = None,
                  black_threshold: float = BLACK_THRESHOLD) -> DecodedPair:
    """Decode a :class:`sim.capture.Capture` or a loaded :class:`sim.dataset.Dataset` rendered
    with a decodable pattern set (its first T frames, T the set's size). ``max_disp``: the
    two-camera search bound (default the rig's ndisp). Thresholds as fractions of the sensor's
    full scale: white default :data:`WHITE_THRESHOLD` (:data:`PHASE_WHITE_THRESHOLD` for a
    phase-shift set's period code), black :data:`BLACK_THRESHOLD`. On an unrectified rig
    ``disparity_projector`` and ``disparity_stereo`` are None."""
    meta = source.meta
    family, layout = decode_layout(meta, code=code)
    if white_threshold is None:
        white_threshold = PHASE_WHITE_THRESHOLD if "phase" in layout else WHITE_THRESHOLD
    rig = source.rig if hasattr(source, "rig") else Rig.from_dict(meta["rig"])
    if hasattr(source, "rig"):  # a Capture: sensor DN
        scale = np.float32(1 / _full_scale(source))
        left, right = (a.astype(np.float32) * scale for a in (source.left, source.right))
    else:  # a Dataset: DN / 255 (8-bit PNG) or DN / 65535 (16-bit)
        full = _full_scale(source)
        factor = np.float32(1.0 if full <= 255 else 65535 / full)
        left, right = (np.asarray(a, np.float32) * factor for a in (source.left, source.right))
    needed = _needed_frames(layout)
    if left.shape[0] < needed:
        raise ValueError(f"{family} needs {needed} frames but the dataset has {left.shape[0]}; "
                         f"render all of them (activestereo render --pattern {family} without "
                         "--frames)")
    gamma = rig.projector.gamma
    t0 = time.perf_counter()
    views = [_decode_view(np.ascontiguousarray(v[:needed]), layout, gamma, white_threshold,
                          black_threshold, rig, cam)
             for v, cam in ((left, rig.left), (right, rig.right))]
    t1 = time.perf_counter()
    column = np.stack([v[0] for v in views])
    proj = rig.projector
    with np.errstate(invalid="ignore"):  # a period index past the last: beyond the projector
        column[(column < -0.5) | (column >= proj.width - 0.5)] = np.nan
    row = None if views[0][1] is None else np.stack([v[1] for v in views])
    confidence = np.stack([v[2] for v in views])
    rotation, translation = rig.projector_pose()
    depth = depth_from_columns(column[0], camera_rays(rig.left), rotation, translation,
                               proj.focal, (proj.width - 1) / 2)
    t2 = time.perf_counter()
    disparity_projector = None
    if rig.is_rectified:
        calib = rig.calib()
        doffs = float(calib.get("doffs", 0.0))
        disparity_projector = depth_to_disparity(depth.astype(np.float64), rig.left.f,
                                                 rig.baseline, doffs).astype(np.float32)
        disparity_projector[~np.isfinite(disparity_projector)] = np.nan
    bound = int(max_disp or rig.ndisp)
    disparity_stereo = (match_columns(column[0], column[1], min(bound, left.shape[2] - 1))
                        if rig.is_rectified else None)
    t3 = time.perf_counter()
    return DecodedPair(family=family, column=column, row=row, confidence=confidence,
                       depth=depth, disparity_projector=disparity_projector,
                       disparity_stereo=disparity_stereo,
                       timing={"decode_s": t1 - t0, "triangulate_s": t2 - t1,
                               "match_s": t3 - t2})
