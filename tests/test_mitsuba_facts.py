"""The Mitsuba facts the renderer relies on (docs/render-model.md, "Mitsuba facts the code
relies on"), each checked on Mitsuba itself at 160 x 120 or smaller: the pinhole sensors'
principal-point offsets, one-sided diffuse planes, the pattern swap by parameter update, the
samples the direct and path integrators share, the bias of an unjittered stratified path
sampler, a dielectric's radiance scaling, and the named metals."""

from dataclasses import replace

import numpy as np
import pytest

import scenes
from scenes.spec import scene_from_spec
from scenes.surfaces import METALS
from sim import backend
from sim.geometry import Camera, Projector, Rig
from sim.render import RenderSettings, render_clean, render_reference
from sim.render.mitsuba_scene import ambient_albedo, bsdf_dict


@pytest.fixture(scope="module")
def rig():
    return Rig.default(scale=0.25)


def _moved_principal_point(cam: Camera, dx: float, dy: float) -> Camera:
    k = np.array(cam.K)
    k[0, 2] += dx
    k[1, 2] += dy
    return Camera(k, cam.width, cam.height, R=cam.R, t=cam.t, dist=cam.dist, name=cam.name)


def test_an_off_centre_principal_point_is_where_mitsubas_sensor_puts_it(rig):
    """``principal_point_offset_x = ((W - 1) / 2 - cx) / W`` and ``_y`` likewise: with both
    cameras' principal points moved by (+3.3, -2.1) and (-1.7, +2.9) px the lookup still
    matches Mitsuba's own render pixel for pixel (the agreement test's bounds; every other
    test rig has a centred principal point, whose offsets are 0)."""
    nudge = np.array([0.000137, -0.000213, 0.000171])  # off the scenes' round coordinates
    odd = replace(rig, projector=Projector(256, 192, 241.37, t=[-0.0517, -0.0031, -0.002]),
                  left=replace(_moved_principal_point(rig.left, 3.3, -2.1), t=rig.left.t + nudge),
                  right=replace(_moved_principal_point(rig.right, -1.7, 2.9),
                                t=rig.right.t + nudge))
    scene = scenes.load_scene("table")
    pats = (np.random.default_rng(2).random((1, 192, 256)) > 0.5).astype(np.float32) * 0.7 + 0.1
    ours = render_clean(scene, odd, pats, settings=RenderSettings(spp=1, optics=None))
    ref_l, ref_r = render_reference(scene, odd, pats, spp=1)
    for mine, ref in ((ours.left, ref_l), (ours.right, ref_r)):
        diff = np.abs(mine - ref)
        assert diff.mean() < 1e-4 * ref.max()
        assert (diff > 1e-4 * ref.max()).any(0).mean() < 0.002
    centred = render_reference(scene, replace(odd, left=replace(odd.left, K=rig.left.K)), pats,
                               spp=1)[0]
    assert np.abs(centred - ref_l).mean() > 10 * np.abs(ours.left - ref_l).mean()


def test_a_diffuse_plane_facing_away_renders_black(rig):
    """``diffuse`` is one-sided: the wall turned 180 degrees about y shows nothing, in
    Mitsuba's render and in the lookup (its ambient too)."""
    wall = {"name": "wall", "plane": {"size": [4.5, 3.5]},
            "pose": {"translation": [0.137, 0.071, 1.5], "rotation_deg": [0, 180, 0]}}
    scene = scene_from_spec({"objects": [wall]})
    white = np.ones((1, rig.projector.height, rig.projector.width), np.float32)
    ref_l, _ = render_reference(scene, rig, white, spp=1)
    ours = render_clean(scene, rig, white, settings=RenderSettings(spp=1, optics=None))
    facing = render_reference(scene_from_spec({"objects": [dict(wall, pose={
        "translation": [0.137, 0.071, 1.5]})]}), rig, white, spp=1)[0]
    assert facing.mean() > 0.1 and ref_l.max() == 0 and ours.left.max() == 0
    assert ours.ambient_left.max() == 0


def test_the_pattern_swap_by_parameter_update_equals_a_reload(rig):
    """Swapping the projector's texture with ``mi.traverse`` + ``update()`` renders what a
    reloaded scene renders, bit for bit."""
    scene = scenes.load_scene("hand")
    pats = (np.random.default_rng(4).random((2, rig.projector.height, rig.projector.width))
            > 0.5).astype(np.float32)
    swapped = render_reference(scene, rig, pats, spp=4)
    reloaded = render_reference(scene, rig, pats, spp=4, reload_per_pattern=True)
    for a, b in zip(swapped, reloaded, strict=True):
        assert a[1].any() and not np.array_equal(a[0], a[1])
        np.testing.assert_array_equal(a, b)


