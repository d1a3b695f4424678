"""Image files others read: PFM (float32 disparity and depth, NaN as INF) and exact PNGs (8- and
16-bit)."""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np

from scenes.limits import check_memory
from sim.io.files import atomic_write_bytes


def write_pfm(path: str | os.PathLike, image: np.ndarray) -> Path:
    """Write a float32 image as PFM (little-endian, rows bottom-to-top).

    ``image`` is (H, W) for ``Pf`` or (H, W, 3) for ``PF``. NaN is written as +inf, the
    Middlebury convention for "unknown".
    """
    arr = np.asarray(image, dtype=np.float32)
    if arr.ndim == 2:
        header = b"Pf"
    elif arr.ndim == 3 and arr.shape[2] == 3:
        header = b"PF"
    else:
        raise ValueError(f"PFM needs an (H, W) or (H, W, 3) array, got shape {arr.shape}")
    arr = np.where(np.isnan(arr), np.float32(np.inf), arr)
    h, w = arr.shape[:2]
    body = np.ascontiguousarray(arr[::-1]).astype("<f4").tobytes()
    data = header + b"\n" + f"{w} {h}\n".encode() + b"-1.0\n" + body
    return atomic_write_bytes(path, data)


_PFM_HEADER_BYTES = 256  # a PFM header is "Pf\n640 480\n-1.0\n": a few dozen bytes


_PFM_TOKEN = re.compile(rb"\s*(\S+)")


_PFM_LOOKS_LIKE = ("a PFM starts 'Pf' (grey) or 'PF' (colour), then width and height, then the "
                   "scale (negative = little-endian), e.g. 'Pf\\n640 480\\n-1.0\\n'")


_SIGNATURES = ((b"\x89PNG", "a PNG image"), (b"\xff\xd8\xff", "a JPEG image"),
               (b"II*\x00", "a TIFF image"), (b"MM\x00*", "a TIFF image"),
               (b"\x93NUMPY", "a NumPy .npy array"), (b"PK\x03\x04", "a zip archive"),
               (b"%YAML", "a YAML file"), (b"\x1f\x8b", "a gzip file"), (b"BM", "a BMP image"),
               (b"P5", "a PGM image"), (b"P6", "a PPM image"))


def check_regular_file(path: Path, what: str) -> None:
    """FileNotFoundError for nothing at ``path``; ValueError for a folder, or a pipe, socket or
    device (reading one may never end)."""
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such {what} file")
    if not path.is_file():
        kind = "a folder" if path.is_dir() else "not a regular file (a pipe, socket or device)"
        raise ValueError(f"{path} is {kind}; pass a {what} file")


def file_kind(head: bytes) -> str:
    """What a file that starts with ``head`` looks like ("a PNG image", "a text file",
    "binary data", ...): for messages, which name a file's kind, never its bytes."""
    if not head:
        return "an empty file"
    for magic, kind in _SIGNATURES:
        if head.startswith(magic):
            return kind
    stripped = head.lstrip()
    if stripped[:1] in (b"{", b"["):
        return "JSON or other text"
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as exc:
        if exc.start < len(head) - 4:  # not a character cut off at the end
            return "binary data"
    return "a text file"


