"""``transport='path'``: global illumination against independent references (160 x 120 rigs).

References: convex scenes, where no surface sees another (path must equal direct exactly);
Mitsuba's own ``path`` integrator on the same scene and pattern (agreement within the Monte
Carlo noise, estimated from independent seeds of both); the two-infinite-walls limit of a
concave corner, 1 / (1 - albedo / 2), and its one-bounce value 1 + albedo / 2; analytic
depths of a glass cube's front face.
"""

import cv2
import numpy as np
import pytest
import yaml

import scenes
from experiments.cli import main
from scenes.spec import scene_from_spec
from sim.dataset import load_dataset
from sim.geometry import Rig
from sim.patterns import pattern_set
from sim.render import RenderSettings, render_clean, render_reference
from sim.render.frames import _key
from sim.render.mitsuba_scene import MitsubaScene
from sim.render.views import trace_views

EXPOSURE = 500  # DN per unit radiance (the default sensor)


@pytest.fixture(scope="module")
def rig():
    return Rig.default(scale=0.25)


@pytest.fixture(scope="module")
def snb(rig):
    p = rig.projector
    return pattern_set("snb", width=p.width, height=p.height).images


@pytest.fixture(scope="module")
def white(rig):
    return np.ones((1, rig.projector.height, rig.projector.width), np.float32)


#: transport is tested through ideal optics: Mitsuba's reference projector is a pinhole
SHARP = RenderSettings(optics=None)


def _path(**kw):
    return RenderSettings(transport="path", optics=None, **kw)


