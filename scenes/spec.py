"""The scene-file format: YAML (safe loader) -> validated :class:`~scenes.scene.Scene`.

A scene file is a mapping with ``objects`` (a non-empty list) and optional ``name``,
``description`` and ``frames``. Each object has a ``name``, exactly one shape key (``plane``,
``box``, ``sphere``, ``cylinder``, ``mesh``), and optional ``albedo``, ``texture``, ``material``,
``pose`` and ``motion``. Positions are metres in the left camera's OpenCV frame (x right, y down,
z forward). Any problem raises :class:`SceneFileError` (a ValueError) with a one-line message
naming the file, the key path (``objects[2].sphere.radius``) and what was expected.
The full format is documented in the README ("Scene files").
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from scenes import primitives
from scenes.limits import check_memory, format_gib, memory_limit
from scenes.scene import MATERIAL_TYPES, Material, Scene, SceneObject

DEFAULT_ALBEDO = 0.8
DEFAULT_MOVING_FRAMES = 10
MAX_FRAMES = 10000
#: Nodes that YAML aliases may repeat in one scene file (each use of an anchor counts the
#: nodes it stands for); more is refused before anything is built, as an alias bomb.
MAX_ALIAS_NODES = 100_000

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
TEXTURE_KEYS = ("type", "scale", "seed", "contrast", "resolution")
TEXTURE_DEFAULT_SCALE = {"noise": 32.0, "checker": 8.0, "stripes": 16.0}
#: Named metals of ``roughconductor`` (Mitsuba's measured conductor data, turned into the mono
#: variant's eta and k when the scene is loaded).
METALS = ("Ag", "Al", "Au", "Be", "Cr", "Cu", "Hg", "Ir", "K", "Li", "Mo", "Na_palik", "Nb",
          "Ni_palik", "Rh", "Ta", "TiN", "V_palik", "W", "none")
_UNIT = (0.0, 1.0)
_ALPHA = (0.001, 1.0)  # Mitsuba's microfacet alpha: 0 would be a smooth (delta) surface
_IOR = (1.001, 4.0)
#: material type -> {key: (range (lo, hi) or "metal", default or None, unit)}; every key but
#: ``type``. Defaults are written into the material, so capture.json records every value.
MATERIAL_PARAMS = {
    "diffuse": {"albedo": (_UNIT, None, "diffuse reflectance")},
    "roughplastic": {"albedo": (_UNIT, 0.5, "diffuse reflectance"),
                     "specular": (_UNIT, 1.0, "specular reflectance"),
                     "roughness": (_ALPHA, 0.1, "Mitsuba's GGX alpha"),
                     "ior": (_IOR, 1.49, "interior index of refraction")},
    "roughconductor": {"metal": ("metal", None, "a named metal"),
                       "eta": ((0.01, 20.0), None, "real part of the index of refraction"),
                       "k": ((0.0, 50.0), None, "imaginary part of the index of refraction"),
                       "roughness": (_ALPHA, 0.1, "Mitsuba's GGX alpha")},
    "dielectric": {"ior": (_IOR, 1.5, "interior index of refraction")},
    "thindielectric": {"ior": (_IOR, 1.5, "interior index of refraction")},
    "principled": {"base_color": (_UNIT, 0.5, "base colour"), "metallic": (_UNIT, 0.0, ""),
                   "roughness": (_UNIT, 0.5, "principled roughness"),
                   "specular": (_UNIT, 0.5, ""), "spec_tint": (_UNIT, 0.0, ""),
                   "spec_trans": (_UNIT, 0.0, "specular transmission"),
                   "sheen": (_UNIT, 0.0, ""), "clearcoat": (_UNIT, 0.0, ""),
                   "clearcoat_gloss": (_UNIT, 0.0, ""),
                   "ior": (_IOR, None, "index of refraction (overrides specular)")},
}
_NAME_RE = re.compile(r"^[A-Za-z0-9_.-]+$")
_FEWER_OBJECTS = ("pass fewer or smaller objects (sphere.subdivisions, cylinder.segments, "
                  "texture.resolution)")


class SceneFileError(ValueError):
    """A scene file (or built-in spec) is invalid; the message is one line."""


def _repr_pieces(value, path: set, depth: int):
    """``repr(value)`` piece by piece, lazily: the caller stops when it has enough, so a huge
    or recursive value (a YAML alias bomb) costs only the pieces read. Strings and bytes are
    cut to their first 200 characters; containers below depth 20 show as ``[...]``."""
    kind = type(value)
    if kind in (str, bytes):
        yield repr(value if len(value) <= 200 else value[:200])
        return
    if kind not in (list, tuple, dict):
        yield repr(value)
        return
    opening, closing = {list: "[]", tuple: "()", dict: "{}"}[kind]
    if id(value) in path or depth >= 20:
        yield opening + "..." + closing
        return
    path.add(id(value))
    yield opening
    items = value.items() if kind is dict else ((None, v) for v in value)
    for i, (key, item) in enumerate(items):
        if i:
            yield ", "
        if kind is dict:
            yield from _repr_pieces(key, path, depth + 1)
            yield ": "
        yield from _repr_pieces(item, path, depth + 1)
    if kind is tuple and len(value) == 1:
        yield ","
    yield closing
    path.discard(id(value))


def _short(value, limit: int = 60) -> str:
    """``repr(value)`` on one line, cut to ``limit`` characters; reads only the first pieces of
    a large value's repr (never the whole of it)."""
    text, raw = "", []
    for piece in _repr_pieces(value, set(), 0):
        raw.append(piece)
        text = " ".join("".join(raw).split())
        if len(text) > limit:
            break
    return text if len(text) <= limit else text[:limit - 3] + "..."


