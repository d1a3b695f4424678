"""The camera's thin lens against Mitsuba's ``thinlens`` sensor: the edge spread of a wall's
stripes for circles of confusion of 0.3 to 4 px (both of the renderer's ways: the small-disk
blur below :data:`APERTURE_MIN_COC`, the sampled aperture above it), and a depth edge seen
through an opened aperture, where a blur by the ground-truth depth cannot see around the
occluder."""

import math

import numpy as np
import pytest

from scenes import load_scene
from sim.geometry import Rig
from sim.render import RenderSettings, render_clean, trace_view
from sim.render.lens import (
    APERTURE_MIN_COC,
    Lens,
    Optics,
    aperture_camera,
    aperture_count,
    aperture_points,
    camera_diameters,
    coc_px,
    small_disk_blur,
)
from sim.render.mitsuba_scene import MitsubaScene

PINHOLE = Lens(f_number=math.inf)


def _lens_for_coc(rig, coc, focus, depth):
    """A lens focused at ``focus`` m whose CoC at ``depth`` m is ``coc`` px."""
    unit = float(coc_px(Lens(f_number=1.0, focus_m=focus), rig.left.f, rig.left.width, depth))
    return Lens(f_number=unit / coc, focus_m=focus)


def _edge_variances(img, edges=None):
    """(variance px^2 of each stripe edge's line spread, the edges' columns): the profile
    along x of rows 10..-10, normalised, each edge's |derivative| taken within -3..+4 px."""
    prof = img[10:-10].mean(0).astype(np.float64)
    hi, lo = np.percentile(prof[20:-20], 95), np.percentile(prof[20:-20], 5)
    prof = (prof - lo) / (hi - lo)
    lsf = np.abs(np.diff(prof))
    x = np.arange(lsf.size) + 0.5
    if edges is None:
        edges = np.nonzero((prof[:-1] - 0.5) * (prof[1:] - 0.5) < 0)[0]
        edges = edges[(edges >= 16) & (edges <= lsf.size - 16)]
    out = []
    for e in edges:
        w = slice(e - 3, e + 5)
        m = (lsf[w] * x[w]).sum() / lsf[w].sum()
        out.append((lsf[w] * (x[w] - m) ** 2).sum() / lsf[w].sum())
    return np.array(out), edges