def test_direct_and_path_with_one_sampler_and_seed_take_the_same_samples(rig):
    """With the same sampler and seed, ``path`` at ``max_depth`` 2 (direct light only) is
    Mitsuba's ``direct`` (one emitter sample), so path - direct is the indirect light alone."""
    scene = scenes.load_scene("corner")
    pat = (np.indices((rig.projector.height, rig.projector.width))[1] // 4 % 2)[None]
    pat = pat.astype(np.float32)
    path = render_reference(scene, rig, pat, spp=8, integrator="path", max_depth=2, seed=7)[0]
    direct = render_reference(scene, rig, pat, spp=8, integrator="direct",
                              sampler="independent", seed=7)[0]
    other = render_reference(scene, rig, pat, spp=8, integrator="direct",
                             sampler="independent", seed=8)[0]
    assert np.abs(other - direct).max() > 0.01  # the samples do move with the seed
    np.testing.assert_allclose(path, direct, atol=1e-6)


def test_path_with_the_unjittered_stratified_sampler_is_biased():
    """Mitsuba's ``path`` with the unjittered stratified sampler puts the bounce directions
    on the strata centres too: one bounce on ``corner`` at 16 spp is far from the
    ``independent`` sampler's (measured 17 % high at 80 x 60 and at 160 x 120, 1.5 % low at
    64 spp; three independent seeds agree within 0.4 %), which is why the path reference
    uses ``independent``."""
    rig = Rig.default(scale=0.125)
    scene = scenes.load_scene("corner")
    white = np.ones((1, rig.projector.height, rig.projector.width), np.float32)

    def indirect(sampler, spp, seed=0):
        kw = dict(spp=spp, sampler=sampler, seed=seed)
        return (render_reference(scene, rig, white, integrator="path", max_depth=3, **kw)[0]
                - render_reference(scene, rig, white, integrator="direct", **kw)[0]).mean()

    seeds = [indirect("independent", 64, s) for s in range(2)]
    assert abs(seeds[0] / seeds[1] - 1) < 0.015
    assert abs(indirect("grid", 16) / np.mean(seeds) - 1) > 0.08


def test_a_dielectric_scales_transmitted_radiance_by_one_over_eta_squared():
    """A smooth dielectric's sampled transmission weight carries the 1 / eta^2 radiance
    scaling in ``TransportMode.Radiance`` and not in ``Importance`` (where the ambient albedo
    samples: glass 1.0): head-on, Radiance gives R + (1 - R) / eta^2."""
    import drjit as dr

    mi = backend.mitsuba()
    eta = 1.6 / 1.000277
    bsdf = mi.load_dict({"type": "dielectric", "int_ior": 1.6, "ext_ior": 1.000277})
    r = ((eta - 1) / (eta + 1)) ** 2
    n = 4096
    si = dr.zeros(mi.SurfaceInteraction3f, n)
    si.n = mi.Normal3f(0, 0, 1)
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    si.wi = mi.Vector3f(0, 0, 1)
    u1 = (mi.Float(dr.arange(mi.UInt32, n)) + 0.5) / n
    means = {}
    for mode in (mi.TransportMode.Radiance, mi.TransportMode.Importance):
        _, weight = bsdf.sample(mi.BSDFContext(mode), si, u1, mi.Point2f(0.5, 0.5))
        means[mode] = float(dr.mean(mi.Float(weight[0]))[0])
    assert means[mi.TransportMode.Radiance] == pytest.approx(r + (1 - r) / eta ** 2, abs=2e-3)
    assert means[mi.TransportMode.Importance] == pytest.approx(1.0, abs=2e-3)


@pytest.mark.parametrize("metal", METALS)
def test_every_named_metal_loads_in_this_variant_without_a_warning(metal, capfd):
    """The ``metal`` names a scene file may give load in the active (mono) variant without
    Mitsuba's out-of-gamut warnings, and reflect between 0 and 1 head-on."""
    mi = backend.mitsuba()
    spec = scene_from_spec({"objects": [{
        "name": "thing", "sphere": {"radius": 0.1}, "pose": {"translation": [0, 0, 1.5]},
        "material": {"type": "roughconductor", "metal": metal, "roughness": 0.05}}]})
    capfd.readouterr()
    albedo = ambient_albedo(mi, mi.load_dict(bsdf_dict(mi, spec.objects[0])))
    out, err = capfd.readouterr()
    assert "WARN" not in out + err and "warn" not in (out + err).lower(), out + err
    assert 0 < albedo < 1


def test_binary_patterns_pass_the_default_projector_response_unchanged():
    """0 and 1 map to 0 and 1 exactly under the default gamma 2.2 (a stripe family's render
    is what it was before the response existed), large or small arrays alike."""
    p = Projector(256, 192, 240.0)
    for shape in ((2, 3), (4, 192, 256)):
        b = (np.random.default_rng(1).random(shape) > 0.5).astype(np.float32)
        assert p.response(b).tobytes() == b.tobytes()
    assert p.response(np.float32(0.5)) == pytest.approx(0.5 ** 2.2, rel=1e-6)


def test_the_reference_refuses_a_distorted_camera(rig):
    """Mitsuba's pinhole sensors have no lens distortion: ``render_reference`` refuses such a
    rig in one line instead of rendering it wrong."""
    cam = rig.left
    bent = replace(rig, left=Camera(cam.K, cam.width, cam.height, R=cam.R, t=cam.t,
                                    dist=np.array([-0.1, 0.01, 0.0, 0.0, 0.0]), name=cam.name))
    white = np.ones((1, rig.projector.height, rig.projector.width), np.float32)
    with pytest.raises(ValueError, match="distortion"):
        render_reference(scenes.load_scene("wall"), bent, white, spp=1)