@dataclass(frozen=True)
class _Ctx:
    source: str
    base_dir: Path

    def fail(self, path: str, expected: str):
        where = f"{self.source}: {path}" if path else self.source
        raise SceneFileError(" ".join(f"{where}: {expected}".split()))


# ---------------------------------------------------------------- typed readers


def _mapping(ctx: _Ctx, value, path: str, allowed, required=()) -> dict:
    if value is None and not path:
        ctx.fail(path, "the file is empty; expected a mapping with an 'objects' list")
    if not isinstance(value, dict):
        ctx.fail(path, f"expected a mapping with keys {', '.join(allowed)}, got {_short(value)}")
    for key in value:
        if not isinstance(key, str) or key not in allowed:
            ctx.fail(f"{path}.{key}" if path else str(key),
                     f"unknown key; expected one of: {', '.join(allowed)}")
    for key in required:
        if key not in value:
            ctx.fail(f"{path}.{key}" if path else key, f"missing; expected key {key!r}")
    return value


def _number(ctx: _Ctx, value, path: str, *, lo=None, hi=None, positive=False,
            unit: str = "") -> float:
    what = "a positive number" if positive else "a number"
    if lo is not None and hi is not None:
        what = f"a number in [{lo:g}, {hi:g}]"
    what += f" ({unit})" if unit else ""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        hint = ""
        if isinstance(value, str):
            try:
                float(value)
                hint = (" (a string: YAML reads 1e-3 and 1.0e9 as text; write 1.0e-3 or 1.0e+9, "
                        "a dot and a signed exponent)")
            except ValueError:
                pass
        ctx.fail(path, f"expected {what}, got {_short(value)}{hint}")
    v = float(value)
    if (not math.isfinite(v) or (positive and v <= 0) or (lo is not None and v < lo)
            or (hi is not None and v > hi)):
        ctx.fail(path, f"expected {what}, got {_short(value)}")
    return v


