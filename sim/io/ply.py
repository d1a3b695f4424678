"""PLY point clouds (binary little-endian, float32 x y z, optional uchar RGB), readable by trimesh,
MeshLab and Open3D."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sim.io.files import atomic_write_bytes


def write_ply(path: str | os.PathLike, points: np.ndarray,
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
