"""Materials: the scene files' ``material:`` entries, their Mitsuba BSDFs (checked against
Fresnel's analytic reflectances), the built-in ``corner`` and ``materials`` scenes (their
geometry against the analytic planes) and the dataset's material map (160 x 120 rigs)."""

import json
import math

import numpy as np
import pytest
import yaml

import scenes
from scenes.scene import MATERIAL_CLASSES, Material
from scenes.spec import SceneFileError, read_scene_file, scene_from_spec
from sim import backend
from sim.dataset import load_dataset, write_dataset
from sim.geometry import Rig
from sim.io import read_png
from sim.render import RenderSettings, render_capture, trace_view
from sim.render.mitsuba_scene import ambient_albedo, bsdf_dict


@pytest.fixture(scope="module")
def rig():
    return Rig.default(scale=0.25)


def _object(material=None, **extra):
    obj = {"name": "thing", "sphere": {"radius": 0.1}, "pose": {"translation": [0, 0, 1.5]},
           **extra}
    if material is not None:
        obj["material"] = material
    return obj


def _write(tmp_path, *objects):
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump({"objects": list(objects)}))
    return path


# ---------------------------------------------------------------- scene files


BAD = [
    ({"type": "velvet"}, r"objects\[0\]\.material\.type: expected one of diffuse, "
                         r"roughplastic, .*got 'velvet'"),
    ({"roughness": 0.1}, r"objects\[0\]\.material\.type: missing; expected one of"),
    (3, r"objects\[0\]\.material: expected a material type .* or a mapping with 'type', got 3"),
    ({"type": "roughconductor", "roughness": 0}, r"objects\[0\]\.material\.roughness: expected "
                                                 r"a number in \[0\.001, 1\] \(Mitsuba's GGX "
                                                 r"alpha\), got 0"),
    ({"type": "roughconductor", "metal": "Steel"}, r"objects\[0\]\.material\.metal: expected one "
                                                   r"of Ag, Al, .*got 'Steel'"),
    ({"type": "roughconductor", "eta": 1.2}, r"objects\[0\]\.material\.k: missing; expected "
                                             r"both eta and k"),
    ({"type": "roughconductor", "metal": "Cu", "k": 2.0},
     r"objects\[0\]\.material\.k: not allowed together with 'metal'"),
    ({"type": "dielectric", "ior": 0.9}, r"objects\[0\]\.material\.ior: expected a number in "
                                         r"\[1\.001, 4\]"),
    ({"type": "dielectric", "ior": "glass"}, r"objects\[0\]\.material\.ior: expected a number"),
    ({"type": "thindielectric", "roughness": 0.1}, r"objects\[0\]\.material\.roughness: unknown "
                                                   r"key; expected one of: type, ior"),
    ({"type": "principled", "metallic": 1.5}, r"objects\[0\]\.material\.metallic: expected a "
                                              r"number in \[0, 1\]"),
    ({"type": "roughplastic", "albedo": -0.1}, r"objects\[0\]\.material\.albedo: expected a "
                                               r"number in \[0, 1\]"),
]


@pytest.mark.parametrize("material, message", BAD)
def test_bad_material_parameters_are_one_line_errors(tmp_path, material, message):
    path = _write(tmp_path, _object(material))
    with pytest.raises(SceneFileError, match=message) as info:
        read_scene_file(path)
    text = str(info.value)
    assert "\n" not in text and text.startswith(f"scene file {str(path)!r}: ")


def test_material_conflicts_with_object_keys(tmp_path):
    cases = [
        (_object({"type": "roughconductor"}, albedo=0.5),
         r"objects\[0\]\.albedo: not used by material roughconductor; expected its own keys "
         r"\(metal, eta, k, roughness\)"),
        (_object({"type": "dielectric"}, texture={"type": "noise"}),
         r"objects\[0\]\.texture: not allowed with material dielectric"),
        (_object({"type": "diffuse", "albedo": 0.3}, albedo=0.5),
         r"objects\[0\]\.material\.albedo: given twice"),
    ]
    for obj, message in cases:
        with pytest.raises(SceneFileError, match=message):
            read_scene_file(_write(tmp_path, obj))