def _blocks(a, b=8):
    h, w = a.shape[-2:]
    return a[..., :h // b * b, :w // b * b].reshape(*a.shape[:-2], h // b, b, w // b, b) \
        .sum(axis=(-3, -1))


def _agreement(ours, ref, keep=None):
    """z-scores of the difference of the seed means of ``ours`` and ``ref`` (K, H, W) over
    8 x 8 blocks (of the ``keep`` pixels), with the variance of each mean estimated from its
    seeds (pixels are independent), and the z-score of the whole image."""
    keep = np.ones(ours.shape[1:], bool) if keep is None else keep
    diff = (ours.mean(0) - ref.mean(0)) * keep
    var = (ours.var(0, ddof=1) / len(ours) + ref.var(0, ddof=1) / len(ref)) * keep
    full = _blocks(keep.astype(np.float64)) >= 16
    z = _blocks(diff)[full] / np.sqrt(_blocks(var)[full])
    return z, diff.sum() / np.sqrt(var.sum())


# ---------------------------------------------------------------- convex controls


def _convex_corner():
    """Two walls meeting at 90 degrees with the edge towards the cameras: neither sees the
    other."""
    h = np.sqrt(0.5)
    return {"name": "convex-corner", "objects": [
        {"name": "a", "plane": {"size": [1.6, 2.4]},
         "pose": {"translation": [0.0503 - h * 0.8, 0.03, 1.5 + h * 0.8],
                  "rotation_deg": [0, 45, 0]}},
        {"name": "b", "plane": {"size": [1.6, 2.4]},
         "pose": {"translation": [0.0503 + h * 0.8, 0.03, 1.5 + h * 0.8],
                  "rotation_deg": [0, -45, 0]}}]}


@pytest.mark.parametrize("name", ["wall", "convex-corner", "box"])
def test_convex_scenes_get_exactly_the_direct_light(rig, snb, name):
    if name == "convex-corner":
        scene = scene_from_spec(_convex_corner())
    elif name == "box":
        scene = scene_from_spec({"objects": [
            {"name": "box", "box": {"size": [0.4, 0.3, 0.3]}, "albedo": 0.9,
             "pose": {"translation": [0.03, 0.02, 1.4], "rotation_deg": [20, 30, 0]}}]})
    else:
        scene = scenes.load_scene(name)
    # the direct light of the same sub-samples: under transport='path' the lookup takes as
    # many as the paths (16), each pixel's grid shifted by the path seed (Monte Carlo)
    assert _path(path_spp=16).lookup_spp() == 16
    lookups = trace_views(MitsubaScene(scene, 0), rig, ("left", "right"), 16, seed=0)
    path = render_clean(scene, rig, snb, settings=_path(path_spp=16, max_depth=6))
    for view, (transport, _) in zip(("left", "right"), lookups, strict=True):
        direct = transport.render(snb)
        assert direct.max() > 0.1
        np.testing.assert_array_equal(getattr(path, view), direct)
    np.testing.assert_array_equal(path.ambient_left, lookups[0][0].ambient)


# ---------------------------------------------------------------- Mitsuba's path integrator


def _lookup_of(scene, rig, pats, settings):
    """float32 (T, H, W) the left view's direct lookup of the sub-samples a path render of
    ``settings`` takes (RenderSettings.lookup_spp, the grids shifted by its path seed)."""
    lookup = trace_views(MitsubaScene(scene, 0), rig, ("left",), settings.lookup_spp(),
                         seed=settings.path_seed)
    return lookup[0][0].render(pats)


def test_interreflections_match_mitsubas_path_integrator(rig, snb):
    # the indirect light alone: ours = path - direct (the same exact direct lookup in both);
    # Mitsuba's = path - direct integrators with the same seed and sampler (the same first
    # hits and direct samples, so they cancel)
    scene, pat = scenes.load_scene("corner"), snb[:1]
    ours = np.stack([render_clean(scene, rig, pat, settings=_path(path_spp=32, path_seed=s))
                     .left[0] - _lookup_of(scene, rig, pat, _path(path_spp=32, path_seed=s))[0]
                     for s in range(4)])
    ref = []
    for s in range(4):
        p_left, _ = render_reference(scene, rig, pat, spp=32, integrator="path", seed=100 + s)
        d_left, _ = render_reference(scene, rig, pat, spp=32, integrator="direct",
                                     sampler="independent", seed=100 + s)
        ref.append(p_left[0] - d_left[0])
    ref = np.stack(ref)
    assert EXPOSURE * ref.mean() > 5  # interreflections worth several DN on average
    z, z_all = _agreement(ours, ref)
    assert abs(z_all) < 4, z_all
    assert np.sqrt(np.mean(z ** 2)) < 1.4 and np.abs(z).max() < 5, (np.sqrt(np.mean(z ** 2)),
                                                                    np.abs(z).max())
    assert abs(_agreement(ours * 1.05, ref)[1]) > 8  # the test sees a 5 % error (z 17)


GLOSSY_GLASS = {"objects": [
    {"name": "wall", "plane": {"size": [4.5, 3.5]}, "pose": {"translation": [0.137, 0.071, 2.0]}},
    {"name": "floor", "plane": {"size": [3, 2]}, "albedo": 0.5,
     "pose": {"translation": [0.11, 0.3, 1.5], "rotation_deg": [-90, 0, 0]}},
    {"name": "plastic", "sphere": {"radius": 0.12, "subdivisions": 4},
     "material": {"type": "roughplastic", "albedo": 0.4, "roughness": 0.25},
     "pose": {"translation": [-0.25, 0.1, 1.5]}},
    {"name": "metal", "sphere": {"radius": 0.12, "subdivisions": 4},
     "material": {"type": "roughconductor", "metal": "Cu", "roughness": 0.3},
     "pose": {"translation": [0.05, 0.1, 1.5]}},
    {"name": "glass", "box": {"size": [0.2, 0.2, 0.2]},
     "material": {"type": "dielectric", "ior": 1.5},
     "pose": {"translation": [0.35, 0.1, 1.4], "rotation_deg": [0, 20, 0]}}]}


def test_gloss_metal_and_glass_match_mitsubas_path_integrator(rig, white):
    # whole images under a white pattern, away from object and shadow edges (where the
    # exact lookup's 2 x 2 sub-pixel grid and Mitsuba's random pixel samples may differ);
    # camera paths only: Mitsuba's path has no caustics (the caustic term is held to its
    # ptracer in test_caustics.py)
    scene = scene_from_spec(GLOSSY_GLASS)
    runs = [render_clean(scene, rig, white, settings=_path(path_spp=32, path_seed=s,
                                                           caustic_paths=0))
            for s in range(4)]
    ours = np.stack([r.left[0] for r in runs])
    ref = np.stack([render_reference(scene, rig, white, spp=32, integrator="path",
                                     seed=100 + s)[0][0] for s in range(4)])
    gt = runs[0].gt_left
    key = ((gt.object_id.astype(np.int32) + 1) * 2 + gt.lit).astype(np.float32)
    kernel = np.ones((3, 3), np.uint8)
    keep = (cv2.dilate(key, kernel, borderType=cv2.BORDER_REPLICATE)
            == cv2.erode(key, kernel, borderType=cv2.BORDER_REPLICATE))
    z, z_all = _agreement(ours, ref, keep)
    assert abs(z_all) < 4 and np.sqrt(np.mean(z ** 2)) < 1.4 and np.abs(z).max() < 5
    assert abs(_agreement(ours * 1.05, ref, keep)[1]) > 20  # and a 5 % error (z 293)
    mo, mr = ours.mean(0), ref.mean(0)
    var = ours.var(0, ddof=1) / 4 + ref.var(0, ddof=1) / 4
    for i, obj in enumerate(scene.objects):  # each material on its own
        m = keep & (gt.object_id == i)
        assert m.sum() > 300 and mr[m].mean() > 0.005, obj.name
        assert abs((mo - mr)[m].sum()) < 4 * np.sqrt(var[m].sum()), obj.name


@pytest.mark.parametrize("spp", [4, 64])
def test_every_block_agrees_with_mitsuba_under_stripes_and_noise_is_no_higher(rig, spp):
    """Issue 24: 4-px stripes, every 10 x 10 block touching each object (edges included), on
    every material class, agrees with Mitsuba's ``path`` within its noise (measured rms z
    0.96-1.33, max 3.7 at the default spp 4; 0.90-1.31 at spp 64). Before each pixel's
    sub-sample grid was shifted at random (a grid at the cell centres misses an edge's sliver
    narrower than half a cell: up to 26 sigmas at spp 4, 4.7 at spp 16 where the glass cube's
    shadow cut a wall column by 2.5 %) they did not. At equal samples (spp = path_spp = 64)
    the noise per pixel is below Mitsuba's on every object (measured 0.38x wall to 0.75x
    floor; copper 0.49x, plastic 0.56x, glass 0.69x: stratified camera rays and first
    bounces)."""
    scene = scene_from_spec(GLOSSY_GLASS)
    p = rig.projector
    stripes = (np.indices((p.height, p.width))[1] // 4 % 2).astype(np.float32)
    n = 4
    runs = [render_clean(scene, rig, stripes, settings=_path(spp=spp, path_spp=64,
                                                             path_seed=s, caustic_paths=0))
            for s in range(n)]
    ours = np.stack([r.left[0] for r in runs])
    ref = np.stack([render_reference(scene, rig, stripes[None], spp=64, integrator="path",
                                     seed=100 + s)[0][0] for s in range(n)])
    gt = runs[0].gt_left
    diff = ours.mean(0) - ref.mean(0)
    var = ours.var(0, ddof=1) / n + ref.var(0, ddof=1) / n
    z = _blocks(diff, 10) / np.sqrt(_blocks(var, 10))
    names = [o.name for o in scene.objects]
    for name in ("wall", "floor", "plastic", "metal", "glass"):
        on = gt.object_id == names.index(name)
        touching = _blocks(on.astype(np.float64), 10) > 0
        assert touching.sum() >= 8, name
        assert np.sqrt(np.mean(z[touching] ** 2)) < 1.5 and np.abs(z[touching]).max() < 5, name
        if spp == 64:
            assert np.sqrt(ours.var(0, ddof=1)[on].mean()) \
                < np.sqrt(ref.var(0, ddof=1)[on].mean()), name


# ---------------------------------------------------------------- the corner's limit


def test_corner_approaches_the_two_infinite_walls_limit(rig, white):
    scene = scenes.load_scene("corner")
    albedo = scene.objects[0].albedo
    direct = render_clean(scene, rig, white, settings=SHARP).left[0]
    col = rig.left.f * scenes.builtin.CORNER_X / scenes.builtin.CORNER_Z + rig.left.cx
    c, rows = int(np.floor(col + 0.5)), slice(20, 100)  # the pixel column on the corner line
    lit = direct[rows] > 0
    ratios = {}
    for depth, spp in ((3, 128), (5, 256)):
        path = render_clean(scene, rig, white, settings=_path(path_spp=spp, max_depth=depth))
        ratio = np.where(lit, path.left[0][rows] / np.where(lit, direct[rows], 1), np.nan)
        ratios[depth] = ratio
    one_bounce = np.nanmean(ratios[3][:, c])
    assert one_bounce == pytest.approx(1 + albedo / 2, rel=0.03)
    limit = 1 / (1 - albedo / 2)
    at_corner = np.nanmean(ratios[5][:, c])
    assert 0.9 * limit < at_corner < limit, at_corner
    # away from the corner line the other wall subtends less and less: towards 1
    cols = np.flatnonzero(lit.all(axis=0))
    per_col = np.full(ratios[5].shape[1], np.nan)
    per_col[cols] = ratios[5][:, cols].mean(axis=0)
    dist = np.abs(cols - col)
    bands = [per_col[cols[(dist >= lo) & (dist < hi)]].mean()
             for lo, hi in ((0, 3), (10, 20), (30, 45), (60, 80))]
    assert all(a > b for a, b in zip(bands, bands[1:], strict=False)), bands
    assert 1.0 < bands[-1] < 1.25, bands


# ---------------------------------------------------------------- a scene file, by the CLI


def _metal_and_glass(tmp_path):
    path = tmp_path / "metal-glass.yaml"
    path.write_text(yaml.safe_dump({"name": "metal-glass", "objects": [
        {"name": "back-wall", "plane": {"size": [4.5, 3.5]}, "albedo": 0.8,
         "pose": {"translation": [0.137, 0.071, 2.2]}},
        {"name": "metal-sphere", "sphere": {"radius": 0.15, "subdivisions": 4},
         "material": {"type": "roughconductor", "metal": "Cu", "roughness": 0.15},
         "pose": {"translation": [-0.2, 0.0, 1.5]}},
        {"name": "glass-cube", "box": {"size": [0.25, 0.25, 0.25]},
         "material": {"type": "dielectric", "ior": 1.5},
         "pose": {"translation": [0.25, 0.0, 1.4]}}]}))
    return path


def _pixel(cam, point):
    x, y = cam.project(np.asarray(point, float))
    return int(np.floor(y + 0.5)), int(np.floor(x + 0.5))


def test_metal_sphere_and_glass_cube_scene_file(rig, tmp_path, capsys):
    scene_file = _metal_and_glass(tmp_path)
    out = tmp_path / "out"
    argv = ["render", str(scene_file), "--pattern", "snb", "--scale", "0.25", "--no-cache",
            "--quiet", "--out", str(out)]
    assert main([*argv, "--transport", "path", "--path-spp", "16"]) == 0
    capsys.readouterr()
    ds = load_dataset(out)
    assert ds.meta["render"]["transport"] == "path" and ds.meta["render"]["path_spp"] == 16
    classes = ds.meta["materials"]["classes"]
    sphere, cube = _pixel(rig.left, [-0.2, 0, 1.5]), _pixel(rig.left, [0.25, 0, 1.4])
    assert classes[ds.material[sphere]] == "roughconductor"
    assert classes[ds.material[cube]] == "dielectric"
    assert classes[ds.material[5, 5]] == "diffuse"
    # GT is the first surface hit, glass included: the cube's front face, z = 1.4 - 0.125
    r, c = cube
    np.testing.assert_allclose(ds.depth[r - 3:r + 4, c - 3:c + 4], 1.275, rtol=1e-6)
    # both cameras see the copper sphere lit (its highlight and interreflections)
    sphere_right = _pixel(rig.right, [-0.2, 0, 1.5])
    for img, (r, c) in ((ds.left, sphere), (ds.right, sphere_right)):
        assert img[:, r - 5:r + 6, c - 5:c + 6].max() * 255 > 60
    # the same file under --transport direct is refused, and switched when not asked
    assert main([*argv, "--transport", "direct"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "non-diffuse materials" in err
    assert "metal-sphere (roughconductor)" in err and "--transport path" in err
    assert main([*argv, "--path-spp", "4"]) == 0
    err = capsys.readouterr().err
    assert "rendering with --transport path" in err.splitlines()[0]
    assert main([*argv, "--transport", "direct", "--max-depth", "3"]) == 2
    assert "--max-depth applies to --transport path only" in capsys.readouterr().err


def test_bad_material_in_a_scene_file_is_one_cli_line(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"objects": [
        {"plane": {"size": [1, 1]}, "material": {"type": "roughconductor", "metal": "Fe"}}]}))
    assert main(["render", str(path), "--pattern", "snb", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "objects[0].material.metal: expected one of Ag, Al" in err and "'Fe'" in err


# ---------------------------------------------------------------- noise, seeds, records


def test_noise_is_seeded_and_falls_with_the_samples(rig, snb):
    scene = scenes.load_scene("corner")
    a = render_clean(scene, rig, snb, settings=_path(path_spp=16))
    again = render_clean(scene, rig, snb, settings=_path(path_spp=16))
    assert a.left.tobytes() == again.left.tobytes() and a.right.tobytes() == again.right.tobytes()
    noise = {}
    for spp in (16, 64):
        x, y = (render_clean(scene, rig, snb, settings=_path(path_spp=spp, path_seed=s)).left
                for s in (3, 4))
        noise[spp] = EXPOSURE * np.sqrt(np.mean((x - y) ** 2) / 2)  # rms DN of one render
    assert noise[16] > 1.0
    assert 1.6 < noise[16] / noise[64] < 2.8, noise  # 1 / sqrt(spp), a little better


def test_the_lookup_of_a_path_render_takes_as_many_samples_as_its_paths():
    """Under transport='path' the lookup's grid is the smallest square holding max(spp,
    path_spp), at most 16 x 16; under 'direct' it is spp's."""
    assert RenderSettings(spp=4).lookup_spp() == 4
    assert [_path(spp=4, path_spp=n).lookup_spp() for n in (1, 4, 5, 64, 65, 256, 4096)] \
        == [4, 4, 9, 64, 81, 256, 256]
    assert _path(spp=100, path_spp=8).lookup_spp() == 100
    assert _path(spp=4, path_spp=64).lookup_spp(path_spp=8) == 9  # an aperture point's share


def test_settings_records_and_cache_keys(rig, snb):
    direct = SHARP
    assert "transport" not in direct.to_dict() and "path_spp" not in direct.to_dict()
    path = _path(path_spp=8, max_depth=4, path_seed=2)
    assert path.to_dict() == {**direct.to_dict(), "transport": "path", "max_depth": 4,
                              "path_spp": 8, "path_seed": 2, "caustic_paths": 64}
    with pytest.raises(ValueError, match="max_depth applies to transport='path' only"):
        RenderSettings(max_depth=3)
    with pytest.raises(ValueError, match=r"path_spp must be an integer in 1\.\.65536"):
        _path(path_spp=0)
    with pytest.raises(ValueError, match=r"max_depth must be an integer in 2\.\.64"):
        _path(max_depth=1)
    scene = scenes.load_scene("corner")
    keys = {_key(scene, rig, snb, 0, s) for s in (direct, path, _path(path_spp=8, max_depth=4))}
    assert len(keys) == 3  # the seed, like every setting, is in the key


def test_mitsuba_method_path_shares_ground_truth_and_ambient(rig, snb, tmp_path):
    scene = scene_from_spec(GLOSSY_GLASS)
    ours = render_clean(scene, rig, snb[:1], settings=_path(path_spp=16))
    ref = render_clean(scene, rig, snb[:1], settings=_path(path_spp=16, method="mitsuba"))
    np.testing.assert_array_equal(ours.gt_left.depth, ref.gt_left.depth)
    np.testing.assert_array_equal(ours.ambient_left, ref.ambient_left)
    glass = cv2.erode((ours.gt_left.object_id == 4).astype(np.uint8), np.ones((3, 3), np.uint8))
    assert glass.sum() > 100
    assert np.allclose(ours.ambient_left[glass > 0], 1.0, atol=1e-3)  # lossless glass
    wall = cv2.erode((ours.gt_left.object_id == 0).astype(np.uint8), np.ones((3, 3), np.uint8))
    assert np.allclose(ours.ambient_left[wall > 0], 0.8, atol=1e-6)
    assert ours.left.mean() == pytest.approx(ref.left.mean(), rel=0.03)


def test_the_first_bounce_lattice_is_unbiased_and_less_noisy_than_independent_samples(
        rig, white, snb, monkeypatch):
    """The first bounce takes a randomly shifted rank-1 lattice over each pixel's paths: the
    same mean as independent samples (within the noise), with less variance (on `corner`,
    whose interreflections are all the paths carry: a white pattern and SNB's first)."""
    from sim.render import path as path_module

    scene = scenes.load_scene("corner")

    def renders():
        return np.stack([render_clean(scene, rig, np.concatenate([white, snb[:1]]),
                                      settings=_path(path_spp=64, path_seed=s)).left
                         for s in range(4)])

    lattice = renders()

    def independent(self, k, spp, pix, key):  # camera-ray positions and first bounces
        mi = self.mi
        lane = pix * spp + k
        key = key & 0xFFFFFFFF
        return mi.Point2f(mi.sample_tea_float32(lane, key),
                          mi.sample_tea_float32(lane, key ^ 0x9E3779B9))

    monkeypatch.setattr(path_module._Kernel, "_lattice", independent)
    plain = renders()
    for t, least in ((0, 3.0), (1, 1.3)):  # measured 5.7x white, 1.9x SNB's first pattern
        _, z_all = _agreement(lattice[:, t], plain[:, t])
        ratio = plain[:, t].var(0, ddof=1).mean() / lattice[:, t].var(0, ddof=1).mean()
        assert abs(z_all) < 4, (t, z_all)
        assert ratio > least, (t, ratio)
