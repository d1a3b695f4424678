"""File formats others read: PFM, Middlebury ``calib.txt``, exact PNGs, PLY point clouds, and
atomic writes. Which file of a dataset folder holds what: :mod:`sim.dataset` (``docs/dataset.md``).

Every writer here writes to a temporary file in the target folder and renames it into place,
so a reader never sees a half-written file and an interrupted run leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import socket
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from scenes.limits import check_memory

__all__ = [
    "HOST",
    "process_running",
    "atomic_write_bytes",
    "atomic_write_text",
    "json_text",
    "write_json",
    "write_pfm",
    "read_pfm",
    "write_png",
    "read_png",
    "write_calib_txt",
    "read_calib_txt",
    "write_ply_points",
]


_UMASK = os.umask(0)
os.umask(_UMASK)


#: this host's name as it goes into the names of temporaries (letters, digits and '-' only)
HOST = re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname()) or "host"


def process_running(pid: int) -> bool:
    """Whether process ``pid`` of this host exists and is not a zombie (the writer of a
    temporary named after it may still finish it)."""
    if pid <= 0:
        return False
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # another user's process, or a pid beyond this system's range
    with contextlib.suppress(OSError, IndexError):
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat.rsplit(")", 1)[1].split()[0] != "Z"
    return True


def atomic_write_bytes(path: str | os.PathLike, data: bytes, *,
                       tmp_name: str | None = None) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, fsync, then
    rename). ``tmp_name``: the temporary's file name (created exclusively; e.g. one naming this
    host and process, so that a sweeper can tell a killed writer's), else a random one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if tmp_name is None:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual permissions
    else:
        tmp = path.parent / tmp_name
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # umask applies
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:  # gone already, or the disk refuses: the first error is the one
            pass
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot write {type(obj).__name__} to JSON")


def _finite_or_none(obj):
    """``obj`` with every NaN / +-inf float (numpy values and arrays included) replaced by
    None; other values as they are."""
    if isinstance(obj, np.ndarray):
        obj = obj.tolist()
    elif isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_none(v) for v in obj]
    return obj


def json_text(obj, *, indent: int = 2, strict: bool = True) -> str:
    """``obj`` as JSON text (sorted keys, numpy values converted), without a final newline.

    Strict JSON (RFC 8259, what every parser reads): a NaN or infinite float becomes ``null``.
    ``strict=False`` writes Python's ``NaN`` / ``Infinity`` tokens instead, which Python's json
    module reads back as floats (for files only this package reads).
    """
    def dump(value, allow_nan):
        return json.dumps(value, indent=indent, sort_keys=True, default=_json_default,
                          allow_nan=allow_nan)

    try:
        return dump(obj, allow_nan=not strict)
    except ValueError as exc:  # a non-finite float: the same text with null in its place
        if not strict or "Circular" in str(exc):
            raise
        return dump(_finite_or_none(obj), allow_nan=False)


def write_json(path: str | os.PathLike, obj, *, indent: int = 2, strict: bool = True) -> Path:
    """Write :func:`json_text` of ``obj`` atomically: strict JSON, NaN and +-inf as ``null``
    (``strict=False``: Python's ``NaN`` / ``Infinity`` tokens)."""
    return atomic_write_text(path, json_text(obj, indent=indent, strict=strict) + "\n")


# ---------------------------------------------------------------------------------------------
# PFM
# ---------------------------------------------------------------------------------------------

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


def _pfm_header(head: bytes, path: Path) -> tuple[int, int, int, float, int]:
    """(width, height, channels, scale, data offset) of a PFM's first bytes ``head``."""
    magic = head.lstrip()[:3]
    if magic[:2] not in (b"Pf", b"PF") or (len(magic) == 3 and not magic[2:].isspace()):
        raise ValueError(f"{path}: not a PFM file (it starts {head[:16]!r}); {_PFM_LOOKS_LIKE}")
    tokens, pos = [], 0
    # four whitespace-separated tokens: magic, width, height, scale
    while len(tokens) < 4:
        m = _PFM_TOKEN.match(head, pos)
        if m is None or m.end() == len(head):  # a token cut off at the end is not whole
            if len(head) < _PFM_HEADER_BYTES:
                raise ValueError(f"{path}: truncated PFM header ({len(head)} bytes); "
                                 f"{_PFM_LOOKS_LIKE}")
            raise ValueError(f"{path}: not a PFM file (no header in its first "
                             f"{_PFM_HEADER_BYTES} bytes, which start {head[:16]!r}); "
                             f"{_PFM_LOOKS_LIKE}")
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


# ---------------------------------------------------------------------------------------------
# PNG (exact values: no colour management, no gamma)
# ---------------------------------------------------------------------------------------------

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
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such image")
    arr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if arr is None:
        raise ValueError(f"{path}: not a readable image")
    if arr.ndim == 3:
        arr = arr[:, :, 2::-1] if arr.shape[2] >= 3 else arr
    return arr


# ---------------------------------------------------------------------------------------------
# Middlebury calib.txt
# ---------------------------------------------------------------------------------------------

_INT_KEYS = ("width", "height", "ndisp", "isint")


def _fmt_matrix(k: np.ndarray) -> str:
    return "[" + "; ".join(" ".join(f"{v:.10g}" for v in row) for row in k) + "]"


def write_calib_txt(path: str | os.PathLike, calib: Mapping) -> Path:
    """Write a Middlebury ``calib.txt``.

    ``calib`` holds ``cam0`` and ``cam1`` (3x3 K), ``doffs`` (px), ``baseline`` (mm), ``width``,
    ``height``, ``ndisp`` and optionally ``isint``, ``vmin``, ``vmax``, ``dyavg``, ``dymax``.
    """
    lines = [
        f"cam0={_fmt_matrix(np.asarray(calib['cam0'], dtype=float))}",
        f"cam1={_fmt_matrix(np.asarray(calib['cam1'], dtype=float))}",
    ]
    for key in ("doffs", "baseline", "width", "height", "ndisp", "isint", "vmin", "vmax",
                "dyavg", "dymax"):
        if key in calib:
            v = calib[key]
            text = str(int(v)) if key in _INT_KEYS else f"{float(v):.10g}"
            lines.append(f"{key}={text}")
    return atomic_write_text(path, "\n".join(lines) + "\n")


def read_calib_txt(path: str | os.PathLike) -> dict:
    """Read a Middlebury ``calib.txt``; matrices come back as 3x3 float arrays."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no calib.txt")
    out: dict = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line:
            continue
        if "=" not in line:
            raise ValueError(f"{path}:{n}: expected key=value, got {line!r}")
        key, value = (s.strip() for s in line.split("=", 1))
        if value.startswith("["):
            rows = value.strip("[]").split(";")
            try:
                out[key] = np.array([[float(v) for v in r.split()] for r in rows])
            except ValueError:
                raise ValueError(f"{path}:{n}: malformed matrix for {key}") from None
        else:
            try:
                num = float(value)
            except ValueError:
                raise ValueError(f"{path}:{n}: {key} must be a number, got {value!r}") from None
            out[key] = int(num) if num.is_integer() and key in _INT_KEYS else num
    for key in ("cam0", "cam1", "baseline"):
        if key not in out:
            raise ValueError(f"{path}: missing {key}=")
    out.setdefault("doffs", 0.0)
    return out


# ---------------------------------------------------------------------------------------------
# PLY point clouds
# ---------------------------------------------------------------------------------------------

def write_ply_points(path: str | os.PathLike, points: np.ndarray,
                     colours: np.ndarray | None = None, *, comment: str | None = None) -> Path:
    """Write points as a binary little-endian PLY (readable by trimesh, MeshLab, Open3D).

    points: (N, 3), stored as float32 x, y, z. colours: uint8 (N, 3) RGB, stored as uchar red,
    green, blue, or None. comment: one header line. Returns the path.
    """
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must be (N, 3), got shape {pts.shape}")
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if colours is not None:
        colours = np.asarray(colours)
        if colours.dtype != np.uint8 or colours.shape != pts.shape:
            raise ValueError(f"colours must be uint8 (N, 3) like the points, got "
                             f"{colours.dtype} {colours.shape}")
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    vertices = np.empty(len(pts), dtype=fields)
    for i, axis in enumerate("xyz"):
        vertices[axis] = pts[:, i]
    if colours is not None:
        for i, channel in enumerate(("red", "green", "blue")):
            vertices[channel] = colours[:, i]
    types = {"<f4": "float", "u1": "uchar"}
    lines = ["ply", "format binary_little_endian 1.0"]
    if comment:
        if "\n" in comment:
            raise ValueError("the PLY comment must be one line")
        lines.append(f"comment {comment}")
    lines.append(f"element vertex {len(pts)}")
    lines += [f"property {types[t]} {name}" for name, t in fields]
    header = ("\n".join(lines + ["end_header"]) + "\n").encode("ascii")
    return atomic_write_bytes(path, header + vertices.tobytes())
