"""Built-in scenes as small builder functions returning scene-file mappings.

Each builder returns the same mapping a YAML scene file holds (so every built-in goes through
the one validating loader, and ``yaml.safe_dump(builtin_spec(name))`` is a valid scene file).
All scenes sit in the left camera's OpenCV frame (x right, y down, z forward, metres) of the
default rig, between z = 1.0 and 3.0 m, in view of both cameras. Textureless (uniform albedo)
except ``wall-textured``; matte except ``materials`` (which needs ``transport='path'``).
Large planes are placed off-centre so that no triangle diagonal runs through either optical
axis (Mitsuba issue 1149: rays exactly on a shared edge can leak).
"""

from __future__ import annotations

import math

WALL_ALBEDO = 0.8
DARK = 0.12  # dark objects: the projected pattern fades on them


def _plane(name, size, translation, rotation_deg=(0, 0, 0), albedo=WALL_ALBEDO, **extra):
    return {"name": name, "plane": {"size": list(size)}, "albedo": albedo,
            "pose": {"translation": list(translation), "rotation_deg": list(rotation_deg)},
            **extra}


def _back_wall(z: float, albedo: float = WALL_ALBEDO) -> dict:
    """Fronto-parallel wall at depth z overfilling both views (4.5 m x 3.5 m, off-centre)."""
    return _plane("back-wall", (4.5, 3.5), (0.137, 0.071, z), albedo=albedo)


def _cable(name, radius, length, centre, yaw_deg, albedo) -> dict:
    """Cylinder lying on a horizontal surface: axis in the x-z plane, ``yaw_deg`` from +x."""
    return {"name": name, "cylinder": {"radius": radius, "height": length, "segments": 24},
            "albedo": albedo,
            "pose": {"translation": list(centre), "rotation_deg": [0, 90 + yaw_deg, 0]}}


def wall() -> dict:
    """Fronto-parallel wall exactly at z = 1.5 m filling both views (analytic checks)."""
    return {"name": "wall",
            "description": "fronto-parallel wall exactly at z = 1.5 m filling both views",
            "objects": [{"name": "wall", "plane": {"size": [4.0, 3.0]}, "albedo": WALL_ALBEDO,
                         "pose": {"translation": [0.137, 0.071, 1.5]}}]}


def wall_textured() -> dict:
    """The ``wall`` with a seeded multi-scale noise albedo texture (passive-stereo labs)."""
    spec = wall()
    spec["name"] = "wall-textured"
    spec["description"] = "the wall at z = 1.5 m with a noise albedo texture (passive stereo)"
    spec["objects"][0]["texture"] = {"type": "noise", "scale": 160, "seed": 0,
                                     "contrast": 0.8, "resolution": [1024, 768]}
    return spec


def slanted() -> dict:
    """Corridor: a side wall facing +x, a floor, a tilted dark board, a back wall at 2.8 m."""
    # side wall from (x, z) = (-0.95, 1.05) to (-0.30, 2.75): local +x maps to that direction
    x0, z0, x1, z1 = -0.95, 1.05, -0.30, 2.75
    length = math.hypot(x1 - x0, z1 - z0)
    yaw = math.degrees(math.atan2(-(z1 - z0), x1 - x0))  # about y; normal ~(+0.93, 0, -0.36)
    return {"name": "slanted",
            "description": "side wall facing +x, floor, tilted dark board, back wall at 2.8 m",
            "objects": [
                _back_wall(2.8),
                _plane("side-wall", (length, 2.4), ((x0 + x1) / 2, 0.03, (z0 + z1) / 2),
                       (0, round(yaw, 6), 0), albedo=0.7),
                # floor 0.5 m below the cameras, facing up (-y): rotate the -z normal by -90 about x
                _plane("floor", (2.6, 1.8), (0.113, 0.5, 1.9), (-90, 0, 0), albedo=0.5),
                _plane("tilted-board", (0.6, 0.5), (0.32, -0.06, 1.75), (25, 35, 0),
                       albedo=0.15),
            ]}