def test_materials_keep_their_defaults_and_matte_stays_matte(tmp_path):
    scene = read_scene_file(_write(
        tmp_path, _object({"type": "roughplastic", "roughness": 0.2}),
        {**_object("roughconductor"), "name": "metal"},
        {**_object({"type": "diffuse", "albedo": 0.3}), "name": "matte"},
        {**_object(), "name": "plain", "albedo": 0.3}))
    plastic, metal, matte, plain = scene.objects
    assert plastic.material == Material("roughplastic", (("albedo", 0.5), ("specular", 1.0),
                                                         ("roughness", 0.2), ("ior", 1.49)))
    assert metal.material.to_dict() == {"type": "roughconductor", "metal": "Al",
                                        "roughness": 0.1}
    assert matte.material is None and matte.albedo == 0.3 and matte.is_matte
    assert plastic.albedo == 0.0 and not scene.is_matte
    assert [o.material_class for o in scene.objects] == [
        MATERIAL_CLASSES.index(c) for c in ("roughplastic", "roughconductor", "diffuse",
                                            "diffuse")]
    # a matte object hashes as before materials existed (cache keys of old scenes stay valid);
    # a material changes the hash
    assert matte.material_dict() == plain.material_dict() == {"type": "diffuse", "albedo": 0.3}
    one = scene_from_spec({"objects": [{**_object(), "albedo": 0.3}]})
    two = scene_from_spec({"objects": [_object({"type": "diffuse", "albedo": 0.3})]})
    metal_al = scene_from_spec({"objects": [_object({"type": "roughconductor"})]})
    metal_cu = scene_from_spec({"objects": [_object({"type": "roughconductor", "metal": "Cu"})]})
    assert one.fingerprint() == two.fingerprint()
    assert len({one.fingerprint(), metal_al.fingerprint(), metal_cu.fingerprint()}) == 3


def test_builtin_specs_round_trip_through_yaml(tmp_path):
    for name in ("corner", "materials"):
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(scenes.builtin_spec(name)))
        a, b = read_scene_file(path), scenes.load_scene(name)
        assert [o.material for o in a.objects] == [o.material for o in b.objects]
        assert all(np.array_equal(x.vertices, y.vertices)
                   for x, y in zip(a.objects, b.objects, strict=True))


# ---------------------------------------------------------------- the Mitsuba BSDFs


def _fresnel_normal(eta: float, k: float = 0.0) -> float:
    """Reflectance of a smooth interface at normal incidence (complex index eta + ik)."""
    return ((eta - 1) ** 2 + k ** 2) / ((eta + 1) ** 2 + k ** 2)


def _albedo(material) -> float:
    mi = backend.mitsuba()
    spec = scene_from_spec({"objects": [_object(material)]})
    return ambient_albedo(mi, mi.load_dict(bsdf_dict(mi, spec.objects[0])))


def test_bsdfs_reflect_what_fresnel_says():
    # the ambient albedo (what a uniform room shows head-on) of nearly smooth surfaces is
    # the normal-incidence Fresnel reflectance; diffuse is its albedo; glass loses nothing
    assert _albedo({"type": "diffuse", "albedo": 0.37}) == pytest.approx(0.37, abs=2e-3)
    for eta, k in ((1.3, 7.0), (0.3, 3.0), (2.5, 0.5)):
        got = _albedo({"type": "roughconductor", "eta": eta, "k": k, "roughness": 0.001})
        assert got == pytest.approx(_fresnel_normal(eta, k), abs=5e-3), (eta, k)
    got = _albedo({"type": "roughplastic", "albedo": 0.0, "roughness": 0.001, "ior": 1.7})
    assert got == pytest.approx(_fresnel_normal(1.7 / 1.000277), abs=5e-3)
    for kind in ("dielectric", "thindielectric"):
        assert _albedo({"type": kind, "ior": 1.6}) == pytest.approx(1.0, abs=2e-3)
    got = _albedo({"type": "principled", "base_color": 0.6, "metallic": 1.0, "roughness": 0.05})
    assert got == pytest.approx(0.6, rel=0.05)  # a metal's F0 is its base colour
    al = _albedo({"type": "roughconductor", "metal": "Al", "roughness": 0.001})
    cu = _albedo({"type": "roughconductor", "metal": "Cu", "roughness": 0.001})
    assert 0.85 < al < 0.95 and cu < al  # aluminium reflects about 91 % in the visible
    # docs/render-model.md: the materials scene's aluminium at roughness 0.2
    assert _albedo({"type": "roughconductor", "metal": "Al", "roughness": 0.2}) \
        == pytest.approx(0.87, abs=0.01)


# ---------------------------------------------------------------- built-in scenes


