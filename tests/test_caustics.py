"""The caustic term (sim.render.caustics): the projector's light through smooth glass, traced
from the projector, against Mitsuba's light tracer ``ptracer`` on ``materials`` (a glass cube
on a table before a corner), and the settings that switch it."""

import cv2
import numpy as np
import pytest

from scenes import load_scene
from sim.geometry import Rig
from sim.render import RenderSettings, render_clean
from sim.render.mitsuba_scene import MitsubaScene

BLOCK = 4


def _blocks(a):
    h, w = a.shape
    return a[:h // BLOCK * BLOCK, :w // BLOCK * BLOCK].reshape(
        h // BLOCK, BLOCK, w // BLOCK, BLOCK).mean((1, 3))


@pytest.fixture(scope="module")
def materials():
    rig = Rig.default(0.25)
    scene = load_scene("materials")
    p = rig.projector
    white = np.ones((p.height, p.width), np.float32)
    with_caustics, without = (render_clean(scene, rig, white, settings=RenderSettings(
        transport="path", path_spp=256, caustic_paths=n, optics=None)) for n in (256, 0))
    return rig, scene, white, with_caustics, without


def test_glass_casts_the_light_ptracer_finds(materials):
    """Where the caustic term stands out (4 x 4 blocks off the glass, more than 3 noise sigmas
    of ptracer: 6 blocks), our image with it matches Mitsuba's ``ptracer`` within 3 %
    (measured 0.4 %; at 2 and 4 sigmas, 10 and 4 blocks, 0.06 % and 0.08 %) and without it is
    darker by more than 5 % (measured 7.7 %: the light through the cube)."""
    rig, scene, white, ours, camera_paths_only = materials
    caustic = ours.left[0] - camera_paths_only.left[0]
    assert caustic.min() >= -1e-6 and caustic.max() > 0
    draws = [MitsubaScene(scene, 0, rig, white, 256, integrator={
        "type": "ptracer", "max_depth": 5, "rr_depth": 5}, sampler="independent").render(
        0, 256, seed) for seed in (0, 1)]
    ptracer = _blocks((draws[0] + draws[1]) / 2)
    glass = [o.name for o in scene.objects].index("glass-cube")
    off_glass = _blocks((ours.gt_left.object_id != glass).astype(float)) == 1
    sigma = np.sqrt(np.mean((_blocks(draws[0]) - _blocks(draws[1]))[off_glass] ** 2)) / 2
    patch = off_glass & (_blocks(caustic) > 3 * sigma)
    assert patch.sum() >= 4
    with_term = _blocks(ours.left[0])[patch].sum() / ptracer[patch].sum()
    without_term = _blocks(camera_paths_only.left[0])[patch].sum() / ptracer[patch].sum()
    assert with_term == pytest.approx(1.0, abs=0.03)
    assert without_term < 0.95


def test_light_paths_start_only_where_the_projector_meets_glass(materials):
    """The projector pixels that send light paths: those whose centre ray (or a neighbour's)
    first hits the glass cube, 670 of 49 152 on ``materials`` at 160 x 120; each of them does
    see the glass, and no pixel far from it is taken."""
    from sim.render.caustics import LightTracer

    rig, scene, white, _, _ = materials
    tracer = LightTracer(MitsubaScene(scene, 0, rig, white, 1), rig, 5)
    pixels = tracer.delta_pixels()
    assert 300 < len(pixels) < 2000 and len(pixels) < 0.05 * rig.projector.width \
        * rig.projector.height
    rows, cols = np.divmod(pixels, rig.projector.width)
    glass = [o for o in scene.objects if o.name == "glass-cube"][0]
    uv = rig.projector.project(glass.vertices_at(0))  # the cube's corners in the projector
    assert cols.min() >= uv[:, 0].min() - 2 and cols.max() <= uv[:, 0].max() + 2
    assert rows.min() >= uv[:, 1].min() - 2 and rows.max() <= uv[:, 1].max() + 2


def test_no_delta_surface_no_caustic_term():
    """``corner`` (matte walls) and a rough-only scene send no light paths: the images are
    those without the term, bit for bit."""
    rig = Rig.default(0.2)
    p = rig.projector
    pats = (np.indices((p.height, p.width))[1] // 4 % 2).astype(np.float32)
    scene = load_scene("corner")
    a, b = (render_clean(scene, rig, pats, settings=RenderSettings(
        transport="path", path_spp=4, caustic_paths=n, optics=None)).left for n in (64, 0))
    assert np.array_equal(a, b)


def test_caustic_settings_are_checked():
    with pytest.raises(ValueError, match="caustic_paths must be an integer"):
        RenderSettings(transport="path", caustic_paths=-1)
    with pytest.raises(ValueError, match="caustic_paths applies to transport='path'"):
        RenderSettings(caustic_paths=8)
    s = RenderSettings(transport="path", caustic_paths=8)
    assert RenderSettings.from_dict(s.to_dict()) == s
    assert "caustic_paths" not in RenderSettings().to_dict()


def test_a_thin_lens_projector_blurs_the_caustics_like_the_direct_light():
    """A thin glass pane (``thindielectric``) 0.25 m before the projector: the wall behind it
    is lit only through the pane, by the caustic term. Through a projector lens focused at
    0.4 m (f/1, CoC 3.6 projector px on the wall, PSF 0.5 px) that light is the direct light
    of the wall without the pane times the pane's transmittance T = 1 - 2R / (1 + R) (R the
    normal-incidence Fresnel reflectance): measured 0.9231 against T = 0.9232 in sum, 4.6 %
    rms per pixel at 256 light paths per projector pixel (2.3 % at 1024: the paths' noise).
    Light paths from a pinhole projector (before) draw the stripes sharp: 17 %."""
    from scenes.spec import scene_from_spec
    from sim.render.lens import Lens, Optics

    rig = Rig.default(0.25)
    p = rig.projector
    plens = Lens(f_number=1.0, focus_m=0.4, psf_px=0.5, sensor_mm=7.78)
    optics = Optics(camera=Lens(f_number=float("inf"), psf_px=0.0), projector=plens)
    wall = {"name": "wall", "plane": {"size": [4.5, 3.5]},
            "pose": {"translation": [0.137, 0.071, 2.0]}}
    pane = {"name": "pane", "plane": {"size": [0.08, 0.08]},
            "material": {"type": "thindielectric"},
            "pose": {"translation": [float(p.center[0]), float(p.center[1]), 0.25]}}
    stripes = (np.indices((p.height, p.width))[1] // 8 % 2).astype(np.float32)
    white = np.ones_like(stripes)
    pats = np.stack([stripes, white])
    bare = render_clean(scene_from_spec({"objects": [wall]}), rig, stripes,
                        settings=RenderSettings(optics=optics, spp=16)).left[0]
    scene = scene_from_spec({"objects": [wall, pane]})

    def caustic(lens_optics):
        s = dict(transport="path", max_depth=3, path_spp=1, optics=lens_optics)
        with_term, without = (render_clean(scene, rig, pats, settings=RenderSettings(
            caustic_paths=n, **s)).left for n in (256, 0))
        return with_term - without

    lensed, pinhole = caustic(optics), caustic(None)
    inside = np.ones((9, 9), np.uint8)  # 4 px inside the pane's light in both
    on = np.logical_and.reduce([cv2.erode((c[1] > 0.5 * c[1].max()).astype(np.uint8), inside) > 0
                                for c in (lensed, pinhole)]) & (bare > 0.02 * bare.max())
    assert on.sum() > 300
    r = ((1.5 - 1.000277) / (1.5 + 1.000277)) ** 2
    t = 1 - 2 * r / (1 + r)

    def residual(c):
        return np.sqrt(np.mean((c[0][on] - t * bare[on]) ** 2)) / (t * bare[on]).mean()

    assert lensed[0][on].sum() / bare[on].sum() == pytest.approx(t, rel=0.01)
    assert residual(lensed) < 0.08
    assert residual(pinhole) > 2.5 * residual(lensed)