def _pfm_header(head: bytes, path: Path) -> tuple[int, int, int, float, int]:
    """(width, height, channels, scale, data offset) of a PFM's first bytes ``head``."""
    magic = head.lstrip()[:3]
    if magic[:2] not in (b"Pf", b"PF") or (len(magic) == 3 and not magic[2:].isspace()):
        raise ValueError(f"{path}: not a PFM file (it looks like {file_kind(head)}); "
                         f"{_PFM_LOOKS_LIKE}")
    tokens, pos = [], 0
    # four whitespace-separated tokens: magic, width, height, scale
    while len(tokens) < 4:
        m = _PFM_TOKEN.match(head, pos)
        if m is None or m.end() == len(head):  # a token cut off at the end is not whole
            if len(head) < _PFM_HEADER_BYTES:
                raise ValueError(f"{path}: truncated PFM header ({len(head)} bytes); "
                                 f"{_PFM_LOOKS_LIKE}")
            raise ValueError(f"{path}: not a PFM file (no header in its first "
                             f"{_PFM_HEADER_BYTES} bytes); {_PFM_LOOKS_LIKE}")
        tokens.append(m.group(1))
        pos = m.end()
    magic, width, height, scale = tokens
    try:
        width, height, scale = int(width), int(height), float(scale)
    except ValueError:
        raise ValueError(f"{path}: malformed PFM header {head[:pos][:48]!r}: width and height "
                         f"must be integers and the scale a number; {_PFM_LOOKS_LIKE}") from None
    if width < 1 or height < 1:
        raise ValueError(f"{path}: malformed PFM header: width and height must be >= 1, got "
                         f"{width} x {height}")
    if not (math.isfinite(scale) and scale != 0):
        raise ValueError(f"{path}: malformed PFM header: the scale must be a non-zero finite "
                         f"number (its sign is the byte order: negative = little-endian), got "
                         f"{scale!r}")
    return width, height, 3 if magic == b"PF" else 1, scale, pos + 1  # one whitespace byte


def read_pfm(path: str | os.PathLike) -> np.ndarray:
    """Read a PFM file; returns float32 (H, W) or (H, W, 3), top row first.

    ValueError (one line) for a file that is not a PFM, a malformed header (size < 1, scale 0
    or not finite), or data that does not match the header's size (checked against the file
    size before anything is allocated).
    """
    path = Path(path)
    check_regular_file(path, "PFM")
    with open(path, "rb") as fh:
        head = fh.read(_PFM_HEADER_BYTES)
        width, height, channels, scale, offset = _pfm_header(head, path)
        count = width * height * channels
        found = os.fstat(fh.fileno()).st_size - offset
        shape_text = f"{width} x {height}" + (" x 3" if channels == 3 else "")
        if not 4 * count <= found < 4 * count + 4:
            other = 1 if channels == 3 else 3
            hint = (f"; the data fits {'one channel' if other == 1 else 'three channels'}: "
                    f"should the magic be {'Pf' if other == 1 else 'PF'}?"
                    if found == 4 * width * height * other else "")
            what = "truncated" if found < 4 * count else "longer than its header says"
            raise ValueError(f"{path}: PFM data {what}: the header says {shape_text} float32 "
                             f"({4 * count} bytes), the file has {max(found, 0)} after the "
                             f"header{hint}")
        check_memory(8 * count, f"{path}: a PFM of {shape_text} float32",
                     "pass a smaller image")
        fh.seek(offset)
        data = np.fromfile(fh, dtype="<f4" if scale < 0 else ">f4", count=count)
    if data.size != count:
        raise ValueError(f"{path}: PFM data truncated while reading (expected {count} floats)")
    shape = (height, width, 3) if channels == 3 else (height, width)
    return np.ascontiguousarray(data.reshape(shape)[::-1], dtype=np.float32)


def write_png(path: str | os.PathLike, image: np.ndarray) -> Path:
    """Write a uint8 or uint16 image (H, W) or (H, W, 3 RGB) as PNG, values unchanged."""
    import cv2

    arr = np.asarray(image)
    if arr.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"write_png needs uint8 or uint16 data, got {arr.dtype}")
    if arr.ndim == 3 and arr.shape[2] == 3:
        arr = arr[:, :, ::-1]  # RGB -> OpenCV's BGR
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(arr))
    if not ok:
        raise ValueError(f"could not encode PNG for {path}")
    return atomic_write_bytes(path, buf.tobytes())


def read_png(path: str | os.PathLike) -> np.ndarray:
    """Read a PNG unchanged (uint8/uint16; colour images come back RGB)."""
    import cv2

    path = Path(path)
    check_regular_file(path, "PNG image")
    arr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if arr is None:
        raise ValueError(f"{path}: not a readable image")
    if arr.ndim == 3:
        arr = arr[:, :, 2::-1] if arr.shape[2] >= 3 else arr
    return arr
