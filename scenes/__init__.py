"""Textureless scenes built with trimesh: built-in scenes and a YAML scene-file format.

World frame = the left camera's OpenCV frame (x right, y down, z forward), metres.
``load_scene(name_or_path)`` takes a built-in name (``builtin_names()``) or a .yaml file path.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from scenes.builtin import builtin_names, builtin_spec, describe
from scenes.scene import Scene, SceneObject
from scenes.spec import SceneFileError, read_scene_file, scene_from_spec

DATA_DIR = Path(__file__).resolve().parent / "data"

__all__ = [
    "DATA_DIR",
    "Scene",
    "SceneFileError",
    "SceneObject",
    "builtin_names",
    "builtin_spec",
    "describe",
    "load_scene",
    "read_scene_file",
    "scene_from_spec",
    "slanted_wall",
]


def load_scene(name_or_path: str | os.PathLike, *, frames: int | None = None) -> Scene:
    """Scene from a built-in name (see ``builtin_names()``) or a YAML scene-file path.

    ``frames`` (if given) overrides the scene's frame count (per-frame motion steps are
    generated for that many frames; an explicit ``poses`` list must have that length).
    Raises SceneFileError (a ValueError) with a one-line message for an unknown name, a
    missing file or an invalid file.
    """
    if isinstance(name_or_path, str) and name_or_path in builtin_names():
        return scene_from_spec(builtin_spec(name_or_path), source=f"built-in scene "
                               f"{name_or_path!r}", base_dir=DATA_DIR,
                               default_name=name_or_path, frames=frames)
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise SceneFileError(f"scene must be a built-in name or a path, got {name_or_path!r}")
    path = Path(name_or_path)
    if path.is_file() or path.suffix.lower() in (".yaml", ".yml"):
        return read_scene_file(path, frames=frames)
    raise SceneFileError(f"unknown scene {os.fspath(name_or_path)!r}: pass a built-in name "
                         f"({', '.join(builtin_names())}) or the path of a .yaml scene file")


def slanted_wall(slant_deg: float, distance_m: float | None = None) -> Scene:
    """The built-in ``wall`` turned by ``slant_deg`` degrees about the vertical through its
    centre (x = 0.137 m, z = 1.5 m; positive turns its right side towards the cameras),
    widened to fill both views; with ``distance_m`` its centre at that depth instead and its
    size grown with it (4 x 3 m times max(1, 2 distance / 1.5 m): a 120-degree view filled)."""
    spec = builtin_spec("wall")
    stretch = 1.0 / max(math.cos(math.radians(slant_deg)), 0.2)
    grow = 1.0 if distance_m is None else max(1.0, 2.0 * distance_m / 1.5)
    wall = spec["objects"][0]
    wall["plane"]["size"] = [4.0 * stretch * grow, 3.0 * grow]
    wall["pose"]["rotation_deg"] = [0, slant_deg, 0]
    z = 1.5 if distance_m is None else float(distance_m)
    wall["pose"]["translation"][2] = z
    if distance_m is None:
        spec["name"] = f"wall-slant{slant_deg:g}"
        source = f"wall_slant_deg {slant_deg:g}"
    else:
        spec["name"] = f"wall-z{z:g}" + (f"-slant{slant_deg:g}" if slant_deg else "")
        source = f"wall_distance_m {z:g}, wall_slant_deg {slant_deg:g}"
    spec["description"] = f"the wall at {z:g} m turned {slant_deg:g} degrees about the vertical"
    return scene_from_spec(spec, source=source)
