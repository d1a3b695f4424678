"""Triangle-mesh primitives built with trimesh, and mesh-file loading (PLY / OBJ / STL).

Every function returns a :class:`Mesh` in the object's local frame (metres): ``vertices``
(V, 3) float64, ``faces`` (F, 3) int64 wound counter-clockwise seen from outside (outward
normals), ``uv`` (V, 2) float64 or None. Closed primitives (box, sphere, cylinder) are
watertight with positive signed volume.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np


def _import_trimesh():
    """trimesh, imported with Ctrl-C held back until it is in: trimesh imports its optional
    dependencies (scipy, networkx, ...) under ``except BaseException`` and keeps the
    exception for when they are used, so a Ctrl-C during that second of imports was ignored
    (or turned into a failed scipy extension) and the command ran to its end. In the main
    thread SIGINT is recorded meanwhile and raised as KeyboardInterrupt after the import;
    elsewhere (a worker thread: no signal arrives there) it is a plain import. (A few
    trimesh methods catch BaseException at run time too; a Ctrl-C in one of them is still
    lost, a window of microseconds.)"""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        import trimesh

        return trimesh
    held = []
    old = signal.signal(signal.SIGINT, lambda *_: held.append(True))
    try:
        import trimesh
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler if old is None else old)
    if held:
        raise KeyboardInterrupt
    return trimesh


trimesh = _import_trimesh()

MESH_SUFFIXES = (".ply", ".obj", ".stl")


@dataclass(frozen=True, eq=False)
class Mesh:
    """Local-frame triangle mesh: vertices (V, 3) float64 m, faces (F, 3) int64, uv or None."""

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None = None


def _positive(value, what: str) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{what} must be a positive finite number (metres), got {value!r}")
    return v


def _from_trimesh(m: trimesh.Trimesh, uv: np.ndarray | None = None) -> Mesh:
    return Mesh(
        np.ascontiguousarray(m.vertices, dtype=np.float64),
        np.ascontiguousarray(m.faces, dtype=np.int64),
        uv,
    )


def plane(width: float, height: float) -> Mesh:
    """Rectangle ``width`` (local x) by ``height`` (local y) centred at the origin in z = 0.

    Its normal is -z: it faces a camera at the origin frame looking along +z when placed at
    z > 0 with no rotation. Two triangles; uv runs u = 0..1 along +x and v = 0..1 along +y
    (texture row 0 at local -y, i.e. the top of the image for an upright camera).
    """
    w = _positive(width, "plane width") / 2
    h = _positive(height, "plane height") / 2
    vertices = np.array([[-w, -h, 0.0], [w, -h, 0.0], [w, h, 0.0], [-w, h, 0.0]])
    # the shared diagonal runs v0-v2; both triangles wound so that the normal is -z
    faces = np.array([[0, 2, 1], [0, 3, 2]], dtype=np.int64)
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    return Mesh(vertices, faces, uv)


def box(size) -> Mesh:
    """Axis-aligned box with edge lengths ``size`` = (sx, sy, sz) metres, centred at the origin."""
    s = np.asarray(size, dtype=np.float64).reshape(-1)
    if s.shape != (3,):
        raise ValueError(f"box size must be 3 numbers (sx, sy, sz) in metres, got {size!r}")
    for k, v in zip("xyz", s, strict=True):
        _positive(v, f"box size {k}")
    return _from_trimesh(trimesh.creation.box(extents=s))


def sphere(radius: float, subdivisions: int = 3) -> Mesh:
    """Icosphere of ``radius`` metres centred at the origin (vertices exactly on the sphere).

    ``subdivisions`` 0..6: 20 * 4**subdivisions faces (3 -> 1280 faces, area about 0.5 % low).
    """
    r = _positive(radius, "sphere radius")
    if isinstance(subdivisions, bool) or int(subdivisions) != subdivisions:
        raise ValueError(f"sphere subdivisions must be an integer 0..6, got {subdivisions!r}")
    if not 0 <= int(subdivisions) <= 6:
        raise ValueError(f"sphere subdivisions must be an integer 0..6, got {subdivisions!r}")
    return _from_trimesh(trimesh.creation.icosphere(subdivisions=int(subdivisions), radius=r))


def cylinder(radius: float, height: float, segments: int = 32) -> Mesh:
    """Closed cylinder (capped), axis along local z, centred at the origin.

    The side is a regular ``segments``-gon prism inscribed in the circle of ``radius``;
    ``height`` is the length along z, metres.
    """
    r = _positive(radius, "cylinder radius")
    h = _positive(height, "cylinder height")
    if isinstance(segments, bool) or int(segments) != segments or int(segments) < 3:
        raise ValueError(f"cylinder segments must be an integer >= 3, got {segments!r}")
    return _from_trimesh(trimesh.creation.cylinder(radius=r, height=h, sections=int(segments)))


def check_mesh(vertices: np.ndarray, faces: np.ndarray) -> None:
    """Raise ValueError unless the mesh has faces, finite vertices, valid indices and area > 0."""
    v = np.asarray(vertices)
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise ValueError(f"mesh has no triangle faces (faces shape {f.shape})")
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise ValueError(f"mesh vertices must be a non-empty (V, 3) array, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"mesh has {int(np.sum(~np.isfinite(v).all(axis=1)))} non-finite "
                         "(NaN/inf) vertices")
    if f.min() < 0 or f.max() >= len(v):
        raise ValueError(f"mesh face indices must lie in 0..{len(v) - 1}")
    if mesh_area(v, f) <= 0:
        raise ValueError("mesh is degenerate: total triangle area is zero")


def mesh_area(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Total triangle area, square metres."""
    t = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    return float(0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum())


