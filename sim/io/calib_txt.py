"""Middlebury's ``calib.txt``: cam0/cam1 K (px), doffs (px), baseline (mm), width, height, ndisp,
vmin, vmax."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from sim.io.files import atomic_write_text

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
