"""Scenes: primitives, built-in scenes, the YAML scene-file format and its error messages."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
import tracemalloc

import numpy as np
import pytest
import trimesh
import yaml

import scenes
from scenes import primitives

# default rig (docs/rig.md): 640 x 480, f = 600, c = (319.5, 239.5), B = 0.10 m
W, H, F, CX, CY = 640, 480, 600.0, 319.5, 239.5
CAMERA_X = (0.0, 0.10)


# ---------------------------------------------------------------- independent references


def signed_volume(v, f):
    t = np.asarray(v, dtype=np.float64)[f]
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0)


def area(v, f):
    t = np.asarray(v, dtype=np.float64)[f]
    return float(0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum())


def is_closed_oriented(f):
    """Every directed edge appears once and its reverse once: watertight, consistently wound."""
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    fwd = {tuple(x) for x in e.tolist()}
    return len(fwd) == len(e) and all((b, a) in fwd for a, b in fwd)


def cross2(a, b):
    return a[0] * b[1] - a[1] * b[0]


def pose_matrix(translation, rotation=None):
    m = np.eye(4)
    if rotation is not None:
        m[:3, :3] = rotation
    m[:3, 3] = translation
    return m


def apply(m, v):
    return v @ m[:3, :3].T + m[:3, 3]


def in_view(points, cam_x):
    z = points[:, 2]
    u = F * (points[:, 0] - cam_x) / z + CX
    v = F * points[:, 1] / z + CY
    return (z > 0) & (u >= -0.5) & (u <= W - 0.5) & (v >= -0.5) & (v <= H - 0.5)


def surface_samples(v, f, n=64, seed=0):
    rng = np.random.default_rng(seed)
    b = rng.dirichlet((1, 1, 1), size=n)
    t = v[f]  # (F, 3, 3)
    return np.einsum("kj,fjd->fkd", b, t).reshape(-1, 3)


def write(tmp_path, text, name="scene.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


# ---------------------------------------------------------------- primitives


def test_box_area_volume_exact_and_outward():
    m = primitives.box([0.3, 0.2, 0.1])
    assert m.vertices.dtype == np.float64 and m.faces.dtype == np.int64
    assert area(m.vertices, m.faces) == pytest.approx(2 * (0.06 + 0.02 + 0.03), rel=1e-12)
    assert signed_volume(m.vertices, m.faces) == pytest.approx(0.006, rel=1e-12)
    assert is_closed_oriented(m.faces)


def test_sphere_on_surface_and_within_tessellation_tolerance():
    r = 0.07
    m = primitives.sphere(r, subdivisions=3)
    np.testing.assert_allclose(np.linalg.norm(m.vertices, axis=1), r, rtol=1e-12)
    # inscribed polyhedron: a little below the analytic values, converging with subdivisions
    a, vol = area(m.vertices, m.faces), signed_volume(m.vertices, m.faces)
    assert 0.99 * 4 * math.pi * r**2 < a < 4 * math.pi * r**2
    assert 0.985 * 4 / 3 * math.pi * r**3 < vol < 4 / 3 * math.pi * r**3
    assert is_closed_oriented(m.faces)
    fine = primitives.sphere(r, subdivisions=4)
    assert signed_volume(fine.vertices, fine.faces) > vol


def test_cylinder_is_exact_prism():
    r, h, n = 0.01, 0.5, 24
    m = primitives.cylinder(r, h, n)
    polygon = 0.5 * n * r**2 * math.sin(2 * math.pi / n)
    side = n * 2 * r * math.sin(math.pi / n) * h
    assert signed_volume(m.vertices, m.faces) == pytest.approx(polygon * h, rel=1e-9)
    assert area(m.vertices, m.faces) == pytest.approx(2 * polygon + side, rel=1e-9)
    np.testing.assert_allclose(np.ptp(m.vertices[:, 2]), h)
    assert is_closed_oriented(m.faces)


def test_plane_faces_minus_z_with_uv():
    m = primitives.plane(0.4, 0.3)
    t = m.vertices[m.faces]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    assert np.all(n[:, 2] < 0) and np.allclose(n[:, :2], 0)
    assert area(m.vertices, m.faces) == pytest.approx(0.12)
    np.testing.assert_allclose(m.uv, (m.vertices[:, :2] - [-0.2, -0.15]) / [0.4, 0.3])


@pytest.mark.parametrize("bad", [lambda: primitives.box([1, 0, 1]),
                                 lambda: primitives.sphere(-1.0),
                                 lambda: primitives.cylinder(0.1, 0.1, 2),
                                 lambda: primitives.plane(float("nan"), 1.0)])
def test_primitive_bad_parameters(bad):
    with pytest.raises(ValueError):
        bad()


@pytest.mark.parametrize("suffix", ["ply", "obj", "stl"])
def test_load_mesh_file_roundtrip(tmp_path, suffix):
    ref = trimesh.creation.box(extents=[0.2, 0.1, 0.05])
    ref.apply_translation([0.01, 0.02, 0.03])
    p = tmp_path / f"box.{suffix}"
    ref.export(p)
    m = primitives.load_mesh(p)
    assert m.vertices.dtype == np.float64 and m.faces.dtype == np.int64
    np.testing.assert_allclose(m.vertices.min(0), ref.bounds[0], atol=1e-6)
    np.testing.assert_allclose(m.vertices.max(0), ref.bounds[1], atol=1e-6)
    assert signed_volume(m.vertices, m.faces) == pytest.approx(0.001, rel=1e-5)
    scaled = primitives.load_mesh(p, scale=10.0)
    assert signed_volume(scaled.vertices, scaled.faces) == pytest.approx(1.0, rel=1e-5)


def test_load_mesh_flips_inward_closed_mesh(tmp_path):
    ref = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
    inward = trimesh.Trimesh(ref.vertices, ref.faces[:, ::-1], process=False)
    assert signed_volume(inward.vertices, inward.faces) < 0
    p = tmp_path / "inward.ply"
    inward.export(p)
    m = primitives.load_mesh(p)
    assert signed_volume(m.vertices, m.faces) == pytest.approx(ref.volume, rel=1e-6)


def test_procedural_textures():
    a = primitives.procedural_texture("noise", scale=16, seed=3, contrast=0.6, resolution=64)
    b = primitives.procedural_texture("noise", scale=16, seed=3, contrast=0.6, resolution=64)
    c = primitives.procedural_texture("noise", scale=16, seed=4, contrast=0.6, resolution=64)
    assert a.dtype == np.float32 and a.shape == (64, 64)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.min() == pytest.approx(0.4) and a.max() == pytest.approx(1.0)
    chk = primitives.procedural_texture("checker", scale=4, contrast=1.0, resolution=[64, 32])
    assert chk.shape == (32, 64)
    ref = ((np.arange(64)[None, :] // 16 + np.arange(32)[:, None] // 16) % 2).astype(np.float32)
    np.testing.assert_array_equal(chk, ref)


# ---------------------------------------------------------------- built-in scenes


def test_builtin_names():
    names = scenes.builtin_names()
    assert {"wall", "slanted", "table", "hand"} <= set(names)
    assert any(scenes.load_scene(n).is_dynamic for n in names)
    assert set(scenes.describe()) == set(names)


def test_wall_depth_and_coverage():
    s = scenes.load_scene("wall")
    assert s.n_frames == 1 and len(s.objects) == 1
    o = s.objects[0]
    assert np.all(o.vertices[:, 2] == 1.5)
    t = o.vertices[o.faces]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    assert np.all(n[:, 2] < 0)
    z = 1.5
    for cam_x in CAMERA_X:
        for u in (-0.5, W - 0.5):
            for v in (-0.5, H - 0.5):
                x, y = cam_x + (u - CX) / F * z, (v - CY) / F * z
                inside = False
                for tri in t[:, :, :2]:
                    d = [cross2(tri[(k + 1) % 3] - tri[k], [x, y] - tri[k]) for k in range(3)]
                    inside |= bool(all(e >= 0 for e in d) or all(e <= 0 for e in d))
                assert inside, (cam_x, u, v)
    # no triangle edge passes within 2 px of either optical axis (Mitsuba issue 1149)
    for cam_x in CAMERA_X:
        p = np.array([cam_x, 0.0])
        for tri in t[:, :, :2]:
            for k in range(3):
                a, b = tri[k], tri[(k + 1) % 3]
                dist = abs(cross2(b - a, p - a)) / np.linalg.norm(b - a)
                assert dist * F / z > 2.0


@pytest.mark.parametrize("name", list(scenes.builtin_names())
                         + [pytest.param(str(p), id=p.name)
                            for p in sorted(scenes.DATA_DIR.glob("*.yaml"))])
def test_scenes_in_range_and_visible_to_both_cameras(name):
    s = scenes.load_scene(name)
    for o in s.objects:
        assert o.vertices.dtype == np.float64 and o.faces.dtype == np.int64
        for k in range(s.n_frames):
            v = o.vertices_at(k)
            assert v[:, 2].min() >= 1.0 - 1e-9 and v[:, 2].max() <= 3.0 + 1e-9, o.name
        pts = surface_samples(o.vertices, o.faces)
        assert np.any(in_view(pts, CAMERA_X[0]) & in_view(pts, CAMERA_X[1])), o.name
        if o.texture is not None:
            assert o.uv.shape == (len(o.vertices), 2) and o.texture.dtype == np.float32


def test_table_has_dark_objects_thin_cables_and_far_wall():
    s = scenes.load_scene("table")
    assert sum(o.albedo <= 0.2 for o in s.objects) >= 2
    assert max(o.vertices[:, 2].min() for o in s.objects) >= 2.5  # a surface beyond 2.5 m
    cables = [o for o in s.objects if "cable" in o.name]
    assert cables
    for o in cables:
        extent = np.sort(np.ptp(o.vertices, axis=0))
        assert 0.009 <= extent[0] <= 0.021  # 1-2 cm thick


def test_slanted_has_sideways_wall():
    s = scenes.load_scene("slanted")
    normals = []
    for o in s.objects:
        t = o.vertices[o.faces]
        n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]).sum(0)
        normals.append(n / np.linalg.norm(n))
    normals = np.array(normals)
    assert np.any(np.abs(normals[:, 0]) > 0.8)  # facing sideways
    assert np.any(np.abs(normals[:, 1]) > 0.8)  # floor


def test_table_moving_moves_only_the_box():
    s = scenes.load_scene("table-moving")
    assert s.is_dynamic and s.n_frames == 10
    moving = [o for o in s.objects if o.motion]
    assert [o.name for o in moving] == ["box-white"]
    box = moving[0]
    c0 = box.vertices.mean(0)
    for k in range(s.n_frames):
        vk = box.vertices_at(k)
        np.testing.assert_allclose(vk.mean(0), c0 + [0.008 * k, 0, 0], atol=1e-12)
        ry = trimesh.transformations.rotation_matrix(math.radians(2 * k), [0, 1, 0])[:3, :3]
        np.testing.assert_allclose(vk - vk.mean(0), (box.vertices - c0) @ ry.T, atol=1e-12)
    for o in s.objects:
        if o is not box:
            np.testing.assert_array_equal(o.vertices_at(9), o.vertices)
    static = scenes.load_scene("table")
    assert [o.name for o in static.objects] == [o.name for o in s.objects]


def test_frames_override():
    s = scenes.load_scene("table-moving", frames=3)
    assert s.n_frames == 3
    assert all(len(o.motion) in (0, 3) for o in s.objects)
    assert scenes.load_scene("wall", frames=5).n_frames == 5
    with pytest.raises(ValueError, match="frames"):
        scenes.load_scene("wall", frames=0)
    with pytest.raises(ValueError, match=r"motion\.poses"):
        scenes.load_scene(scenes.DATA_DIR / "moving-object.yaml", frames=2)


def test_file_motion_steps_and_poses(tmp_path):
    p = write(tmp_path, """