def load_mesh(path: str | os.PathLike, *, scale=1.0) -> Mesh:
    """Load a PLY / OBJ / STL triangle mesh through trimesh, times ``scale`` (number or 3).

    Zero-area faces and unreferenced vertices are dropped; a watertight mesh with inward
    winding is flipped so its normals point outward (an open mesh keeps the file's winding).
    Raises FileNotFoundError for a missing file and ValueError for an unsupported suffix or a
    degenerate mesh (no faces, NaN/inf vertices, zero area). uv is None.
    """
    path = os.fspath(path)
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in MESH_SUFFIXES:
        raise ValueError(f"mesh file must end in .ply, .obj or .stl, got {path!r}")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"mesh file not found: {path}")
    s = np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,))
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise ValueError(f"mesh scale must be positive (one number or 3), got {scale!r}")
    try:
        m = trimesh.load(path, file_type=suffix[1:], force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for corrupt files
        raise ValueError(f"cannot read mesh file {path}: {' '.join(str(exc).split())}") from exc
    if not isinstance(m, trimesh.Trimesh):
        raise ValueError(f"mesh file {path} holds no triangle mesh")
    v = np.asarray(m.vertices, dtype=np.float64)
    f = np.asarray(m.faces, dtype=np.int64)
    check_mesh(v, f)
    m = trimesh.Trimesh(v * s, f, process=True)
    m.update_faces(m.nondegenerate_faces(height=0.0))
    m.remove_unreferenced_vertices()
    check_mesh(m.vertices, m.faces)
    if m.is_watertight:
        trimesh.repair.fix_normals(m)
    return _from_trimesh(m)


def planar_uv(vertices: np.ndarray) -> np.ndarray:
    """(V, 2) uv from projecting local vertices along z onto their x-y bounding box (0..1)."""
    v = np.asarray(vertices, dtype=np.float64)
    lo = v[:, :2].min(axis=0)
    span = np.maximum(v[:, :2].max(axis=0) - lo, 1e-12)
    return (v[:, :2] - lo) / span


TEXTURE_TYPES = ("noise", "checker", "stripes")


def procedural_texture(kind: str, *, scale: float, seed: int = 0, contrast: float = 0.8,
                       resolution=512) -> np.ndarray:
    """(h, w) float32 albedo multiplier in [1 - contrast, 1].

    Texel (i, j) covers u in [j/w, (j+1)/w], v in [i/h, (i+1)/h]. ``scale`` is the number of
    cells across u (square cells in texel units): ``noise`` = three octaves of bilinear value
    noise (cell, cell/2, cell/4) drawn from ``np.random.default_rng(seed)``; ``checker`` =
    squares; ``stripes`` = ``scale`` dark/bright stripe periods along u (vertical stripes).
    ``resolution`` = w (square) or (w, h), 8..8192 texels.
    """
    if kind not in TEXTURE_TYPES:
        raise ValueError(f"texture type must be one of {', '.join(TEXTURE_TYPES)}, got {kind!r}")
    res = np.broadcast_to(np.asarray(resolution), (2,))
    if not np.all(res == np.round(res)) or np.any(res < 8) or np.any(res > 8192):
        raise ValueError(f"texture resolution must be an integer or [w, h] in 8..8192, "
                         f"got {resolution!r}")
    w, h = int(res[0]), int(res[1])
    scale = _positive(scale, "texture scale")
    c = float(contrast)
    if not 0.0 <= c <= 1.0:
        raise ValueError(f"texture contrast must be in [0, 1], got {contrast!r}")
    u = (np.arange(w) + 0.5) / w * scale  # in cells
    v = (np.arange(h) + 0.5) / w * scale  # same cell size in texels
    if kind == "checker":
        f = ((np.floor(u)[None, :] + np.floor(v)[:, None]) % 2).astype(np.float64)
    elif kind == "stripes":
        f = np.broadcast_to(np.floor(2 * u) % 2, (h, w)).astype(np.float64)
    else:
        rng = np.random.default_rng(seed)
        f = np.zeros((h, w))
        for octave in range(3):
            k = 2**octave
            f += _value_noise(rng, u * k, v * k) / k
        lo, hi = f.min(), f.max()
        f = (f - lo) / (hi - lo) if hi > lo else np.zeros_like(f)
    return (1.0 - c + c * f).astype(np.float32)


def _value_noise(rng: np.random.Generator, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of a random lattice at cell coordinates u (W,) and v (H,)."""
    grid = rng.random((int(np.ceil(v.max())) + 2, int(np.ceil(u.max())) + 2))
    iu, fu = np.floor(u).astype(np.int64), u - np.floor(u)
    iv, fv = np.floor(v).astype(np.int64), v - np.floor(v)
    g00 = grid[iv[:, None], iu[None, :]]
    g01 = grid[iv[:, None], iu[None, :] + 1]
    g10 = grid[iv[:, None] + 1, iu[None, :]]
    g11 = grid[iv[:, None] + 1, iu[None, :] + 1]
    fu, fv = fu[None, :], fv[:, None]
    return (g00 * (1 - fu) + g01 * fu) * (1 - fv) + (g10 * (1 - fu) + g11 * fu) * fv