def _table_objects() -> list[dict]:
    top = 0.30  # table-top height (y down: 0.30 m below the optical axis)
    return [
        _back_wall(2.8),
        {"name": "table-top", "box": {"size": [1.3, 0.04, 1.2]}, "albedo": 0.6,
         "pose": {"translation": [0.05, top + 0.02, 1.7]}},
        {"name": "box-white", "box": {"size": [0.20, 0.15, 0.15]}, "albedo": 0.85,
         "pose": {"translation": [-0.28, top - 0.075, 1.6], "rotation_deg": [0, 20, 0]}},
        {"name": "box-dark", "box": {"size": [0.12, 0.10, 0.12]}, "albedo": DARK,
         "pose": {"translation": [0.28, top - 0.05, 1.95], "rotation_deg": [0, -15, 0]}},
        {"name": "sphere", "sphere": {"radius": 0.08, "subdivisions": 4}, "albedo": 0.7,
         "pose": {"translation": [0.03, top - 0.08, 1.42]}},
        _cable("cable-dark", 0.006, 0.6, (0.0, top - 0.006, 1.28), 0, 0.15),
        _cable("cable-white", 0.008, 0.5, (0.12, top - 0.008, 1.75), 35, 0.8),
        _cable("cable-thin", 0.005, 0.5, (-0.05, top - 0.005, 2.12), -20, 0.1),
    ]


def table() -> dict:
    """Table top 0.3 m below the axis with boxes, a sphere, cables; back wall at 2.8 m."""
    return {"name": "table",
            "description": "table top with boxes, a sphere and 1-1.6 cm cables; wall at 2.8 m",
            "objects": _table_objects()}


def table_moving() -> dict:
    """``table`` with the white box sliding 8 mm/frame along +x and turning 2 deg/frame."""
    objects = _table_objects()
    for o in objects:
        if o["name"] == "box-white":
            o["motion"] = {"translate_per_frame": [0.008, 0.0, 0.0],
                           "rotate_per_frame_deg": [0.0, 2.0, 0.0]}
    return {"name": "table-moving",
            "description": "table with the white box sliding 8 mm and turning 2 deg per frame",
            "frames": 10, "objects": objects}


def _hand_objects(z: float = 1.2, albedo: float = 0.55) -> list[dict]:
    palm_top = 0.015
    objs = [
        _back_wall(1.8),
        {"name": "palm", "box": {"size": [0.11, 0.09, 0.025]}, "albedo": albedo,
         "pose": {"translation": [0.0, palm_top + 0.045, z]}},
        {"name": "wrist", "cylinder": {"radius": 0.025, "height": 0.2, "segments": 32},
         "albedo": albedo,
         "pose": {"translation": [0.0, palm_top + 0.09 + 0.1, z + 0.005],
                  "rotation_deg": [90, 0, 0]}},
    ]
    # four fingers 1.8 cm thick, 3 cm apart (1.2 cm gaps), slightly spread and at varied depth
    for i, (x, length, spread, dz) in enumerate([(-0.045, 0.075, -6, 0.01), (-0.015, 0.085, -2, 0),
                                                 (0.015, 0.08, 2, -0.01), (0.045, 0.065, 6, 0.02)]):
        a = math.radians(spread)
        cx = x + math.sin(a) * length / 2
        cy = palm_top - math.cos(a) * length / 2 + 0.005
        objs.append({"name": f"finger-{i + 1}",
                     "cylinder": {"radius": 0.009, "height": length, "segments": 24},
                     "albedo": albedo,
                     "pose": {"translation": [round(cx, 6), round(cy, 6), z + dz],
                              "rotation_deg": [90, 0, spread]}})
    objs.append({"name": "thumb", "cylinder": {"radius": 0.01, "height": 0.06, "segments": 24},
                 "albedo": albedo,
                 "pose": {"translation": [-0.075, 0.035, z - 0.01], "rotation_deg": [90, 0, -50]}})
    return objs


def hand() -> dict:
    """Palm, wrist and 1.8-2 cm finger cylinders 3 cm apart at ~1.2 m; wall at 1.8 m."""
    return {"name": "hand",
            "description": "palm box and 1.8-2 cm finger cylinders at 1.2 m before a 1.8 m wall",
            "objects": _hand_objects()}


def hand_moving() -> dict:
    """``hand`` with the whole hand moving 5 mm/frame along +x and 3 mm/frame towards the wall."""
    objects = _hand_objects()
    for o in objects[1:]:
        o["motion"] = {"translate_per_frame": [0.005, 0.0, 0.003]}
    return {"name": "hand-moving",
            "description": "hand moving 5 mm right and 3 mm away per frame",
            "frames": 10, "objects": objects}


