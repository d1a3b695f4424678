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
    # many as the paths (16), each jittered in its grid cell by the path seed (Monte Carlo)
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
    ``settings`` takes (RenderSettings.lookup_spp, each jittered in its cell by the seed)."""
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


@pytest.mark.parametrize("paths", [16, 64])
def test_every_block_agrees_with_mitsuba_under_stripes_and_noise_is_no_higher(rig, paths):
    """Issue 24: 4-px stripes, every 10 x 10 block touching each object (edges included), on
    every material class, agrees with Mitsuba's ``path`` (64 spp) within its noise (measured
    rms z 0.70-1.30, max 2.9 at 16 paths per pixel; 0.85-1.29, max 2.9 at 64). Before a path
    render's lookup jittered its sub-samples (the cell centres of spp 4 miss an edge's sliver
    narrower than half a cell: up to 26 sigmas; at spp 16, 4.7 where the glass cube's shadow
    cut a wall column by 2.5 %) they did not. At equal samples (64 paths) the noise per pixel
    is below Mitsuba's on every object (measured 0.37x on the wall, 0.53x floor, 0.48x
    plastic, 0.48x copper, 0.68x glass: jittered strata, stratified camera rays and first
    bounces)."""
    scene = scene_from_spec(GLOSSY_GLASS)
    p = rig.projector
    stripes = (np.indices((p.height, p.width))[1] // 4 % 2).astype(np.float32)
    n = 4
    runs = [render_clean(scene, rig, stripes, settings=_path(path_spp=paths, path_seed=s,
                                                             caustic_paths=0))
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
        if paths == 64:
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


def test_the_path_lattices_are_unbiased_and_less_noisy_than_independent_samples(
        rig, white, snb, monkeypatch):
    """The camera rays and the first bounces take randomly shifted rank-1 lattices over each
    pixel's paths: the same mean as independent samples for both (within the noise), with less
    variance (on `corner`, whose interreflections are all the paths carry: a white pattern and
    SNB's first; measured 5.7x and 1.8x at render format 8)."""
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
    for t, least in ((0, 3.0), (1, 1.3)):  # measured 5.7x white, 1.8x SNB's first pattern
        _, z_all = _agreement(lattice[:, t], plain[:, t])
        ratio = plain[:, t].var(0, ddof=1).mean() / lattice[:, t].var(0, ddof=1).mean()
        assert abs(z_all) < 4, (t, z_all)
        assert ratio > least, (t, ratio)


def test_jittered_samples_are_uniform_in_their_cells_and_splitmix64_of_pixel_and_sample():
    """The lookup's jitter (optics.cell_jitter, per sample) and its array form (cell_jitters,
    used for distorted cameras) give the same bits, those of splitmix64 written out in plain
    Python integers; per (pixel, sample) it is uniform in [-1/2, 1/2) with uncorrelated x and
    y, and key 0 leaves the cell centres."""
    import numba

    from sim.render.optics import cell_jitter, cell_jitters, jitter_key

    @numba.njit
    def all_jitters(key, pixels, spp):
        out = np.empty((2, spp, len(pixels)))
        for j in range(len(pixels)):
            for s in range(spp):
                out[0, s, j], out[1, s, j] = cell_jitter(key, pixels[j], s)
        return out

    key = jitter_key(3, 1)
    pixels = np.arange(0, 200000, 7, dtype=np.int64)
    fast = all_jitters(key[0], pixels, 16)
    jx, jy = cell_jitters(key, pixels, 16)
    assert fast[0].tobytes() == jx.tobytes() and fast[1].tobytes() == jy.tobytes()
    mask = (1 << 64) - 1
    for j, smp in ((0, 0), (5, 3), (28000, 15), (1234, 7)):
        h = (int(key[0]) + int(pixels[j]) * 0x9E3779B97F4A7C15 + smp * 0xD1B54A32D192ED03) & mask
        h = ((h ^ (h >> 30)) * 0xBF58476D1CE4E5B9) & mask
        h = ((h ^ (h >> 27)) * 0x94D049BB133111EB) & mask
        h ^= h >> 31
        assert (jx[smp, j], jy[smp, j]) == ((h >> 40) / 2**24 - 0.5,
                                            ((h >> 16) & 0xFFFFFF) / 2**24 - 0.5)
    assert jx.min() >= -0.5 and jx.max() < 0.5 and jy.min() >= -0.5 and jy.max() < 0.5
    counts = np.histogram(jx, bins=10, range=(-0.5, 0.5))[0]
    assert counts.min() > 0.97 * counts.mean()  # uniform (457k draws: 1.5 % per bin at 5 sigma)
    assert abs(np.corrcoef(jx.ravel(), jy.ravel())[0, 1]) < 0.01
    assert not np.array_equal(jx, cell_jitters(jitter_key(4, 1), pixels, 16)[0])
    assert all_jitters(np.uint64(0), pixels[:5], 4).max() == 0.0


def test_a_path_render_integrates_an_edge_pixel_without_bias(rig):
    """A wall lit by a half-white projector image (the edge between projector columns 127
    and 128): the mean over seeds of a path render's edge pixel is the pixel's covered
    fraction, which the analytic edge position predicts, within its noise, with 4 jittered
    samples per pixel; the cell centres of a 2 x 2 grid miss it by up to 1/4."""
    from dataclasses import replace

    from sim.geometry import Projector

    rig = replace(rig, projector=Projector(256, 192, 241.37, t=[-0.0517, -0.0031, -0.002]))
    p = rig.projector  # off the default rig's round ratios: the edge cuts a pixel
    pat = np.zeros((1, p.height, p.width), np.float32)
    pat[0, :, 128:] = 1
    white = np.ones_like(pat)
    scene = scenes.load_scene("wall")
    z_p = 1.5 - p.center[2]
    x = p.center[0] + (127.5 - (p.width - 1) / 2) * z_p / p.focal  # the edge on the wall, m
    u = rig.left.f * x / 1.5 + rig.left.cx
    k = int(np.floor(u + 0.5))
    covered = (k + 0.5) - u
    row = rig.left.height // 2
    mitsuba = MitsubaScene(scene, 0)
    ratios = []
    for seed in range(48):  # 48 seeds x 4 samples x the lit rows
        lookup = trace_views(mitsuba, rig, ("left",), 4, seed=seed)[0][0]
        img = lookup.render(np.concatenate([pat, white]))
        lit = img[1, :, k] > 0  # the rows the projector lights
        ratios.append(img[0, lit, k] / img[1, lit, k])
    ratios = np.concatenate(ratios)
    stderr = ratios.std() / np.sqrt(ratios.size)
    assert abs(ratios.mean() - covered) < 4 * stderr + 1e-3, (ratios.mean(), covered)
    centres = trace_views(mitsuba, rig, ("left",), 4)[0][0].render(np.concatenate([pat, white]))
    assert centres[0, row, k] / centres[1, row, k] in (0.0, 0.5, 1.0)  # the 2 x 2 grid's steps
    assert abs(centres[0, row, k] / centres[1, row, k] - covered) > 0.05


def test_a_path_lookup_takes_what_memory_allows_instead_of_refusing(rig, monkeypatch):
    """At 640 x 480 the 16 x 16 cap would need more than the 2 GiB one operation may take for
    every pixel's seam tables: a path render's lookup takes the most that fits
    (``settings.seam_fits``) and the render is not refused; a textured view, every pixel
    traced, takes what its traced samples can hold (``settings.traced_fits``), where a direct
    render of that spp is refused in one line."""
    from sim.render import settings as settings_module

    full = Rig.default(1.0)
    fits = settings_module.seam_fits(full.left.shape)
    wanted = _path(path_spp=1088)
    assert wanted.lookup_spp() == 256
    assert wanted.lookup_spp(shape=full.left.shape) == min(256, fits)
    wanted.check_for(full)  # no refusal
    assert _path(spp=400, path_spp=8).lookup_spp(shape=full.left.shape) == 400  # the user's spp
    # a small memory limit, a textured wall at 160 x 120: every pixel traced
    mitsuba = MitsubaScene(scenes.load_scene("wall-textured"), 0)  # its texture: 56 MiB
    monkeypatch.setenv("ACTIVESTEREO_MEMORY_LIMIT_GB", "0.06")
    n_px = rig.left.width * rig.left.height
    room = settings_module.traced_fits(n_px)
    assert 1 < room < 64
    lookup = trace_views(mitsuba, rig, ("left",), 64, seed=0)[0][0]
    assert lookup.spp == room and len(lookup.tables.sel) == n_px
    with pytest.raises(ValueError, match=r"pass spp <= "):
        trace_views(mitsuba, rig, ("left",), 64)