def _wall_depth(rig, x0, z0, sign):
    """Camera-z depth along the left camera's centre-row rays of the plane through the
    corner line (x0, z0) at 45 degrees: x - x0 = sign * (z - z0) (analytic)."""
    cam = rig.left
    xs = (np.arange(cam.width) - cam.cx) / cam.f  # ray (a, b, 1) from the origin
    with np.errstate(divide="ignore"):
        z = (x0 - sign * z0) / (xs - sign)
    return np.where(z > 0, z, np.inf)


def test_corner_is_two_walls_at_ninety_degrees(rig):
    _, gt = trace_view(scenes.load_scene("corner"), rig, "left", spp=1)
    row = int(round(rig.left.cy - rig.left.f * 0.0))  # the row through the optical axis
    x0, z0 = scenes.builtin.CORNER_X, scenes.builtin.CORNER_Z
    left, right = _wall_depth(rig, x0, z0, 1.0), _wall_depth(rig, x0, z0, -1.0)
    want = np.minimum(left, right)  # concave: the nearer wall in each direction
    got = gt.depth[row].astype(np.float64)
    np.testing.assert_allclose(got, want, rtol=1e-5)
    assert np.argmax(got) in (int(math.floor(rig.left.f * x0 / z0 + rig.left.cx)),
                              int(math.ceil(rig.left.f * x0 / z0 + rig.left.cx)))
    n = gt.normals[row]
    ok = np.isfinite(got)
    cross = n[ok][:-1, 0] * n[ok][1:, 0] + n[ok][:-1, 2] * n[ok][1:, 2]
    assert np.isclose(cross, 0.0, atol=1e-6).sum() == 1  # one seam, at 90 degrees
    assert np.allclose(np.abs(n[ok, 0]), math.sqrt(0.5), atol=1e-6)
    assert (n[ok, 2] < 0).all()  # both face the cameras


def test_materials_scene_has_its_four_classes(rig, tmp_path):
    scene = scenes.load_scene("materials")
    assert not scene.is_matte
    with pytest.raises(ValueError, match="non-diffuse materials .* pass transport='path'"):
        render_capture(scene, rig, None, cache=False)
    cap = render_capture(scene, rig, None, cache=False,
                         settings=RenderSettings(transport="path", path_spp=1, max_depth=2))
    ds = load_dataset(write_dataset(cap, tmp_path / "materials"))
    classes = ds.meta["materials"]["classes"]
    seen = {classes[c] for c in np.unique(ds.material)}
    assert {"diffuse", "roughplastic", "roughconductor", "dielectric"} <= seen
    for obj, cls in zip(scene.objects, ds.meta["materials"]["objects"], strict=True):
        assert classes[cls] == obj.material_dict()["type"]


# ---------------------------------------------------------------- the material map


def test_material_map_follows_the_object_ids(rig, tmp_path):
    scene = scene_from_spec({"objects": [
        {"name": "wall", "plane": {"size": [4, 3]}, "pose": {"translation": [0.13, 0.07, 2.0]}},
        {"name": "ball", "sphere": {"radius": 0.12}, "pose": {"translation": [-0.1, 0, 1.4]},
         "material": {"type": "principled", "metallic": 1.0}},
        {"name": "pane", "plane": {"size": [0.3, 0.3]}, "pose": {"translation": [0.25, 0, 1.3]},
         "material": "thindielectric"}]})
    cap = render_capture(scene, rig, None, cache=False,
                         settings=RenderSettings(transport="path", path_spp=1, max_depth=2))
    out = write_dataset(cap, tmp_path / "ds")
    meta = json.loads((out / "capture.json").read_text())
    assert meta["materials"] == {"classes": list(MATERIAL_CLASSES), "objects": [1, 6, 5]}
    stored = read_png(out / "material0.png")
    assert stored.dtype == np.uint8 and "material0.png" in meta["files"]
    ids = cap.gt_left[0].object_id
    want = np.choose(ids + 1, [0, 1, 6, 5]).astype(np.uint8)  # none, wall, ball, pane
    np.testing.assert_array_equal(stored, want)
    assert {1, 5, 6} <= set(np.unique(stored))
    np.testing.assert_array_equal(load_dataset(out).material, want)


def test_dynamic_captures_write_a_material_map_per_frame(rig, tmp_path):
    scene = scenes.load_scene("table-moving", frames=2)
    cap = render_capture(scene, rig, None, cache=False, settings=RenderSettings(spp=1))
    ds = load_dataset(write_dataset(cap, tmp_path / "moving"))
    assert ds.material_frames.shape == (2, *cap.shape)
    for f in range(2):
        want = np.where(cap.gt_left[f].object_id >= 0, 1, 0)  # all matte
        np.testing.assert_array_equal(ds.material_frames[f], want)