def _integer(ctx: _Ctx, value, path: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        ctx.fail(path, f"expected an integer in {lo}..{hi}, got {_short(value)}")
    return int(value)


def _vector(ctx: _Ctx, value, path: str, n: int, *, positive=False, unit: str = "") -> np.ndarray:
    kind = "positive numbers" if positive else "numbers"
    if not isinstance(value, (list, tuple)) or len(value) != n:
        ctx.fail(path, f"expected a list of {n} {kind}{f' ({unit})' if unit else ''}, "
                       f"got {_short(value)}")
    return np.array([_number(ctx, v, f"{path}[{i}]", positive=positive, unit=unit)
                     for i, v in enumerate(value)])


def _string(ctx: _Ctx, value, path: str) -> str:
    if not isinstance(value, str) or not value.strip():
        ctx.fail(path, f"expected a non-empty string, got {_short(value)}")
    return value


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


def _pose(ctx: _Ctx, value, path: str) -> np.ndarray:
    p = _mapping(ctx, value, path, POSE_KEYS)
    m = np.eye(4)
    if "matrix" in p:
        other = [k for k in p if k != "matrix"]
        if other:
            ctx.fail(f"{path}.{other[0]}", "not allowed together with 'matrix'; expected the "
                                           "matrix alone (it holds rotation and translation)")
        rows = p["matrix"]
        if not isinstance(rows, (list, tuple)) or len(rows) != 4:
            ctx.fail(f"{path}.matrix", f"expected a 4x4 list of rows, got {_short(rows)}")
        m = np.array([_vector(ctx, r, f"{path}.matrix[{i}]", 4) for i, r in enumerate(rows)])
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
        m[:3, :3] = euler_xyz_deg(_vector(ctx, p["rotation_deg"], f"{path}.rotation_deg", 3,
                                          unit="degrees"))
    elif "axis" in p or "angle_deg" in p:
        for k in ("axis", "angle_deg"):
            if k not in p:
                ctx.fail(f"{path}.{k}", "missing key; expected both 'axis' and 'angle_deg'")
        axis = _vector(ctx, p["axis"], f"{path}.axis", 3)
        if np.linalg.norm(axis) == 0:
            ctx.fail(f"{path}.axis", "expected a non-zero axis vector")
        angle = _number(ctx, p["angle_deg"], f"{path}.angle_deg", unit="degrees")
        m[:3, :3] = axis_angle_deg(axis, angle)
    if "translation" in p:
        m[:3, 3] = _vector(ctx, p["translation"], f"{path}.translation", 3, unit="metres")
    return m


# ---------------------------------------------------------------- shapes and textures


def _shape(ctx: _Ctx, obj: dict, path: str) -> tuple[str, primitives.Mesh]:
    kinds = [k for k in SHAPES if k in obj]
    if len(kinds) != 1:
        got = ", ".join(kinds) if kinds else "none"
        ctx.fail(path, f"expected exactly one shape key of {', '.join(SHAPES)}, got {got}")
    kind = kinds[0]
    sp = f"{path}.{kind}"
    p = _mapping(ctx, obj[kind], sp, SHAPE_KEYS[kind], SHAPE_REQUIRED[kind])
    if kind == "plane":
        w, h = _vector(ctx, p["size"], f"{sp}.size", 2, positive=True, unit="metres")
        return kind, primitives.plane(w, h)
    if kind == "box":
        return kind, primitives.box(_vector(ctx, p["size"], f"{sp}.size", 3, positive=True,
                                            unit="metres"))
    if kind == "sphere":
        r = _number(ctx, p["radius"], f"{sp}.radius", positive=True, unit="metres")
        sub = _integer(ctx, p.get("subdivisions", 3), f"{sp}.subdivisions", 0, 6)
        return kind, primitives.sphere(r, sub)
    if kind == "cylinder":
        r = _number(ctx, p["radius"], f"{sp}.radius", positive=True, unit="metres")
        h = _number(ctx, p["height"], f"{sp}.height", positive=True, unit="metres")
        seg = _integer(ctx, p.get("segments", 32), f"{sp}.segments", 3, 4096)
        return kind, primitives.cylinder(r, h, seg)
    rel = _string(ctx, p["path"], f"{sp}.path")
    scale = p.get("scale", 1.0)
    if isinstance(scale, (list, tuple)):
        scale = _vector(ctx, scale, f"{sp}.scale", 3, positive=True)
    else:
        scale = _number(ctx, scale, f"{sp}.scale", positive=True)
    full = (ctx.base_dir / rel) if not os.path.isabs(rel) else Path(rel)
    if full.suffix.lower() not in primitives.MESH_SUFFIXES:
        ctx.fail(f"{sp}.path", f"expected a .ply, .obj or .stl file, got {_short(rel)}")
    if not full.is_file():
        ctx.fail(f"{sp}.path", f"mesh file not found: {_short(rel)} (looked for {full}); "
                                f"expected a path relative to the scene file")
    try:
        return kind, primitives.load_mesh(full, scale=scale)
    except (ValueError, OSError) as exc:
        ctx.fail(f"{sp}.path", f"{exc}; expected a non-degenerate triangle mesh")
    raise AssertionError("unreachable")


def _texture_bytes(kind: str, width: int, height: int, scale: float) -> float:
    """Peak bytes of primitives.procedural_texture: float64 (h, w) temporaries (about 9 per
    texel for noise, 3 otherwise) and the noise's finest random lattice (4 * scale cells
    across u)."""
    if kind != "noise":
        return 24.0 * width * height
    lattice = (math.ceil(4 * scale * height / width) + 3) * (math.ceil(4 * scale) + 3)
    return 72.0 * width * height + 8.0 * lattice


def _check_scene_memory(ctx: _Ctx, path: str, nbytes: float, what: str, remedy: str) -> None:
    memory_limit()  # a bad ACTIVESTEREO_MEMORY_LIMIT_GB is the environment's, not the scene's
    try:
        check_memory(nbytes, what, remedy)
    except ValueError as exc:
        ctx.fail(path, str(exc))


def _texture(ctx: _Ctx, value, path: str, kept: float = 0.0) -> np.ndarray:
    """The texture of mapping ``value``; ``kept``: bytes the scene already holds."""
    t = _mapping(ctx, value, path, TEXTURE_KEYS, ("type",))
    kind = t["type"]
    if kind not in primitives.TEXTURE_TYPES:
        ctx.fail(f"{path}.type", f"expected one of {', '.join(primitives.TEXTURE_TYPES)}, "
                                 f"got {_short(kind)}")
    scale = _number(ctx, t.get("scale", TEXTURE_DEFAULT_SCALE[kind]), f"{path}.scale",
                    positive=True, unit="cells across u")
    seed = _integer(ctx, t.get("seed", 0), f"{path}.seed", 0, 2**32 - 1)
    contrast = _number(ctx, t.get("contrast", 0.8), f"{path}.contrast", lo=0.0, hi=1.0)
    res = t.get("resolution", 512)
    if isinstance(res, (list, tuple)):
        if len(res) != 2:
            ctx.fail(f"{path}.resolution", f"expected an integer or [w, h], got {_short(res)}")
        res = [_integer(ctx, r, f"{path}.resolution[{i}]", 8, 8192) for i, r in enumerate(res)]
    else:
        res = _integer(ctx, res, f"{path}.resolution", 8, 8192)
    width, height = res if isinstance(res, list) else (res, res)
    _check_scene_memory(ctx, path, kept + _texture_bytes(kind, width, height, scale),
                        f"a {width} x {height} {kind} texture at scale {scale:g}"
                        + (f" with the objects before it ({format_gib(kept)})" if kept else ""),
                        "pass a smaller texture resolution or scale")
    return primitives.procedural_texture(kind, scale=scale, seed=seed, contrast=contrast,
                                         resolution=res)


# ---------------------------------------------------------------- materials


def _material(ctx: _Ctx, value, path: str, obj: dict) -> tuple[Material | None, float | None]:
    """(the object's Material, None for a matte one; the albedo a diffuse material sets) of
    the mapping (or bare type name) ``value`` at ``path``; ``obj`` is the object's mapping."""
    types = ", ".join(MATERIAL_TYPES)
    if isinstance(value, str):
        value = {"type": value}
    if not isinstance(value, dict):
        ctx.fail(path, f"expected a material type ({types}) or a mapping with 'type', got "
                       f"{_short(value)}")
    kind = value.get("type")
    if kind is None:
        ctx.fail(f"{path}.type", f"missing; expected one of {types}")
    if not isinstance(kind, str) or kind not in MATERIAL_TYPES:
        ctx.fail(f"{path}.type", f"expected one of {types}, got {_short(kind)}")
    spec = MATERIAL_PARAMS[kind]
    _mapping(ctx, value, path, ("type", *spec))
    params = {}
    for key, (bounds, default, unit) in spec.items():
        if key not in value:
            if default is not None:
                params[key] = default
            continue
        if bounds == "metal":
            metal = value[key]
            if not isinstance(metal, str) or metal not in METALS:
                ctx.fail(f"{path}.{key}", f"expected one of {', '.join(METALS)}, got "
                                          f"{_short(metal)}")
            params[key] = metal
        else:
            params[key] = _number(ctx, value[key], f"{path}.{key}", lo=bounds[0], hi=bounds[1],
                                  unit=unit)
    if kind == "roughconductor":
        given = [k for k in ("eta", "k") if k in params]
        if "metal" in params and given:
            ctx.fail(f"{path}.{given[0]}", "not allowed together with 'metal'; expected a named "
                                           "metal or both eta and k")
        if len(given) == 1:
            missing = "k" if given == ["eta"] else "eta"
            ctx.fail(f"{path}.{missing}", f"missing; expected both eta and k (or a named metal), "
                                          f"got only {given[0]}")
        if not given and "metal" not in params:
            params["metal"] = "Al"
    if "texture" in obj and kind != "diffuse":
        ctx.fail(path.rsplit(".", 1)[0] + ".texture",
                 f"not allowed with material {kind}; expected a texture on a diffuse object only")
    if kind == "diffuse":
        if "albedo" in params and "albedo" in obj:
            ctx.fail(f"{path}.albedo", "given twice (also the object's albedo); expected one "
                                       "albedo")
        return None, params.get("albedo")
    if "albedo" in obj:
        ctx.fail(path.rsplit(".", 1)[0] + ".albedo",
                 f"not used by material {kind}; expected its own keys "
                 f"({', '.join(spec)}) inside 'material'")
    return Material(kind, tuple(params.items())), None


# ---------------------------------------------------------------- motion


def _motion_spec(ctx: _Ctx, value, path: str, has_pose: bool):
    """('poses', [4x4, ...]) or ('steps', translate (3,), rotation 3x3) from a motion mapping."""
    mo = _mapping(ctx, value, path, MOTION_KEYS)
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
                                      f"got {_short(poses)}")
        return "poses", [_pose(ctx, q, f"{path}.poses[{i}]") for i, q in enumerate(poses)]
    d = np.zeros(3)
    r = np.eye(3)
    if "translate_per_frame" in mo:
        d = _vector(ctx, mo["translate_per_frame"], f"{path}.translate_per_frame", 3,
                    unit="metres per frame")
    if "rotate_per_frame_deg" in mo:
        r = euler_xyz_deg(_vector(ctx, mo["rotate_per_frame_deg"],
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
    ctx = _Ctx(source, Path(base_dir) if base_dir is not None else Path.cwd())
    top = _mapping(ctx, spec, "", TOP_KEYS, ("objects",))
    if frames is not None:
        if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= MAX_FRAMES:
            raise SceneFileError(f"frames override: expected an integer in 1..{MAX_FRAMES}, "
                                 f"got {_short(frames)}")
        top = {**top, "frames": frames}
    name = _string(ctx, top["name"], "name") if "name" in top else default_name
    if "description" in top:
        _string(ctx, top["description"], "description")
    objs = top["objects"]
    if not isinstance(objs, list) or not objs:
        ctx.fail("objects", f"expected a non-empty list of objects, got {_short(objs)}")
    file_frames = _integer(ctx, top["frames"], "frames", 1, MAX_FRAMES) if "frames" in top \
        else None
    frames = file_frames

    parsed = []
    names: set[str] = set()
    kept = 0.0  # bytes of the meshes, textures and poses built so far
    for i, obj in enumerate(objs):
        path = f"objects[{i}]"
        obj = _mapping(ctx, obj, path, OBJECT_KEYS)
        kind, mesh = _shape(ctx, obj, path)
        oname = _string(ctx, obj["name"], f"{path}.name") if "name" in obj else f"{kind}{i}"
        if not _NAME_RE.match(oname):
            ctx.fail(f"{path}.name", f"expected letters, digits, '-', '_' or '.', "
                                     f"got {_short(oname)}")
        if oname in names:
            ctx.fail(f"{path}.name", f"expected a unique object name, {oname!r} is used twice")
        names.add(oname)
        albedo = _number(ctx, obj.get("albedo", DEFAULT_ALBEDO), f"{path}.albedo", lo=0.0, hi=1.0)
        material = None
        if "material" in obj:
            material, matte_albedo = _material(ctx, obj["material"], f"{path}.material", obj)
            albedo = 0.0 if material is not None else (
                albedo if matte_albedo is None else matte_albedo)
        texture = uv = None
        if "texture" in obj:
            texture = _texture(ctx, obj["texture"], f"{path}.texture", kept)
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
        _check_scene_memory(ctx, path, kept, f"the meshes and textures of objects[0..{i}]",
                            _FEWER_OBJECTS)

    if frames is None:
        frames = DEFAULT_MOVING_FRAMES if any(p[7] is not None for p in parsed) else 1
    objects = []
    for path, oname, mesh, pose0, albedo, uv, texture, motion, material in parsed:
        if motion is not None:
            kept += 128 * frames  # a 4x4 float64 pose per frame
            _check_scene_memory(ctx, path, kept, f"the meshes, textures and {frames} poses "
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


class _UniqueKeyLoader(yaml.SafeLoader):
    """yaml.SafeLoader (what yaml.safe_load uses) that rejects duplicate mapping keys."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if isinstance(key, str):
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key!r}", key_node.start_mark)
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


def _count_text(n: int) -> str:
    return str(n) if n < 10**12 else f"about 10^{len(str(n)) - 1}"


def _check_aliases(root: yaml.Node, source: str) -> None:
    """Refuse (SceneFileError) a composed document whose aliases repeat more than
    MAX_ALIAS_NODES nodes in all, or refer to a node that contains them.

    An alias is the very node its anchor names, so the document is a graph; this counts the
    nodes of the tree it expands to (one pass over the distinct nodes, nothing expanded).
    """
    size: dict[int, int] = {}
    uses: dict[int, int] = {}
    nodes: dict[int, yaml.Node] = {}
    stack = [(root, False)]
    while stack:  # iterative post-order: children's sizes before their parent's
        node, done = stack.pop()
        key = id(node)
        if done:
            size[key] = 1 + sum(size[id(c)] for c in _children(node))
            continue
        uses[key] = uses.get(key, 0) + 1
        if key in size:
            continue
        if key in nodes:  # seen, size not known yet: it is its own ancestor
            mark = node.start_mark
            raise SceneFileError(f"{source}: the YAML anchor at line {mark.line + 1}, column "
                                 f"{mark.column + 1} is used inside itself (a recursive "
                                 "value); expected a scene without recursive aliases")
        nodes[key] = node
        stack.append((node, True))
        stack.extend((c, False) for c in reversed(_children(node)))
    extra = size[id(root)] - len(size)
    if extra > MAX_ALIAS_NODES:
        worst = max((k for k in size if uses[k] > 1), key=lambda k: size[k] * (uses[k] - 1))
        mark = nodes[worst].start_mark
        raise SceneFileError(
            f"{source}: YAML aliases repeat {_count_text(extra)} nodes (the anchor at line "
            f"{mark.line + 1}, column {mark.column + 1} alone {_count_text(size[worst])}), more "
            f"than the {MAX_ALIAS_NODES} allowed (an alias bomb?); expected the repeated values "
            "written out or fewer nested aliases")


def _children(node: yaml.Node) -> list:
    if isinstance(node, yaml.SequenceNode):
        return node.value
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def parse_yaml(text: str, source: str):
    """Parse YAML text with the safe loader; SceneFileError (one line) on a syntax error, on
    nesting too deep to parse, and on aliases that repeat more than MAX_ALIAS_NODES nodes."""
    loader = _UniqueKeyLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_aliases(node, source)
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise SceneFileError(" ".join(
            f"{source}: invalid YAML{where}: {problem}; expected valid YAML".split())
        ) from None
    except RecursionError:
        raise SceneFileError(f"{source}: YAML nested too deeply to parse; expected a scene "
                             "file nested a few levels deep") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        if isinstance(exc, SceneFileError):
            raise
        first = (str(exc).splitlines() or [""])[0][:120]
        raise SceneFileError(f"{source}: invalid YAML value: {first}; expected numbers and "
                             "strings of ordinary size") from None
    finally:
        loader.dispose()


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
    return scene_from_spec(parse_yaml(text, source), source=source,
                           base_dir=p.resolve().parent, default_name=p.stem, frames=frames)
