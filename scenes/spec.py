"""The scene-file format: YAML (safe loader) -> validated :class:`~scenes.scene.Scene`.

A scene file is a mapping with ``objects`` (a non-empty list) and optional ``name``,
``description`` and ``frames``. Each object has a ``name``, exactly one shape key (``plane``,
``box``, ``sphere``, ``cylinder``, ``mesh``), and optional ``albedo``, ``texture``, ``material``,
``pose`` and ``motion``. Positions are metres in the left camera's OpenCV frame (x right, y down,
z forward). Any problem raises :class:`SceneFileError` (a ValueError) with a one-line message
naming the file, the key path (``objects[2].sphere.radius``) and what was expected.
The full format is documented in docs/rendering.md ("Scene files").
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np

from scenes import primitives
from scenes.scene import Scene, SceneObject
from scenes.spec_values import (
    SceneFileError,
    SpecContext,
    short_repr,
    spec_integer,
    spec_mapping,
    spec_number,
    spec_string,
    spec_vector,
)
from scenes.surfaces import check_scene_memory, spec_material, spec_texture
from scenes.yaml_loader import YamlError, parse_yaml

__all__ = ["read_scene_file", "scene_from_spec"]

DEFAULT_ALBEDO = 0.8
DEFAULT_MOVING_FRAMES = 10
MAX_FRAMES = 10000

TOP_KEYS = ("name", "description", "frames", "objects")
SHAPES = ("plane", "box", "sphere", "cylinder", "mesh")
OBJECT_KEYS = ("name", *SHAPES, "albedo", "texture", "material", "pose", "motion")
SHAPE_KEYS = {
    "plane": ("size",),
    "box": ("size",),
    "sphere": ("radius", "subdivisions"),
    "cylinder": ("radius", "height", "segments"),
    "mesh": ("path", "scale"),
}
SHAPE_REQUIRED = {
    "plane": ("size",),
    "box": ("size",),
    "sphere": ("radius",),
    "cylinder": ("radius", "height"),
    "mesh": ("path",),
}
POSE_KEYS = ("translation", "rotation_deg", "axis", "angle_deg", "matrix")
MOTION_KEYS = ("translate_per_frame", "rotate_per_frame_deg", "poses")
_NAME_RE = re.compile(r"^[A-Za-z0-9_.-]+$")
_FEWER_OBJECTS = ("pass fewer or smaller objects (sphere.subdivisions, cylinder.segments, "
                  "texture.resolution)")


# ---------------------------------------------------------------- typed readers


# ---------------------------------------------------------------- rotations and poses


def euler_xyz_deg(angles) -> np.ndarray:
    """3x3 rotation: about fixed x, then y, then z (R = Rz @ Ry @ Rx), angles in degrees."""
    ax, ay, az = np.radians(np.asarray(angles, dtype=np.float64))
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def axis_angle_deg(axis, angle_deg: float) -> np.ndarray:
    """3x3 rotation by ``angle_deg`` degrees about ``axis`` (right-handed, Rodrigues)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    t = math.radians(angle_deg)
    return np.eye(3) + math.sin(t) * k + (1 - math.cos(t)) * (k @ k)