@pytest.mark.parametrize("coc", [0.3, 0.45, 0.5, 1.0, 2.0, 4.0])  # 0.45 | 0.5: the switch
def test_edge_spread_matches_mitsuba_thinlens(coc):
    """Stripes 13 projector px wide (8.125 camera px: successive edges step 1/8 px in phase) on
    the wall at 1.5 m, focus 0.6 m: the phase-averaged spread of the edges within 5 % of
    Mitsuba's (measured: within 2.0 % at 0.3 to 4 px; the old blur by each pixel's CoC on the
    pixel grid was 0 % wider at 0.3-1 px, i.e. no blur, and 25 % wider at 2 px)."""
    rig = Rig.default(0.25)
    scene = load_scene("wall")
    p = rig.projector
    pats = (np.indices((p.height, p.width))[1] // 13 % 2).astype(np.float32)
    lens = _lens_for_coc(rig, coc, 0.6, 1.5)
    ours = render_clean(scene, rig, pats, settings=RenderSettings(
        spp=64, optics=Optics(camera=lens, projector=PINHOLE))).left[0]
    mi = MitsubaScene(scene, 0, rig, pats, 1024, sampler="independent",
                      camera_lens=lens).render(0, 1024, 0)
    var_mi, edges = _edge_variances(mi)
    var_ours, _ = _edge_variances(ours, edges)
    sharp, _ = _edge_variances(render_clean(scene, rig, pats, settings=RenderSettings(
        spp=64, optics=None)).left[0], edges)
    assert len(edges) >= 12
    assert math.sqrt(var_ours.mean() / var_mi.mean()) == pytest.approx(1.0, abs=0.05)
    assert var_ours.mean() > sharp.mean()  # it blurs, from the smallest circle on
    # per pixel (measured 0.3-0.7 % of the signal, Mitsuba's noise at 1024 spp 0.2-0.7 %)
    m = np.s_[10:-10, 20:-20]
    assert np.abs(ours - mi)[m].mean() / mi[m].mean() < 0.015


@pytest.mark.parametrize("focus, other, spp", [(1.2, 1.8, 16), (1.8, 1.2, 64)])
def test_depth_edge_through_an_open_aperture_matches_mitsuba_thinlens(focus, other, spp):
    """``hand`` (fingers at 1.2 m, wall at 1.8 m), focused on one, the other's CoC 3 px: near
    the fingers' edges the wall is seen past them from part of the lens (focus on the
    fingers), or the blurred fingers spill over the wall (focus on the wall). Within 4 px of a
    depth edge our image differs from Mitsuba's by 5 % of the signal at most (measured at
    Mitsuba 2 x 1024 spp, noise 1.2-1.5 %: 3.8 % and, at spp 64, 3.0 %; a blur by the
    ground-truth depth: 11.0 % and 12.6 %; here Mitsuba has 512 spp, noise about 1.7 %)."""
    import cv2

    rig = Rig.default(0.5)
    scene = load_scene("hand")
    p = rig.projector
    pats = (np.indices((p.height, p.width))[1] // 3 % 2).astype(np.float32)
    lens = _lens_for_coc(rig, 3.0, focus, other)
    r = render_clean(scene, rig, pats, settings=RenderSettings(
        spp=spp, optics=Optics(camera=lens, projector=PINHOLE)))
    mi = MitsubaScene(scene, 0, rig, pats, 512, sampler="independent",
                      camera_lens=lens).render(0, 512, 0)
    z = np.where(np.isfinite(r.gt_left.depth), r.gt_left.depth, 10.0)
    edge = np.zeros(z.shape, np.uint8)
    edge[:, 1:] |= np.abs(np.diff(z, axis=1)) > 0.2
    edge[1:] |= np.abs(np.diff(z, axis=0)) > 0.2
    band = cv2.dilate(edge, np.ones((9, 9), np.uint8)) > 0
    band[:6] = band[-6:] = False
    band[:, :6] = band[:, -6:] = False
    assert band.sum() > 1000
    err = np.abs(r.left[0] - mi)[band].mean() / mi[6:-6, 6:-6].mean()
    assert err < 0.05


def test_aperture_points_stand_for_the_disk():
    """The points' mean is 0 and their second moments are a uniform disk's along x (the
    disparity axis) and y alike, E[x^2] = E[y^2] = r^2 / 4, at every count."""
    for n in (8, 12, 28, 104, 256):
        pts = aperture_points(n)
        assert (pts ** 2).sum(1).max() < 1
        np.testing.assert_allclose(pts.mean(0), 0.0, atol=1e-12)
        np.testing.assert_allclose((pts ** 2).mean(0), 0.25, atol=1e-12)
    assert aperture_count(0.5) == 8 and aperture_count(4.0) > aperture_count(2.0) > 8
    assert all(aperture_count(c) % 4 == 0 for c in np.linspace(0.5, 20, 40))
    with pytest.raises(ValueError, match="multiple of 4"):
        aperture_points(26)


def test_aperture_camera_sees_the_focal_plane_where_the_centre_does():
    """Every aperture point's camera projects a point on the focal plane (camera z = s) where
    the lens centre does, and spreads a point three times farther along the same centre ray
    over the CoC disk of :func:`coc_px`."""
    cam = Rig.default(0.25).right
    lens = Lens(f_number=0.5, focus_m=0.8)

    def world(p_cam):
        return cam.R.T @ (np.asarray(p_cam, np.float64) - cam.t)

    near, far = world([0.1, -0.05, 0.8]), world([0.3, -0.15, 2.4])
    x0 = cam.project(near)
    assert np.allclose(cam.project(far), x0, atol=1e-9)
    spread = []
    for point in aperture_points(16):
        sub = aperture_camera(cam, lens, point)
        assert np.allclose(sub.project(near), x0, atol=1e-9)
        spread.append(sub.project(far))
    radius = np.linalg.norm(np.array(spread) - x0, axis=1)
    want = float(coc_px(lens, cam.f, cam.width, 2.4))
    # the outermost of 16 points (4 spiral points, turned) lies at r = sqrt(3.5 / 4)
    assert 2 * radius.max() == pytest.approx(want * math.sqrt(3.5 / 4), rel=1e-6)


def test_small_disk_blur_adds_the_disks_variance():
    img = np.zeros((1, 9, 9), np.float32)
    img[0, 4, 4] = 1.0
    d = np.full((9, 9), 0.8)
    out = small_disk_blur(img, d)[0]
    x = np.arange(9) - 4
    assert out.sum() == pytest.approx(1.0, abs=1e-6)
    assert (out.sum(0) * x ** 2).sum() == pytest.approx(0.8 ** 2 / 16, rel=1e-5)
    assert small_disk_blur(img, np.zeros((9, 9))) is img
    assert APERTURE_MIN_COC <= 1.0


def test_the_default_lenses_numbers_the_docs_give():
    """docs/render-model.md's table of the default lenses: the camera's CoC 0.17 px at 2.8 m
    and 0.32 px at 0.8 m, the projector's 1.09 projector px at 2.8 m (full size); the
    aperture points 8 at 0.5-1.1 px, 28 at 2, 104 at 4, 256 at most."""
    o = Optics()
    assert coc_px(o.camera, 600.0, 640, 2.8) == pytest.approx(0.1675, abs=5e-4)
    assert coc_px(o.camera, 600.0, 640, 0.8) == pytest.approx(0.3158, abs=5e-4)
    assert coc_px(o.projector, 960.0, 1024, 2.8) == pytest.approx(1.089, abs=1e-3)
    assert [aperture_count(c) for c in (0.5, 1.1, 2.0, 4.0, 50.0)] == [8, 8, 28, 104, 256]


def test_the_default_camera_lens_blurs_every_builtin_scene_under_a_fifth_of_a_pixel():
    """On every built-in scene the default cameras' largest CoC at full size is 0.17 px (the
    far background at 2.8 m), under the 0.5 px from which the aperture is sampled: the
    default renders take the small-disk blur."""
    import scenes

    small, full = Rig.default(0.25), Rig.default(1.0)
    largest = {}
    for name in scenes.builtin_names():
        _, gt = trace_view(load_scene(name), small, "left", spp=1)
        d = camera_diameters(Optics().camera, full.left, gt.depth)
        largest[name] = float(np.nanmax(np.where(np.isfinite(d), d, np.nan), initial=0.0))
    assert max(largest.values()) == pytest.approx(0.1675, abs=1e-3), largest
    assert max(largest.values()) < APERTURE_MIN_COC
