"""Thin-lens optics (sim.render.lens): the CoC formula, sharp at focus, an edge's analytic
profile on a fronto-parallel wall, and the camera blur against Mitsuba's thinlens sensor."""

import math

import numpy as np
import pytest

from experiments.evaluation.subpixel import subpixel_metrics
from scenes import load_scene
from sim.geometry import Rig
from sim.render import RenderSettings, render_clean
from sim.render.lens import Lens, Optics, coc_px, disk_kernel

PINHOLE = Lens(f_number=math.inf)


@pytest.fixture(scope="module")
def rig():
    return Rig.default(0.25)


def test_coc_thin_lens_formula():
    # independent: image distances 1/v = 1/F - 1/z; CoC = A |v - v_s| / v_s on the sensor
    lens = Lens(f_number=2.8, focus_m=1.2, sensor_mm=3.84)
    f_px, w = 600.0, 640
    big_f = f_px * 3.84e-3 / w
    a = big_f / 2.8
    for z in (0.4, 1.2, 3.0):
        v, vs = 1 / (1 / big_f - 1 / z), 1 / (1 / big_f - 1 / 1.2)
        want = a * abs(v - vs) / v / (3.84e-3 / w)
        assert coc_px(lens, f_px, w, z) == pytest.approx(want, rel=1e-9)
    assert coc_px(lens, f_px, w, 1.2) == 0.0
    assert coc_px(PINHOLE, f_px, w, 0.5) == 0.0


def test_disk_kernel_area_and_second_moment():
    k = disk_kernel(6.0)
    assert k.sum() == pytest.approx(1.0, abs=1e-6)
    n = k.shape[0] // 2
    x = np.arange(-n, n + 1)
    # a uniform disk of radius r has E[x^2] = r^2 / 4 (plus 1/12 of the pixel integration)
    assert (k.sum(0) * x**2).sum() == pytest.approx(9.0 / 4 + 1 / 12, rel=0.02)
    assert disk_kernel(0.01).shape == (1, 1)
    for d in np.linspace(0.0, 0.3, 61):  # small disks: never empty (NaN), always sum 1
        k = disk_kernel(d)
        assert np.isfinite(k).all() and k.sum() == pytest.approx(1.0, abs=1e-6), d