frames: 4
objects:
  - {name: bg, plane: {size: [4, 3]}, pose: {translation: [0.1, 0.1, 2.0]}}
  - name: ball
    sphere: {radius: 0.05, subdivisions: 1}
    pose: {translation: [0, 0, 1.5]}
    motion: {translate_per_frame: [0.01, -0.002, 0.005]}
  - name: cube
    box: {size: [0.1, 0.1, 0.1]}
    motion:
      poses:
        - {translation: [0.2, 0, 1.5]}
        - {translation: [0.21, 0, 1.5]}
        - {translation: [0.22, 0, 1.5], rotation_deg: [0, 10, 0]}
        - {translation: [0.25, 0, 1.4]}
""")
    s = scenes.load_scene(p)
    bg, ball, cube = s.objects
    assert s.n_frames == 4 and bg.motion == ()
    for k in range(4):
        np.testing.assert_allclose(ball.vertices_at(k) - ball.vertices,
                                   np.broadcast_to([0.01 * k, -0.002 * k, 0.005 * k], (42, 3)),
                                   atol=1e-12)
    np.testing.assert_allclose(cube.vertices.mean(0), [0.2, 0, 1.5], atol=1e-12)
    np.testing.assert_allclose(cube.vertices_at(3).mean(0), [0.25, 0, 1.4], atol=1e-12)
    ry = trimesh.transformations.rotation_matrix(math.radians(10), [0, 1, 0])[:3, :3]
    local = primitives.box([0.1, 0.1, 0.1]).vertices
    np.testing.assert_allclose(cube.vertices_at(2), local @ ry.T + [0.22, 0, 1.5], atol=1e-12)


# ---------------------------------------------------------------- scene files


def test_scene_file_roundtrip_matches_hand_built(tmp_path):
    trimesh.creation.box(extents=[0.1, 0.2, 0.3]).export(tmp_path / "part.stl")
    rigid = trimesh.transformations.rotation_matrix(0.3, [0, 0, 1])
    rigid[:3, 3] = [0.1, 0.2, 2.0]
    spec = {"name": "rt", "objects": [
        {"name": "bg", "plane": {"size": [3.0, 2.0]}, "albedo": 0.5,
         "pose": {"translation": [0.1, 0.0, 2.5]}},
        {"name": "b", "box": {"size": [0.2, 0.1, 0.3]}, "albedo": 0.25,
         "pose": {"translation": [0.1, -0.2, 1.4], "rotation_deg": [10, 20, 30]}},
        {"name": "s", "sphere": {"radius": 0.05, "subdivisions": 2},
         "pose": {"translation": [0, 0, 1.2], "axis": [1, 1, 0], "angle_deg": 40}},
        {"name": "c", "cylinder": {"radius": 0.01, "height": 0.3, "segments": 16},
         "pose": {"matrix": rigid.tolist()}},
        {"name": "m", "mesh": {"path": "part.stl", "scale": 2.0}, "albedo": 0.9,
         "pose": {"translation": [-0.3, 0.0, 1.8]}},
    ]}
    p = tmp_path / "rt.yaml"
    p.write_text(yaml.safe_dump(spec))
    s = scenes.load_scene(p)
    tt = trimesh.transformations
    euler = tt.euler_matrix(*np.radians([10, 20, 30]), axes="sxyz")
    euler[:3, 3] = [0.1, -0.2, 1.4]
    aa = tt.rotation_matrix(math.radians(40), [1, 1, 0])
    aa[:3, 3] = [0, 0, 1.2]
    part = trimesh.load(tmp_path / "part.stl", force="mesh")
    expected = [
        ("bg", 0.5, primitives.plane(3.0, 2.0), pose_matrix([0.1, 0.0, 2.5])),
        ("b", 0.25, primitives.box([0.2, 0.1, 0.3]), euler),
        ("s", 0.8, primitives.sphere(0.05, 2), aa),
        ("c", 0.8, primitives.cylinder(0.01, 0.3, 16), rigid),
        ("m", 0.9, None, pose_matrix([-0.3, 0.0, 1.8])),
    ]
    assert s.name == "rt" and s.n_frames == 1 and not s.is_dynamic
    for o, (name, albedo, mesh, m) in zip(s.objects, expected, strict=True):
        assert o.name == name and o.albedo == albedo and o.motion == ()
        if mesh is None:
            np.testing.assert_allclose(o.vertices.min(0), 2 * part.bounds[0] + m[:3, 3])
            np.testing.assert_allclose(o.vertices.max(0), 2 * part.bounds[1] + m[:3, 3])
            assert signed_volume(o.vertices, o.faces) == pytest.approx(8 * 0.006, rel=1e-6)
        else:
            np.testing.assert_allclose(o.vertices, apply(m, mesh.vertices), atol=1e-12)
            np.testing.assert_array_equal(o.faces, mesh.faces)


def test_builtin_spec_dumps_to_equivalent_file(tmp_path):
    p = tmp_path / "table.yaml"
    p.write_text(yaml.safe_dump(scenes.builtin_spec("table-moving")))
    a, b = scenes.load_scene("table-moving"), scenes.load_scene(p)
    assert a.fingerprint() == b.fingerprint()


def test_fingerprint_deterministic_and_sensitive(tmp_path):
    assert scenes.load_scene("wall-textured").fingerprint() == \
        scenes.load_scene("wall-textured").fingerprint()
    base = "objects:\n  - {name: w, plane: {size: [4, 3]}, albedo: %s, %s}\n"
    fps = {}
    for key, (alb, extra) in {
        "a": ("0.8", "pose: {translation: [0, 0, 1.5]}"),
        "b": ("0.7", "pose: {translation: [0, 0, 1.5]}"),
        "c": ("0.8", "pose: {translation: [0, 0, 1.6]}"),
        "d": ("0.8", "pose: {translation: [0, 0, 1.5]}, texture: {type: noise, seed: 1}"),
        "e": ("0.8", "pose: {translation: [0, 0, 1.5]}, texture: {type: noise, seed: 2}"),
    }.items():
        p = write(tmp_path, base % (alb, extra), f"{key}.yaml")
        fps[key] = scenes.load_scene(p).fingerprint()
        assert scenes.load_scene(p).fingerprint() == fps[key]
    assert len(set(fps.values())) == len(fps)


def _ply(text):
    return "ply\nformat ascii 1.0\n" + text


BAD_PLY = {
    "flat.ply": _ply("element vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                     "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                     "0 0 0\n1 1 1\n2 2 2\n3 0 1 2\n"),
    "nan.ply": _ply("element vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                    "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                    "0 0 0\n1 0 nan\n0 1 0\n3 0 1 2\n"),
    "nofaces.ply": _ply("element vertex 3\nproperty float x\nproperty float y\n"
                        "property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n"),
}

WALL = "{name: w, plane: {size: [4, 3]}, pose: {translation: [0, 0, 1.5]}}"
BAD_FILES = [
    ("colour: red\nobjects: [@W]", "colour"),
    ("name: x\n", "objects"),
    ("objects: []", "objects"),
    ("objects: [{name: s, sphere: {radius: big}}]", "objects[0].sphere.radius"),
    ("objects: [@W, {name: s, sphere: {radius: -0.1}}]", "objects[1].sphere.radius"),
    ("objects: [{name: s, sphere: {radius: 1e-3}}]", "objects[0].sphere.radius"),
    ("objects: [{name: s, sphere: {radius: 0.1, segments: 8}}]", "objects[0].sphere.segments"),
    ("objects: [{name: s, sphere: {}}]", "objects[0].sphere.radius"),
    ("objects: [{name: s, sphere: {radius: 0.1}, colour: 1}]", "objects[0].colour"),
    ("objects: [{name: s, sphere: {radius: 0.1}, box: {size: [1, 1, 1]}}]", "objects[0]"),
    ("objects: [{name: s, albedo: 0.5}]", "objects[0]"),
    ("objects: [{name: s, sphere: {radius: 0.1}, albedo: 1.5}]", "objects[0].albedo"),
    ("objects: [{name: s, box: {size: [1, 1]}}]", "objects[0].box.size"),
    ("objects: [{name: s, box: {size: [1, 0, 1]}}]", "objects[0].box.size[1]"),
    ("frames: 0\nobjects: [@W]", "frames"),
    ("frames: '3'\nobjects: [@W]", "frames"),
    ("objects: [@W, @W]", "objects[1].name"),
    ("objects: [{name: m, mesh: {path: missing.ply}}]", "objects[0].mesh.path"),
    ("objects: [{name: m, mesh: {path: part.dae}}]", "objects[0].mesh.path"),
    ("objects: [{name: m, mesh: {path: flat.ply}}]", "objects[0].mesh.path"),
    ("objects: [{name: m, mesh: {path: nan.ply}}]", "objects[0].mesh.path"),
    ("objects: [{name: m, mesh: {path: nofaces.ply}}]", "objects[0].mesh.path"),
    ("objects: [{name: s, sphere: {radius: 0.1}, texture: {type: marble}}]",
     "objects[0].texture.type"),
    ("objects: [{name: s, sphere: {radius: 0.1}, texture: {type: noise, seed: 1.5}}]",
     "objects[0].texture.seed"),
    ("objects: [{name: s, sphere: {radius: 0.1}, pose: {translation: [0, 0]}}]",
     "objects[0].pose.translation"),
    ("objects: [{name: s, sphere: {radius: 0.1}, pose: {rotation_deg: [0, 0, 0], "
     "angle_deg: 3}}]", "objects[0].pose.angle_deg"),
    ("objects: [{name: s, sphere: {radius: 0.1}, pose: {matrix: [[2, 0, 0, 0], [0, 1, 0, 0], "
     "[0, 0, 1, 0], [0, 0, 0, 1]]}}]", "objects[0].pose.matrix"),
    ("objects: [{name: s, sphere: {radius: 0.1}, motion: {spin: 1}}]", "objects[0].motion.spin"),
    ("frames: 3\nobjects: [{name: s, sphere: {radius: 0.1}, motion: {poses: [{}, {}]}}]",
     "objects[0].motion.poses"),
    ("objects: [{name: s, sphere: {radius: 0.1}, pose: {}, motion: {poses: [{}]}}]",
     "objects[0].pose"),
    ("objects: [@W]\nobjects: [@W]", "duplicate key"),
    ("objects: [@W", "line"),
    ("- @W", "mapping"),
    ("", "empty"),
    ("objects: [{name: s, sphere: {radius: 0.1}, motion: {}}]", "objects[0].motion"),
    ("objects: [{name: 's p', sphere: {radius: 0.1}}]", "objects[0].name"),
]


@pytest.mark.parametrize(("text", "key"), BAD_FILES)
def test_bad_scene_file_names_file_and_key(tmp_path, text, key):
    for name, body in BAD_PLY.items():
        (tmp_path / name).write_text(body)
    p = write(tmp_path, text.replace("@W", WALL), "bad-scene.yaml")
    with pytest.raises(ValueError) as info:
        scenes.load_scene(p)
    msg = str(info.value)
    assert isinstance(info.value, scenes.SceneFileError)
    assert "bad-scene.yaml" in msg and key in msg and "\n" not in msg, msg
    assert "expected" in msg, msg


def test_unknown_name_and_missing_file(tmp_path):
    with pytest.raises(ValueError, match="wall"):
        scenes.load_scene("no-such-scene")
    with pytest.raises(ValueError, match="nothere.yaml"):
        scenes.load_scene(tmp_path / "nothere.yaml")


# ---------------------------------------------------------------- alias bombs and sizes


def _nine_level_bomb() -> str:
    """A flow list of nine anchors, each holding nine aliases of the one before: the last
    expands to 9**9 = 387 million strings."""
    levels = ["&l0 [" + ", ".join(["lol"] * 9) + "]"]
    levels += [f"&l{i} [" + ", ".join([f"*l{i - 1}"] * 9) + "]" for i in range(1, 9)]
    return "[" + ", ".join(levels) + "]"


ALIAS_BOMBS = {
    "description": f"description: {_nine_level_bomb()}\nobjects: [@W]",
    "name": f"name: {_nine_level_bomb()}\nobjects: [@W]",
    "plane.size": f"objects: [{{name: w, plane: {{size: {_nine_level_bomb()}}}}}]",
    "objects": f"objects: {_nine_level_bomb()}",
    "merge keys": "description: [&m0 {a: 1, b: 2, c: 3, d: 4, e: 5, f: 6, g: 7, h: 8, i: 9}, "
                  + ", ".join(f"&m{i} {{<<: [{', '.join([f'*m{i - 1}'] * 9)}]}}"
                              for i in range(1, 9)) + "]\nobjects: [@W]",
}

# load each file under a memory cap (the process's size now + 512 MiB): the old short_repr()
# ran repr() on the expanded value and took gigabytes
_LOAD_EACH = """
import json, resource, sys, time, tracemalloc
import scenes
size = int(open("/proc/self/statm").read().split()[0]) * resource.getpagesize()
resource.setrlimit(resource.RLIMIT_AS, (size + 2**29, resource.getrlimit(resource.RLIMIT_AS)[1]))
out = {}
for path in sys.argv[1:]:
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        scenes.load_scene(path)
        message = "accepted"
    except MemoryError:
        message = "MemoryError"
    except ValueError as exc:
        message = str(exc)
    out[path] = [time.perf_counter() - t0, tracemalloc.get_traced_memory()[1], message]
    tracemalloc.stop()