CORNER_X, CORNER_Z = 0.0503, 1.8  # the corner line: on the projector axis, a hair off-centre


def _corner_walls(albedo: float = WALL_ALBEDO, x: float = CORNER_X, z: float = CORNER_Z,
                  width: float = 1.13, height: float = 2.4) -> list[dict]:
    """Two walls of ``width`` x ``height`` m meeting at 90 degrees in a vertical line at
    (x, z), concave towards the cameras, each at 45 degrees to the view axis (the bisector is
    the projector's axis, so both walls get the same light at the corner line); their near
    ends at z - width / sqrt(2) (1.0 m for the defaults), beyond both views' edges. Each runs
    2 mm past the line, behind the other wall, so that no ray slips through the seam."""
    over = 0.002
    h = math.sqrt(0.5)
    reach = h * (width - over) / 2  # centre offset from the line, along x and along z
    size = [width + over, height]
    return [_plane("wall-left", size, (round(x - reach, 9), 0.031, round(z - reach, 9)),
                   (0, -45, 0), albedo=albedo),
            _plane("wall-right", size, (round(x + reach, 9), 0.031, round(z - reach, 9)),
                   (0, 45, 0), albedo=albedo)]


def corner() -> dict:
    """Two albedo-0.8 walls meeting at 90 degrees 1.8 m away, concave (interreflections)."""
    return {"name": "corner",
            "description": "two albedo-0.8 walls meeting at 90 degrees at 1.8 m, concave "
                           "towards the cameras (interreflections)",
            "objects": _corner_walls()}


def materials() -> dict:
    """A matte box, a glossy plastic sphere, a brushed-metal cylinder (rough aluminium, GGX
    alpha 0.2, isotropic: the primitives have no brushing direction) and a glass cube on a
    table in front of a corner (needs the ``path`` transport)."""
    top = 0.25  # table-top height, y down
    return {"name": "materials",
            "description": "matte box, glossy plastic sphere, rough aluminium cylinder and "
                           "glass cube on a table before a corner (path transport)",
            "objects": [
                *_corner_walls(x=CORNER_X, z=2.3, width=1.8, height=2.6),
                {"name": "table-top", "box": {"size": [1.0, 0.04, 0.6]}, "albedo": 0.6,
                 "pose": {"translation": [0.05, top + 0.02, 1.5]}},
                {"name": "matte-box", "box": {"size": [0.14, 0.14, 0.14]}, "albedo": 0.7,
                 "pose": {"translation": [-0.33, top - 0.07, 1.5],
                          "rotation_deg": [0, 25, 0]}},
                {"name": "plastic-sphere", "sphere": {"radius": 0.08, "subdivisions": 4},
                 "material": {"type": "roughplastic", "albedo": 0.35, "specular": 1.0,
                              "roughness": 0.05, "ior": 1.49},
                 "pose": {"translation": [-0.1, top - 0.08, 1.4]}},
                {"name": "metal-cylinder",
                 "cylinder": {"radius": 0.06, "height": 0.2, "segments": 48},
                 "material": {"type": "roughconductor", "metal": "Al", "roughness": 0.2},
                 "pose": {"translation": [0.14, top - 0.1, 1.45],
                          "rotation_deg": [90, 0, 0]}},
                {"name": "glass-cube", "box": {"size": [0.12, 0.12, 0.12]},
                 "material": {"type": "dielectric", "ior": 1.5},
                 "pose": {"translation": [0.38, top - 0.06, 1.5],
                          "rotation_deg": [0, -20, 0]}},
            ]}


BUILDERS = {
    "wall": wall,
    "slanted": slanted,
    "table": table,
    "hand": hand,
    "table-moving": table_moving,
    "hand-moving": hand_moving,
    "wall-textured": wall_textured,
    "corner": corner,
    "materials": materials,
}


def builtin_names() -> tuple[str, ...]:
    """Names of the built-in scenes."""
    return tuple(BUILDERS)


def builtin_spec(name: str) -> dict:
    """The scene-file mapping of built-in ``name`` (a fresh copy each call)."""
    if name not in BUILDERS:
        raise ValueError(f"unknown built-in scene {name!r}; expected one of "
                         f"{', '.join(BUILDERS)}")
    return BUILDERS[name]()


def describe() -> dict[str, str]:
    """{name: one-line description} of the built-in scenes."""
    return {name: build()["description"] for name, build in BUILDERS.items()}