def _pose(ctx: SpecContext, value, path: str) -> np.ndarray:
    p = spec_mapping(ctx, value, path, POSE_KEYS)
    m = np.eye(4)
    if "matrix" in p:
        other = [k for k in p if k != "matrix"]
        if other:
            ctx.fail(f"{path}.{other[0]}", "not allowed together with 'matrix'; expected the "
                                           "matrix alone (it holds rotation and translation)")
        rows = p["matrix"]
        if not isinstance(rows, (list, tuple)) or len(rows) != 4:
            ctx.fail(f"{path}.matrix", f"expected a 4x4 list of rows, got {short_repr(rows)}")
        m = np.array([spec_vector(ctx, r, f"{path}.matrix[{i}]", 4) for i, r in enumerate(rows)])
        r = m[:3, :3]
        if (not np.allclose(m[3], [0, 0, 0, 1], atol=1e-9)
                or not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) <= 0):
            ctx.fail(f"{path}.matrix", "expected a rigid transform (orthonormal rotation with "
                                       "det +1, last row [0, 0, 0, 1]); use mesh.scale to scale")
        return m
    if "rotation_deg" in p:
        for k in ("axis", "angle_deg"):
            if k in p:
                ctx.fail(f"{path}.{k}", "not allowed together with 'rotation_deg'; "
                                        "expected euler angles or axis + angle_deg")
        m[:3, :3] = euler_xyz_deg(spec_vector(ctx, p["rotation_deg"], f"{path}.rotation_deg", 3,
                                          unit="degrees"))
    elif "axis" in p or "angle_deg" in p:
        for k in ("axis", "angle_deg"):
            if k not in p:
                ctx.fail(f"{path}.{k}", "missing key; expected both 'axis' and 'angle_deg'")
        axis = spec_vector(ctx, p["axis"], f"{path}.axis", 3)
        if np.linalg.norm(axis) == 0:
            ctx.fail(f"{path}.axis", "expected a non-zero axis vector")
        angle = spec_number(ctx, p["angle_deg"], f"{path}.angle_deg", unit="degrees")
        m[:3, :3] = axis_angle_deg(axis, angle)
    if "translation" in p:
        m[:3, 3] = spec_vector(ctx, p["translation"], f"{path}.translation", 3, unit="metres")
    return m


# ---------------------------------------------------------------- shapes and textures


def _shape(ctx: SpecContext, obj: dict, path: str) -> tuple[str, primitives.Mesh]:
    kinds = [k for k in SHAPES if k in obj]
    if len(kinds) != 1:
        got = ", ".join(kinds) if kinds else "none"
        ctx.fail(path, f"expected exactly one shape key of {', '.join(SHAPES)}, got {got}")
    kind = kinds[0]
    sp = f"{path}.{kind}"
    p = spec_mapping(ctx, obj[kind], sp, SHAPE_KEYS[kind], SHAPE_REQUIRED[kind])
    if kind == "plane":
        w, h = spec_vector(ctx, p["size"], f"{sp}.size", 2, positive=True, unit="metres")
        return kind, primitives.plane(w, h)
    if kind == "box":
        return kind, primitives.box(spec_vector(ctx, p["size"], f"{sp}.size", 3, positive=True,
                                            unit="metres"))
    if kind == "sphere":
        r = spec_number(ctx, p["radius"], f"{sp}.radius", positive=True, unit="metres")
        sub = spec_integer(ctx, p.get("subdivisions", 3), f"{sp}.subdivisions", 0, 6)
        return kind, primitives.sphere(r, sub)
    if kind == "cylinder":
        r = spec_number(ctx, p["radius"], f"{sp}.radius", positive=True, unit="metres")
        h = spec_number(ctx, p["height"], f"{sp}.height", positive=True, unit="metres")
        seg = spec_integer(ctx, p.get("segments", 32), f"{sp}.segments", 3, 4096)
        return kind, primitives.cylinder(r, h, seg)
    rel = spec_string(ctx, p["path"], f"{sp}.path")
    scale = p.get("scale", 1.0)
    if isinstance(scale, (list, tuple)):
        scale = spec_vector(ctx, scale, f"{sp}.scale", 3, positive=True)
    else:
        scale = spec_number(ctx, scale, f"{sp}.scale", positive=True)
    full = (ctx.base_dir / rel) if not os.path.isabs(rel) else Path(rel)
    if full.suffix.lower() not in primitives.MESH_SUFFIXES:
        ctx.fail(f"{sp}.path", f"expected a .ply, .obj or .stl file, got {short_repr(rel)}")
    if not full.is_file():
        ctx.fail(f"{sp}.path", f"mesh file not found: {short_repr(rel)} (looked for {full}); "
                                f"expected a path relative to the scene file")
    try:
        return kind, primitives.load_mesh(full, scale=scale)
    except (ValueError, OSError) as exc:
        ctx.fail(f"{sp}.path", f"{exc}; expected a non-degenerate triangle mesh")
    raise AssertionError("unreachable")


# ---------------------------------------------------------------- materials


# ---------------------------------------------------------------- motion


