"""The per-pixel lens kernels (sim/render/lens_kernels.py) against numpy's evaluation of the
formulas they implement, bit for bit; and the stripe-defocus path (sim/render/stripes.py)
against the per-level lookups it replaces, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from scenes import load_scene
from sim.geometry import Rig
from sim.render import lens


def _coc_numpy(lens_, focal_px, width_px, z):
    z = np.asarray(z, np.float64)
    big_f = lens_.check_focus(focal_px, width_px)
    s, a = lens_.focus_m, lens_.aperture_m(focal_px, width_px)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = focal_px * a * np.abs(1.0 / z - 1.0 / s) * s / (s - big_f)
    return np.where(z > 0, c, np.nan)


def _levels_numpy(diam, levels):
    d = np.nan_to_num(np.asarray(diam, np.float64), nan=levels[0])
    if len(levels) == 1:
        return np.zeros(d.shape, np.int64), np.zeros(d.shape, np.float32)
    k = np.clip(np.searchsorted(levels, d, side="right") - 1, 0, len(levels) - 2)
    t = np.clip((d - levels[k]) / (levels[k + 1] - levels[k]), 0.0, 1.0)
    return k, t.astype(np.float32)


def _small_blur_numpy(images, diam):
    e = (np.nan_to_num(diam, nan=0.0) ** 2 / 32.0).astype(np.float32)
    out = np.array(images, np.float32)
    for axis in (2, 1):
        pad = [(0, 0)] * 3
        pad[axis] = (1, 1)
        edged = np.pad(out, pad, mode="edge")
        before = edged[:, :, :-2] if axis == 2 else edged[:, :-2, :]
        after = edged[:, :, 2:] if axis == 2 else edged[:, 2:, :]
        out += e * (before + after - 2 * out)
    return np.maximum(out, np.float32(0.0))


def _projector_depths_numpy(cam, projector, depth):
    h, w = depth.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    z = np.where(np.isfinite(depth), depth, 1.0).astype(np.float64)
    zp = cam.backproject(xs, ys, z) @ projector.R[2] + projector.t[2]
    return np.where(np.isfinite(depth), zp, np.inf)


def test_coc_and_level_pairs_match_numpy_bit_for_bit():
    rng = np.random.default_rng(3)
    z = np.concatenate([rng.uniform(0.3, 6.0, 4995), [0.0, -1.0, np.inf, np.nan, 1.5]])
    lens_ = lens.Lens(f_number=1.4, focus_m=1.5)
    got = lens.coc_px(lens_, 600.0, 640, z)
    assert got.tobytes() == _coc_numpy(lens_, 600.0, 640, z).tobytes()
    assert float(lens.coc_px(lens_, 600.0, 640, 1.5)) == 0.0
    for levels in (np.array([0.25]), lens.defocus_levels(got)):
        diam = got.reshape(50, -1)
        k, t = lens.level_weights(diam, levels)
        k0, t0 = _levels_numpy(diam, levels)
        assert np.array_equal(k, k0) and t.tobytes() == t0.tobytes()


def test_small_disk_blur_matches_numpy_bit_for_bit():
    rng = np.random.default_rng(4)
    img = rng.uniform(0, 1, (3, 37, 53)).astype(np.float32)
    img[:, :, 20:] = 0.0  # dark regions: the clamp at 0
    diam = rng.uniform(0, 0.5, (37, 53))
    diam[5, 5] = np.nan
    assert lens.small_disk_blur(img, diam).tobytes() == _small_blur_numpy(img, diam).tobytes()
    assert lens.small_disk_blur(img, np.zeros((37, 53))) is img


@pytest.mark.parametrize("rotated", [False, True])
def test_projector_depths_match_numpy(rotated):
    """Bit for bit on the default rig (axis-aligned rotations); within 1e-12 m where numpy's
    matmul may fuse a rotated frame's multiply-adds."""
    import cv2

    from sim.geometry import Camera

    rig = Rig.default(0.25)
    cam = rig.left
    if rotated:
        rot = cv2.Rodrigues(np.radians([3.0, -7.0, 2.0]))[0]
        cam = Camera(cam.K, cam.width, cam.height, R=rot, t=cam.t + 0.01, name=cam.name)
    rng = np.random.default_rng(5)
    depth = rng.uniform(0.5, 3.0, (cam.height, cam.width)).astype(np.float32)
    depth[::7, ::5] = np.inf
    got = lens.projector_depths(cam, rig.projector, depth)
    want = _projector_depths_numpy(cam, rig.projector, depth)
    assert np.array_equal(np.isinf(got), np.isinf(want))
    if rotated:
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    else:
        assert got.tobytes() == want.tobytes()


def _defocus(scene_name, family, settings, stripes: bool, monkeypatch):
    from sim.patterns import pattern_set
    from sim.render import render_clean, renderer

    rig = Rig.default(0.25)
    pats = pattern_set(family, width=rig.projector.width, height=rig.projector.height)
    with monkeypatch.context() as m:
        if not stripes:
            m.setattr(renderer, "_stripes", lambda p, b: False)
        return render_clean(load_scene(scene_name), rig, pats, settings=settings)


@pytest.mark.parametrize("scene_name, family, optics", [
    ("table", "snb", "default"), ("hand", "gray", "default"), ("wall", "snb", "default"),
    ("table", "snb", "sharp projector lens"), ("hand", "snb", "open camera"),
    ("table", "snb", "path"), ("hand", "snb", "open camera, path")])
def test_stripe_defocus_is_the_per_level_lookup_bit_for_bit(scene_name, family, optics,
                                                            monkeypatch):
    """Stripe patterns take one pass per view over one row per level; the full per-level
    lookups give the same bytes (seams and traced pixels included, a sharp projector level
    looked up nearest, the camera's aperture sampled, and a path render's jittered
    sub-samples, with the aperture sampled too)."""
    from sim.render import RenderSettings
    from sim.render.lens import Lens, Optics

    settings = {"default": RenderSettings(),
                "sharp projector lens": RenderSettings(optics=Optics(projector=Lens(
                    f_number=1.4, psf_px=0.0, sensor_mm=7.78))),
                # CoC 0.9 px on the hand at this size: the aperture sampled
                "open camera": RenderSettings(optics=Optics(camera=Lens(
                    f_number=0.5, focus_m=0.6, psf_px=0.5))),
                "path": RenderSettings(transport="path", path_spp=16),
                "open camera, path": RenderSettings(transport="path", path_spp=8, optics=Optics(
                    camera=Lens(f_number=0.5, focus_m=0.6, psf_px=0.5)))}[optics]
    fast = _defocus(scene_name, family, settings, True, monkeypatch)
    slow = _defocus(scene_name, family, settings, False, monkeypatch)
    for a, b in ((fast.left, slow.left), (fast.right, slow.right)):
        assert a.tobytes() == b.tobytes()


def test_rows_alike_tells_stripes_from_dots():
    from sim.patterns import pattern_set
    from sim.render.stripes import rows_alike

    snb = pattern_set("snb", width=256, height=192).images
    dots = pattern_set("dots", width=256, height=192, seed=0).images
    assert rows_alike(snb) and not rows_alike(dots)
    assert not rows_alike(snb[:, :8])  # too short for the blur's strip of rows
