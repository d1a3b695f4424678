"""The plain data every scene becomes: triangle meshes, albedo, optional texture, motion.

World frame = the left camera's OpenCV frame of the default rig (x right, y down, z forward),
in metres. ``sim`` consumes these objects; it never needs trimesh.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class SceneObject:
    """One textureless (or procedurally textured) diffuse object.

    vertices: (V, 3) float64 world metres at frame 0. faces: (F, 3) int64, counter-clockwise
    seen from the side that faces the cameras (outward normals). albedo: diffuse reflectance in
    [0, 1]. uv: (V, 2) float64 texture coordinates or None. texture: (h, w) float32 albedo
    multiplier in [0, 1] looked up through ``uv`` (None = uniform albedo). motion: one 4x4
    world transform per frame applied to the frame-0 vertices; empty = static.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    albedo: float = 0.8
    uv: np.ndarray | None = None
    texture: np.ndarray | None = None
    motion: tuple[np.ndarray, ...] = field(default_factory=tuple)

    def transform(self, frame: int) -> np.ndarray:
        """4x4 world transform of this object at ``frame`` (identity when static)."""
        if not self.motion:
            return np.eye(4)
        return np.asarray(self.motion[min(frame, len(self.motion) - 1)], dtype=np.float64)

    def vertices_at(self, frame: int) -> np.ndarray:
        """(V, 3) world vertices at ``frame``."""
        t = self.transform(frame)
        return self.vertices @ t[:3, :3].T + t[:3, 3]


@dataclass(frozen=True, eq=False)
class Scene:
    """A named set of objects; ``n_frames`` > 1 for dynamic (stop-motion) scenes."""

    name: str
    objects: tuple[SceneObject, ...]
    n_frames: int = 1

    @property
    def is_dynamic(self) -> bool:
        return any(len(o.motion) > 1 for o in self.objects)

    def fingerprint(self) -> str:
        """sha256 hex digest of everything that changes a render (for cache keys)."""
        h = hashlib.sha256()
        h.update(f"{self.name}|{self.n_frames}".encode())
        for o in self.objects:
            h.update(f"|{o.name}|{o.albedo!r}".encode())
            for arr in (o.vertices, o.faces, o.uv, o.texture, *o.motion):
                if arr is None:
                    h.update(b"none")
                else:
                    a = np.ascontiguousarray(arr)
                    h.update(f"{a.dtype}{a.shape}".encode())
                    h.update(a.tobytes())
        return h.hexdigest()