def _motion_spec(ctx: SpecContext, value, path: str, has_pose: bool):
    """('poses', [4x4, ...]) or ('steps', translate (3,), rotation 3x3) from a motion mapping."""
    mo = spec_mapping(ctx, value, path, MOTION_KEYS)
    if not mo:
        ctx.fail(path, f"expected at least one of {', '.join(MOTION_KEYS)}")
    if "poses" in mo:
        other = [k for k in mo if k != "poses"]
        if other:
            ctx.fail(f"{path}.{other[0]}", "not allowed together with 'poses'; expected "
                                           "either per-frame steps or a poses list")
        if has_pose:
            ctx.fail(path.rsplit(".", 1)[0] + ".pose",
                     "not allowed together with motion.poses; expected no pose "
                     "(motion.poses[0] is the frame-0 pose)")
        poses = mo["poses"]
        if not isinstance(poses, list) or not poses:
            ctx.fail(f"{path}.poses", f"expected a non-empty list of poses (one per frame), "
                                      f"got {short_repr(poses)}")
        return "poses", [_pose(ctx, q, f"{path}.poses[{i}]") for i, q in enumerate(poses)]
    d = np.zeros(3)
    r = np.eye(3)
    if "translate_per_frame" in mo:
        d = spec_vector(ctx, mo["translate_per_frame"], f"{path}.translate_per_frame", 3,
                    unit="metres per frame")
    if "rotate_per_frame_deg" in mo:
        r = euler_xyz_deg(spec_vector(ctx, mo["rotate_per_frame_deg"],
                                  f"{path}.rotate_per_frame_deg", 3, unit="degrees per frame"))
    return "steps", (d, r)


def _motion(kind: str, data, pose0: np.ndarray, n_frames: int) -> tuple[np.ndarray, ...]:
    if kind == "poses":
        inv0 = np.linalg.inv(data[0])
        return tuple(p @ inv0 for p in data)
    d, r = data
    c = pose0[:3, 3]
    out = []
    for k in range(n_frames):
        m = np.eye(4)
        m[:3, :3] = np.linalg.matrix_power(r, k)
        m[:3, 3] = c + k * d - m[:3, :3] @ c  # rotate about the object's origin, then shift
        out.append(m)
    return tuple(out)


# ---------------------------------------------------------------- scene


