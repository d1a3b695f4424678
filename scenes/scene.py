"""The plain data every scene becomes: triangle meshes, albedo or material, optional texture,
motion.

World frame = the left camera's OpenCV frame of the default rig (x right, y down, z forward),
in metres. ``sim`` consumes these objects; it never needs trimesh.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

#: Material classes of the dataset's material map (``material0.png``): class id = index.
#: 0 is "no surface"; the others are the Mitsuba BSDF plugins a scene object may use.
MATERIAL_CLASSES = ("none", "diffuse", "roughplastic", "roughconductor", "dielectric",
                    "thindielectric", "principled")
MATERIAL_TYPES = MATERIAL_CLASSES[1:]


@dataclass(frozen=True)
class Material:
    """A non-matte surface: one of Mitsuba's own BSDF plugins and its parameters.

    type: a :data:`MATERIAL_TYPES` name (Mitsuba's plugin name); params: sorted (key, value)
    pairs with the scene file's keys (numbers, or a metal's name), checked by
    :mod:`scenes.spec`. A matte object has no Material (``SceneObject.material is None``).
    """

    type: str
    params: tuple[tuple[str, float | str], ...] = ()

    def __post_init__(self):
        if self.type not in MATERIAL_TYPES:
            raise ValueError(f"material type must be one of {', '.join(MATERIAL_TYPES)}, got "
                             f"{self.type!r}")
        object.__setattr__(self, "params", tuple(sorted(dict(self.params).items())))

    def get(self, key: str, default=None):
        """The parameter ``key`` (``default`` when not given)."""
        return dict(self.params).get(key, default)

    @property
    def class_id(self) -> int:
        """Index of this material's class in :data:`MATERIAL_CLASSES`."""
        return MATERIAL_CLASSES.index(self.type)

    def to_dict(self) -> dict:
        """{"type": ..., and every parameter}: JSON-able, the scene file's spelling."""
        return {"type": self.type, **dict(self.params)}


@dataclass(frozen=True, eq=False)
class SceneObject:
    """One object: a matte (diffuse) surface, or one of Mitsuba's BSDFs.

    vertices: (V, 3) float64 world metres at frame 0. faces: (F, 3) int64, counter-clockwise
    seen from the side that faces the cameras (outward normals). albedo: diffuse reflectance in
    [0, 1] of a matte object (0 for the others: their light is the material's). uv: (V, 2)
    float64 texture coordinates or None. texture: (h, w) float32 albedo multiplier in [0, 1]
    looked up through ``uv`` (None = uniform albedo; matte objects only). motion: one 4x4
    world transform per frame applied to the frame-0 vertices; empty = static. material:
    None for a matte object (Mitsuba's ``diffuse`` of ``albedo``), else its :class:`Material`.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    albedo: float = 0.8
    uv: np.ndarray | None = None
    texture: np.ndarray | None = None
    motion: tuple[np.ndarray, ...] = field(default_factory=tuple)
    material: Material | None = None

    @property
    def is_matte(self) -> bool:
        """True for a diffuse object (the exact direct lookup renders it)."""
        return self.material is None

    @property
    def material_class(self) -> int:
        """Class id in :data:`MATERIAL_CLASSES` (1 = diffuse)."""
        return 1 if self.material is None else self.material.class_id

    def material_dict(self) -> dict:
        """The object's material as the scene file writes it: {"type": "diffuse", "albedo": a}
        for a matte object."""
        if self.material is None:
            return {"type": "diffuse", "albedo": float(self.albedo)}
        return self.material.to_dict()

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

    @property
    def is_matte(self) -> bool:
        """True when every object is diffuse (the ``direct`` transport renders it exactly)."""
        return all(o.is_matte for o in self.objects)

    def fingerprint(self) -> str:
        """sha256 hex digest of everything that changes a render (for cache keys)."""
        h = hashlib.sha256()
        h.update(f"{self.name}|{self.n_frames}".encode())
        for o in self.objects:
            h.update(f"|{o.name}|{o.albedo!r}".encode())
            if o.material is not None:  # matte objects hash as before materials existed
                h.update(f"|material{o.material.to_dict()!r}".encode())
            for arr in (o.vertices, o.faces, o.uv, o.texture, *o.motion):
                if arr is None:
                    h.update(b"none")
                else:
                    a = np.ascontiguousarray(arr)
                    h.update(f"{a.dtype}{a.shape}".encode())
                    h.update(a.tobytes())
        return h.hexdigest()