print(json.dumps(out))
"""


def test_alias_bombs_are_refused_at_once_in_little_memory(tmp_path):
    paths = [str(write(tmp_path, text.replace("@W", WALL), f"bomb-{i}.yaml"))
             for i, text in enumerate(ALIAS_BOMBS.values())]
    done = subprocess.run([sys.executable, "-c", _LOAD_EACH, *paths], capture_output=True,
                          text=True, timeout=30)
    assert done.returncode == 0, done.stderr[-2000:]
    results = json.loads(done.stdout)
    for field, path in zip(ALIAS_BOMBS, paths, strict=True):
        seconds, peak, message = results[path]
        assert "alias bomb" in message and path in message and "\n" not in message, \
            (field, message)
        assert peak < 20 * 2**20, (field, seconds, peak)  # refused before expanding


def test_small_aliases_are_fine_and_recursive_ones_refused(tmp_path):
    scene = scenes.load_scene(write(tmp_path, (
        "objects:\n"
        "  - {name: a, plane: {size: &s [1.0, 1.0]}, pose: &p {translation: [0, 0, 2]}}\n"
        "  - {name: b, plane: {size: *s}, pose: *p}\n")))
    assert [o.name for o in scene.objects] == ["a", "b"]
    np.testing.assert_array_equal(scene.objects[0].vertices, scene.objects[1].vertices)
    for text in ("description: &r [*r]\nobjects: [@W]", "objects: &r [{name: x, box: *r}]"):
        with pytest.raises(scenes.SceneFileError, match="used inside itself") as info:
            scenes.load_scene(write(tmp_path, text.replace("@W", WALL)))
        assert "line 1" in str(info.value)


def test_deep_nesting_and_huge_integers_are_one_line_errors(tmp_path):
    depth = sys.getrecursionlimit() // 2 + 100  # PyYAML composes recursively: 2 calls a level
    for text, needle in (("description: " + "[" * depth + "]" * depth, "nested too deeply"),
                         ("frames: " + "9" * 5000 + "\nobjects: [@W]", "invalid YAML value")):
        with pytest.raises(scenes.SceneFileError, match=needle) as info:
            scenes.load_scene(write(tmp_path, text.replace("@W", WALL)))
        assert "scene.yaml" in str(info.value) and "\n" not in str(info.value)


def test_short_reads_only_the_start_of_a_huge_value():
    from scenes.spec_values import short_repr

    huge = ["lol"] * 9
    for _ in range(6):  # 9**7 = 4.8 million strings behind 7 shared lists
        huge = [huge] * 9
    tracemalloc.start()
    t0 = time.perf_counter()
    text = short_repr(huge)
    seconds, peak = time.perf_counter() - t0, tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert text == "[[[[[[['lol', 'lol', 'lol', 'lol', 'lol', 'lol', 'lol', '..."
    assert peak < 100_000, (seconds, peak)  # 4.8 million strings were never listed
    loop: list = []
    loop.append(loop)
    assert short_repr(loop) == repr(loop) == "[[...]]"
    for value in (1.5, "a  b\tc", (1,), {"k": [1, (2, 3)]}, list(range(30)), b"xy", None):
        expected = " ".join(repr(value).split())
        assert short_repr(value) == (expected if len(expected) <= 60 else expected[:57] + "...")


def test_textures_and_meshes_beyond_the_memory_limit_are_refused(tmp_path, monkeypatch):
    noisy = "objects: [{name: w, plane: {size: [1, 1]}, texture: {type: noise, scale: 1.0e+9}}]"
    with pytest.raises(scenes.SceneFileError, match=r"objects\[0\]\.texture: a 512 x 512 noise "
                       r"texture at scale 1e\+09 needs .* GiB, more than"):
        scenes.load_scene(write(tmp_path, noisy))
    spheres = "objects: [{sphere: {radius: 0.1, subdivisions: 5}}, " \
              "{sphere: {radius: 0.1, subdivisions: 5}}]"
    monkeypatch.setenv("ACTIVESTEREO_MEMORY_LIMIT_GB", "0.001")  # 1 MiB: one sphere fits
    with pytest.raises(scenes.SceneFileError, match=r"objects\[1\]: the meshes and textures of "
                       r"objects\[0\.\.1\] needs .*ACTIVESTEREO_MEMORY_LIMIT_GB"):
        scenes.load_scene(write(tmp_path, spheres))
    monkeypatch.setenv("ACTIVESTEREO_MEMORY_LIMIT_GB", "0.01")
    assert len(scenes.load_scene(write(tmp_path, spheres)).objects) == 2