def scene_from_spec(spec, *, source: str = "scene spec", base_dir=None,
                    default_name: str = "scene", frames: int | None = None) -> Scene:
    """Validate a scene mapping (the parsed YAML) and build the :class:`Scene`.

    ``source`` names the origin in error messages; relative mesh paths resolve against
    ``base_dir`` (default: the current directory); ``frames`` (if given) replaces the
    mapping's ``frames``. Raises SceneFileError (ValueError).
    """
    ctx = SpecContext(source, Path(base_dir) if base_dir is not None else Path.cwd())
    top = spec_mapping(ctx, spec, "", TOP_KEYS, ("objects",))
    if frames is not None:
        if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= MAX_FRAMES:
            raise SceneFileError(f"frames override: expected an integer in 1..{MAX_FRAMES}, "
                                 f"got {short_repr(frames)}")
        top = {**top, "frames": frames}
    name = spec_string(ctx, top["name"], "name") if "name" in top else default_name
    if "description" in top:
        spec_string(ctx, top["description"], "description")
    objs = top["objects"]
    if not isinstance(objs, list) or not objs:
        ctx.fail("objects", f"expected a non-empty list of objects, got {short_repr(objs)}")
    file_frames = spec_integer(ctx, top["frames"], "frames", 1, MAX_FRAMES) if "frames" in top \
        else None
    frames = file_frames

    parsed = []
    names: set[str] = set()
    kept = 0.0  # bytes of the meshes, textures and poses built so far
    for i, obj in enumerate(objs):
        path = f"objects[{i}]"
        obj = spec_mapping(ctx, obj, path, OBJECT_KEYS)
        kind, mesh = _shape(ctx, obj, path)
        oname = spec_string(ctx, obj["name"], f"{path}.name") if "name" in obj else f"{kind}{i}"
        if not _NAME_RE.match(oname):
            ctx.fail(f"{path}.name", f"expected letters, digits, '-', '_' or '.', "
                                     f"got {short_repr(oname)}")
        if oname in names:
            ctx.fail(f"{path}.name", f"expected a unique object name, {oname!r} is used twice")
        names.add(oname)
        albedo = spec_number(ctx, obj.get("albedo", DEFAULT_ALBEDO), f"{path}.albedo",
                             lo=0.0, hi=1.0)
        material = None
        if "material" in obj:
            material, matte_albedo = spec_material(ctx, obj["material"], f"{path}.material", obj)
            albedo = 0.0 if material is not None else (
                albedo if matte_albedo is None else matte_albedo)
        texture = uv = None
        if "texture" in obj:
            texture = spec_texture(ctx, obj["texture"], f"{path}.texture", kept)
            uv = mesh.uv if mesh.uv is not None else primitives.planar_uv(mesh.vertices)
        motion = None
        if "motion" in obj:
            motion = _motion_spec(ctx, obj["motion"], f"{path}.motion", "pose" in obj)
        if motion is not None and motion[0] == "poses":
            pose0 = motion[1][0]
            if file_frames is not None and len(motion[1]) != file_frames:
                ctx.fail(f"{path}.motion.poses", f"expected {file_frames} poses (frames = "
                                                 f"{file_frames}), got {len(motion[1])}")
            if frames is None:
                frames = len(motion[1])
        else:
            pose0 = _pose(ctx, obj["pose"], f"{path}.pose") if "pose" in obj else np.eye(4)
        parsed.append((path, oname, mesh, pose0, albedo, uv, texture, motion, material))
        kept += mesh.vertices.nbytes + mesh.faces.nbytes + (0 if uv is None else uv.nbytes) \
            + (0 if texture is None else texture.nbytes)
        check_scene_memory(ctx, path, kept, f"the meshes and textures of objects[0..{i}]",
                            _FEWER_OBJECTS)

    if frames is None:
        frames = DEFAULT_MOVING_FRAMES if any(p[7] is not None for p in parsed) else 1
    objects = []
    for path, oname, mesh, pose0, albedo, uv, texture, motion, material in parsed:
        if motion is not None:
            kept += 128 * frames  # a 4x4 float64 pose per frame
            check_scene_memory(ctx, path, kept, f"the meshes, textures and {frames} poses "
                                "per moving object", f"{_FEWER_OBJECTS} or fewer frames")
        if motion is not None and motion[0] == "poses" and len(motion[1]) != frames:
            ctx.fail(f"{path}.motion.poses", f"expected {frames} poses (as many as the other "
                                             f"objects' poses), got {len(motion[1])}")
        verts = mesh.vertices @ pose0[:3, :3].T + pose0[:3, 3]
        objects.append(SceneObject(
            name=oname,
            vertices=np.ascontiguousarray(verts, dtype=np.float64),
            faces=np.ascontiguousarray(mesh.faces, dtype=np.int64),
            albedo=albedo,
            uv=None if uv is None else np.ascontiguousarray(uv, dtype=np.float64),
            texture=texture,
            motion=() if motion is None else _motion(*motion, pose0, frames),
            material=material,
        ))
    return Scene(name=name, objects=tuple(objects), n_frames=frames)


def read_scene_file(path, *, frames: int | None = None) -> Scene:
    """Load a YAML scene file; mesh paths resolve relative to the file. SceneFileError if bad.

    ``frames`` (if given) replaces the file's ``frames``.
    """
    p = Path(path)
    source = f"scene file {str(p)!r}"
    if not p.is_file():
        raise SceneFileError(f"{source}: not found; pass a built-in scene name or an existing "
                             ".yaml scene file")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneFileError(f"{source}: cannot read ({exc}); expected a UTF-8 YAML file") \
            from None
    try:
        spec = parse_yaml(text, source)
    except YamlError as exc:
        raise SceneFileError(str(exc)) from None
    return scene_from_spec(spec, source=source,
                           base_dir=p.resolve().parent, default_name=p.stem, frames=frames)