def test_in_focus_without_psf_is_byte_identical_to_sharp(rig):
    scene = load_scene("wall")  # exactly at z = 1.5 m, the focus distance
    p = rig.projector
    pats = (np.indices((p.height, p.width))[1] // 4 % 2).astype(np.float32)
    sharp = render_clean(scene, rig, pats, settings=RenderSettings(optics=None))
    o = Optics(camera=Lens(focus_m=1.5), projector=Lens(f_number=2.0, focus_m=1.5,
                                                         sensor_mm=7.78))
    lens = render_clean(scene, rig, pats, settings=RenderSettings(optics=o))
    assert np.array_equal(sharp.left, lens.left) and np.array_equal(sharp.right, lens.right)
    out = render_clean(scene, rig, pats, settings=RenderSettings(
        optics=Optics(camera=Lens(f_number=0.25, focus_m=0.7), projector=PINHOLE)))
    assert not np.allclose(out.left, sharp.left, atol=1e-3)


def _disk_edge(u):
    """Share of a unit-radius disk at x < u (the profile of a step blurred by it)."""
    u = np.clip(u, -1, 1)
    return 0.5 + (u * np.sqrt(1 - u * u) + np.arcsin(u)) / np.pi


def test_camera_defocus_edge_profile_matches_analytic_coc(rig):
    """A vertical step in the pattern on the wall at 1.5 m, camera focused at 0.6 m: each row's
    profile is the disk-blurred step of the analytic CoC (pixel box of 8 x 8 samples)."""
    scene = load_scene("wall")
    p, cam = rig.projector, rig.left
    k = p.width // 2
    pats = (np.arange(p.width)[None, :] >= k).astype(np.float32).repeat(p.height, 0)
    lens = Lens(f_number=0.1, focus_m=0.6)
    c = float(coc_px(lens, cam.f, cam.width, 1.5))
    assert 4 < c < 8
    img = render_clean(scene, rig, pats, settings=RenderSettings(
        spp=64, optics=Optics(camera=lens, projector=PINHOLE))).left[0]
    white = render_clean(scene, rig, np.ones_like(pats), settings=RenderSettings(spp=64)).left[0]
    # the edge: projector column k - 0.5 on the wall plane z = 1.5, seen by the left camera
    zp = 1.5 - p.t[2]
    x_world = (k - 0.5 - (p.width - 1) / 2) / p.focal * zp - p.t[0]
    x_edge = cam.f * x_world / 1.5 + cam.cx
    xs = np.arange(cam.width)
    sub = (np.arange(8) + 0.5) / 8 - 0.5
    want = _disk_edge((xs[:, None] + sub[None, :] - x_edge) / (c / 2)).mean(1)
    row = cam.height // 2
    near = np.abs(xs - x_edge) < c + 2  # lit by the white pattern there
    assert (white[row][near] > 0).all()
    got = np.divide(img[row], white[row], out=np.zeros(cam.width), where=white[row] > 0)
    assert np.abs(got[near] - want[near]).max() < 0.06
    # the same step with a CoC 30 % wider or narrower fits clearly worse
    for f in (0.7, 1.3):
        other = _disk_edge((xs[:, None] + sub[None, :] - x_edge) / (f * c / 2)).mean(1)
        assert np.abs(got[near] - other[near]).max() > 0.06


def test_projector_defocus_grows_away_from_focus(rig):
    """Projector stripes on the wall: their contrast falls as the focus moves away from the
    wall, and at the wall it is that of the PSF alone (cv2.GaussianBlur of the pattern)."""
    import cv2

    scene = load_scene("wall")
    p = rig.projector
    pats = (np.indices((p.height, p.width))[1] // 2 % 2).astype(np.float32)
    row = rig.left.height // 2

    def contrast(optics, blur=0.0):
        img = render_clean(scene, rig, pats, settings=RenderSettings(
            optics=optics, projector_blur=blur)).left[0, row, 20:-20]
        return img.max() - img.min()

    def proj(focus, psf=0.0):
        return Optics(camera=PINHOLE, projector=Lens(f_number=0.5, focus_m=focus, psf_px=psf,
                                                     sensor_mm=7.78))

    values = [contrast(proj(f)) for f in (1.5, 1.0, 0.7, 0.5)]
    assert values[0] == pytest.approx(contrast(None), rel=1e-6)
    assert all(a > b for a, b in zip(values, values[1:], strict=False))
    assert contrast(proj(1.5, psf=1.5)) == pytest.approx(contrast(None, blur=1.5), rel=1e-5)
    assert cv2 is not None


def _disk_share(d, radius):
    """The share of a disk of ``radius`` whose centre is ``d`` past a straight edge that lies
    on the far side of the edge (the analytic circular segment)."""
    h = np.clip(np.abs(d) / radius, 0.0, 1.0)
    segment = (np.arccos(h) - h * np.sqrt(1.0 - h * h)) / np.pi  # beyond distance h
    return np.where(d >= 0, 1.0 - segment, segment)


def test_projector_defocus_of_one_depth_is_the_coc_disk(rig):
    """On the wall, every point at one projector depth (1.5 m), the pattern is convolved with
    its CoC disk: a step edge's profile is the share of the disk past the edge (the analytic
    circular segment), averaged over each camera pixel's sub-samples, within 0.005 of the
    signal (measured 0.0012; what is left: the fine grid's bilinear interpolation); a
    Gaussian of the disk's variance misses by 0.028."""
    p = rig.projector
    plens = Lens(f_number=0.25, focus_m=0.6, psf_px=0.0, sensor_mm=7.78)
    diameter = float(coc_px(plens, p.focal, p.width, 1.5))
    assert 5.0 < diameter < 10.0
    edge = 127.5  # columns 128 and on are lit
    pat = np.zeros((p.height, p.width), np.float32)
    pat[:, 128:] = 1
    c = render_clean(load_scene("wall"), rig, np.stack([pat, np.ones_like(pat)]),
                     settings=RenderSettings(spp=16, optics=Optics(camera=PINHOLE,
                                                                   projector=plens)))
    y = rig.left.height // 2
    ratio = c.left[0, y] / np.maximum(c.left[1, y], 1e-12)
    u = np.arange(rig.left.width, dtype=np.float64)
    offsets = (np.arange(4) + 0.5) / 4 - 0.5  # the 4 x 4 sub-samples along x
    cols = p.focal * (((u[:, None] + offsets) - rig.left.cx) / rig.left.f * 1.5 - 0.05) / 1.5 \
        + (p.width - 1) / 2
    expected = _disk_share(cols - edge, diameter / 2).mean(axis=1)
    near = np.abs(cols.mean(axis=1) - edge) < diameter
    assert near.sum() > 6
    np.testing.assert_allclose(ratio[near], expected[near], atol=0.005)
    # the Gaussian of the same variance (d^2 / 16) is off by more: the disk is the lens's
    from math import erf, sqrt
    sigma = diameter / 4
    gauss = np.array([np.mean([0.5 * (1 + erf((c_ - edge) / (sigma * sqrt(2)))) for c_ in row])
                      for row in cols])
    assert np.max(np.abs(gauss[near] - ratio[near])) > 2 * np.max(np.abs(expected[near]
                                                                         - ratio[near]))


def test_camera_defocus_matches_mitsuba_thinlens(rig):
    from sim.render.mitsuba_scene import MitsubaScene

    scene = load_scene("wall")
    p = rig.projector
    pats = (np.indices((p.height, p.width))[1] // 4 % 2).astype(np.float32)
    lens = Lens(f_number=0.25, focus_m=0.6)  # CoC 2.2 px at the wall
    ours = render_clean(scene, rig, pats, settings=RenderSettings(
        spp=16, optics=Optics(camera=lens, projector=PINHOLE))).left[0]
    sharp = render_clean(scene, rig, pats, settings=RenderSettings(spp=16, optics=None)).left[0]
    ref = MitsubaScene(scene, 0, rig, pats, 512, sampler="independent", camera_lens=lens)
    mi = ref.render(0, 512, 0)
    m = np.s_[4:-4, 4:-4]
    err = np.abs(ours - mi)[m].mean() / mi[m].mean()
    err_sharp = np.abs(sharp - mi)[m].mean() / mi[m].mean()
    # measured: 2.8 % (Mitsuba's noise at 512 spp about 1.7 %; the sampled aperture, about 30
    # points; the image blur of before: 6.6 %) against 23 % for sharp optics
    assert err < 0.05 and err_sharp > 4 * err


def test_subpixel_metrics_against_brute_force():
    rng = np.random.default_rng(0)
    gt = rng.uniform(10, 20, (40, 50))
    est = gt + rng.normal(0, 0.1, gt.shape)
    est[0, :5] = np.nan
    est[1, :5] = gt[1, :5] + 3
    mask = np.ones(gt.shape, bool)
    r = subpixel_metrics(est.astype(np.float32), gt.astype(np.float32), mask)
    e = est.astype(np.float32).astype(np.float64) - gt.astype(np.float32)
    ok = np.isfinite(e) & (np.abs(e) <= 1)
    assert r["within_1px"] == pytest.approx(ok.mean())
    assert r["mean_abs_within_1px"] == pytest.approx(np.abs(e[ok]).mean(), rel=1e-6)
    g = gt.astype(np.float32)[ok]
    b3 = (g % 1 >= 0.3) & (g % 1 < 0.4)
    assert r["bias_per_bin"][3] == pytest.approx(e[ok][b3].mean(), rel=1e-6)
    assert 1.0 <= r["flatness"] < 1.5  # the truth is uniform and the errors unbiased
    locked = subpixel_metrics(np.round(gt).astype(np.float32), gt.astype(np.float32), mask)
    assert locked["flatness"] == math.inf and locked["max_abs_bias"] > 0.4


def test_bad_optics_one_line_errors():
    for kw, text in (({"f_number": 0}, "f_number"), ({"focus_m": -1}, "focus_m"),
                     ({"psf_px": float("nan")}, "psf_px")):
        with pytest.raises(ValueError, match=text):
            Lens(**kw)
    with pytest.raises(ValueError, match="optics must be"):
        RenderSettings(optics="f/4")
    with pytest.raises(ValueError, match="method 'lookup' only"):
        RenderSettings(method="mitsuba", optics=Optics())
    assert "optics" not in RenderSettings(optics=None).to_dict()  # sharp: the old record
    assert RenderSettings(optics=Optics()).to_dict()["optics"]["projector"]["f_number"] == 2.0
    with pytest.raises(ValueError, match="inside the camera's focal length"):
        RenderSettings(optics=Optics(camera=Lens(focus_m=0.001))).check_for(Rig.default(0.25))


def test_default_optics_thin_lens_and_records_round_trip():
    d = RenderSettings()
    assert d.optics == Optics() and d.optics.camera.f_number < math.inf
    assert RenderSettings(method="mitsuba").optics is None  # Mitsuba's projector: a pinhole
    for s in (d, RenderSettings(optics=None), RenderSettings(transport="path", path_spp=9),
              RenderSettings(optics=Optics(camera=PINHOLE, projector=Lens(psf_px=0.7)))):
        assert RenderSettings.from_dict(s.to_dict()) == s
    assert RenderSettings(**d.to_dict()) == d  # a thin-lens record's optics dict is read
    with pytest.raises(ValueError, match="not an Optics record"):
        RenderSettings(optics={"camera": {}})


def test_default_optics_meet_the_subpixel_targets_on_a_slanted_plane_file(tmp_path):
    """Issue 12's check: a plane from a scene file, turned 50 degrees, rendered with the
    default settings and matched by space-time SNB 5x3x3: mean |e| <= 0.1 px, every sub-pixel
    bin's bias within 0.05 px, flat fractional parts; the same plane with sharp optics is
    pixel-locked (its biases and flatness fail the same bounds)."""
    import yaml

    from scenes import slanted_wall
    from scenes.builtin import builtin_spec
    from sim.patterns import pattern_set
    from sim.render import render_capture
    from stereo import spacetime_match

    spec = builtin_spec("wall")
    wall = spec["objects"][0]
    wall["plane"]["size"] = [4.0 / math.cos(math.radians(50)), 3.0]
    wall["pose"]["rotation_deg"] = [0, 50, 0]
    spec["name"] = "plane50"
    path = tmp_path / "plane50.yaml"
    path.write_text(yaml.safe_dump(spec))
    scene = load_scene(str(path))
    assert scene.objects[0].vertices_at(0).tolist() == \
        slanted_wall(50.0).objects[0].vertices_at(0).tolist()
    rig = Rig.default(1.0)
    pats = pattern_set("snb", width=rig.projector.width, height=rig.projector.height)
    results = {}
    for name, settings in (("default", RenderSettings()), ("sharp", RenderSettings(optics=None))):
        cap = render_capture(scene, rig, pats, seed=0, settings=settings, cache=False)
        left, right = (np.asarray(x, np.float32) for x in (cap.left, cap.right))
        est = spacetime_match(left, right, rig.ndisp, window=(5, 3, 3), lr_check=True,
                              subpixel=True)
        g = cap.gt_left[0]
        results[name] = subpixel_metrics(est, g.disparity, g.evaluated)
    d, s = results["default"], results["sharp"]
    assert d["within_1px"] > 0.95 and d["mean_abs_within_1px"] <= 0.1
    assert d["max_abs_bias"] <= 0.05 and d["flatness"] <= 1.5
    assert s["max_abs_bias"] > 0.1 and s["flatness"] > 3


def test_blurred_step_matches_the_analytic_irradiance(rig):
    """A step between projector columns 127 and 128 blurred by a Gaussian of sigma 1 px, on the
    wall at 1.5 m: the light at projector coordinate c is Phi((c - 127.5) / sigma), so each
    camera pixel (spp 16) is the mean of that over its area (the wall maps camera x to
    projector c linearly). A staircase of projector pixels (the nearest pixel of the blurred
    pattern, at the render's 4 x 4 sub-samples: the formula's value) misses it by up to
    0.047; the interpolated render is within 0.01."""
    from math import erf, sqrt

    p = rig.projector
    pat = np.zeros((p.height, p.width), np.float32)
    pat[:, 128:] = 1
    pats = np.stack([pat, np.ones_like(pat)])
    sigma = 1.0
    c = render_clean(load_scene("wall"), rig, pats, settings=RenderSettings(
        spp=16, optics=None, projector_blur=sigma))
    row = rig.left.height // 2
    white = c.left[1, row]
    ratio = np.divide(c.left[0, row], white, out=np.zeros_like(white), where=white > 0)
    # camera x -> wall X = (x - cx) z / f -> projector c = f_p (X - 0.05) / z + (W - 1) / 2
    z = 1.5

    def proj_col(x):
        return p.focal * ((x - rig.left.cx) * z / rig.left.f - 0.05) / z + (p.width - 1) / 2

    phi = np.vectorize(lambda t: 0.5 * (1 + erf(t / sqrt(2))))
    xs = np.arange(rig.left.width)
    sub = (np.arange(64) + 0.5) / 64 - 0.5
    want = phi((proj_col(xs[:, None] + sub[None, :]) - 127.5) / sigma).mean(axis=1)
    near = np.abs(proj_col(xs) - 127.5) < 4  # the ramp, where the two can differ
    assert near.sum() >= 4
    np.testing.assert_allclose(ratio[near], want[near], atol=0.01)



def test_traced_samples_interpolate_blurred_patterns_like_the_plane_shortcut(rig):
    """Every sample of a camera with (negligible) distortion is traced through Mitsuba; on
    `slanted` they must light like the plane shortcut's samples, blurred patterns included
    (a traced sample that took its projector pixel's value instead would be a staircase, up
    to 0.03 of a 0.045 signal here)."""
    import dataclasses

    tiny = np.array([1e-12, 0, 0, 0, 0])
    traced = dataclasses.replace(rig, left=dataclasses.replace(rig.left, dist=tiny),
                                 right=dataclasses.replace(rig.right, dist=tiny))
    p = rig.projector
    x = np.indices((p.height, p.width))[1]
    pats = np.stack([x // 4 % 2, x // 7 % 2]).astype(np.float32)
    scene = load_scene("slanted")
    for settings in (RenderSettings(optics=None, projector_blur=1.0), RenderSettings()):
        a = render_clean(scene, rig, pats, settings=settings)
        b = render_clean(scene, traced, pats, settings=settings)
        np.testing.assert_allclose(b.left, a.left, atol=1e-4)
        np.testing.assert_allclose(b.right, a.right, atol=1e-4)


@pytest.mark.parametrize("option, value, text", [
    ("--projector-psf", "1e6", "wider than the 256 x 192 projector image"),
    ("--camera-psf", "1e9", "wider than the 160 x 120 camera image"),
])
def test_a_psf_wider_than_the_image_is_refused_before_work(tmp_path, capsys, option, value,
                                                           text):
    """A PSF sigma wider than the image would make it flat (and took hours, or all memory):
    one line, exit 2, within a second."""
    import time

    from experiments.cli import main

    t0 = time.perf_counter()
    assert main(["render", "wall", "--pattern", "snb", "--scale", "0.25", option, value,
                 "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert time.perf_counter() - t0 < 30
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and text in err[0] and option in err[0], err
    assert not (tmp_path / "o").exists()


def _defocus_per_level(views, rig, pats, blur, plens):
    """The projector defocus with one lookup per level and view (the rule before levels whose
    disk falls inside a fine pixel shared one): the reference for the shared lookups."""
    import cv2

    from sim.render import lens, renderer
    from sim.render.optics import SMOOTH_UPSAMPLE as up
    from sim.render.pattern_input import binary_planes

    levels, weights, fine_src, fine_psf = renderer.projector_levels(views, rig, pats, blur, plens)
    rad = {}
    for j, d in enumerate(levels):
        k = lens.disk_kernel(up * d)
        fine = fine_psf if k.shape == (1, 1) else np.stack(  # a delta convolves to a copy
            [cv2.filter2D(i, -1, k, borderType=cv2.BORDER_REPLICATE) for i in fine_psf])
        if fine is fine_src and blur <= 0:
            flat = np.ascontiguousarray(pats.reshape(len(pats), -1))
            planes, level_up = binary_planes(flat), 0
        else:
            flat = np.ascontiguousarray(fine.reshape(len(fine), -1))
            planes, level_up = np.zeros(0, np.uint32), up
        for v in views:
            w = weights[v][j]
            if len(levels) > 1 and not w.any():
                continue
            img = views[v][0]._render(flat, planes, level_up, skip=w == 0)
            rad[v] = img * w if v not in rad else rad[v] + img * w
            if len(levels) == 1:
                rad[v] = img
    return rad, levels


@pytest.mark.parametrize("f_number, psf", [(1.4, 0.0), (2.0, 0.5), (4.0, 0.0)])
def test_levels_below_a_fine_pixel_share_one_lookup_bit_for_bit(rig, f_number, psf):
    """The projector defocus looks each image up once per view, however many levels weigh
    it: the same bytes as a lookup per level (a level of a sub-pixel disk included)."""
    from sim.patterns import pattern_set
    from sim.render import renderer
    from sim.render.mitsuba_scene import MitsubaScene
    from sim.render.views import trace_views

    scene = load_scene("corner")
    pats = pattern_set("snb", width=rig.projector.width, height=rig.projector.height).images
    views = dict(zip(("left", "right"), trace_views(MitsubaScene(scene, 0), rig,
                                                    ("left", "right"), 1), strict=True))
    plens = Lens(f_number=f_number, focus_m=0.8, psf_px=psf)
    want, levels = _defocus_per_level(views, rig, pats, 0.0, plens)
    got = renderer.projector_defocus(views, rig, pats, 0.0, plens)
    assert len(levels) >= 2
    for v in views:
        assert got[v].tobytes() == want[v].tobytes()


@pytest.mark.parametrize("diameter", [12.0, 30.0])
def test_a_wide_blur_of_light_is_never_negative(diameter):
    """OpenCV convolves kernels this wide through the DFT, whose round-off left values near
    -1e-16 in the dark (a 3200 x 2400 render with the default lenses was refused for
    "radiance must be finite and >= 0"); the blur equals a direct convolution and is >= 0."""
    from numpy.lib.stride_tricks import sliding_window_view

    from sim.render.lens import blur_images

    img = np.zeros((1, 90, 120), np.float32)
    img[0, :, :60] = 1.0
    img[0, 40:45, 80:85] = 1.0
    out = blur_images(img, diameter, 0.0)
    k = disk_kernel(diameter).astype(np.float64)
    r = k.shape[0] // 2
    padded = np.pad(img[0].astype(np.float64), r, mode="edge")
    direct = np.einsum("ijkl,kl->ij", sliding_window_view(padded, k.shape), k)
    assert out.min() >= 0.0
    np.testing.assert_allclose(out[0], direct, atol=1e-6)


def test_stripe_shortcuts_give_the_full_computations_bytes():
    """Stripes (every row alike) are blurred on a strip of rows and binary patterns go
    through the projector's response as two values; both give the bytes of the full
    computation (cv2 on the whole image, numpy's power on every value)."""
    import cv2

    from sim.render import lens

    rng = np.random.default_rng(3)
    stripes = np.repeat((rng.random(512) > 0.5).astype(np.float32)[None], 384, 0)[None]
    for diameter, psf in ((0.0, 2.0), (2.2, 0.0), (3.3, 2.0), (7.0, 0.5)):
        full = cv2.filter2D(stripes[0], -1, lens.disk_kernel(diameter),
                            borderType=cv2.BORDER_REPLICATE) if diameter else stripes[0]
        if psf:
            full = cv2.GaussianBlur(full, (0, 0), sigmaX=psf, sigmaY=psf,
                                    borderType=cv2.BORDER_REPLICATE)
        assert np.array_equal(lens.blur_images(stripes, diameter, psf)[0],
                              np.maximum(full, 0)), (diameter, psf)
    projector = Rig.default(0.5).projector
    binary = (rng.random((2, 192, 256)) > 0.5).astype(np.float32)
    want = np.power(binary, np.float32(projector.gamma))
    if projector.black_level:
        want = np.float32(projector.black_level) + np.float32(1 - projector.black_level) * want
    assert np.array_equal(projector.response(binary), want.astype(np.float32))
