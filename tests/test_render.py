"""Renderer: exact ground truth, stripe geometry, shadows, agreement with Mitsuba's own
direct-integrator render, dynamic scenes and backend selection (160 x 120 rigs)."""

import os
import platform
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

import scenes
from sim import backend
from sim.geometry import Projector, Rig
from sim.io import read_calib_txt
from sim.render import (
    RenderSettings,
    pattern_images,
    render_capture,
    render_clean,
    render_reference,
    trace_view,
)
from sim.sensor import SensorModel


@pytest.fixture(scope="module")
def rig():
    return Rig.default(scale=0.25)


@pytest.fixture(scope="module")
def odd_rig(rig):
    """Projector with 'irrational' focal and pose, cameras nudged off the scenes' round
    coordinates: no camera sample lands exactly on a projector pixel boundary or passes exactly
    through a mesh edge, so two renderers (or two ray packets) cannot resolve a tie
    differently."""
    nudge = np.array([0.000137, -0.000213, 0.000171])
    return replace(rig, projector=Projector(256, 192, 241.37, t=[-0.0517, -0.0031, -0.002]),
                   left=replace(rig.left, t=rig.left.t + nudge),
                   right=replace(rig.right, t=rig.right.t + nudge))


@pytest.fixture(scope="module")
def random_patterns(rig):
    rng = np.random.default_rng(0)
    return (rng.random((2, rig.projector.height, rig.projector.width)) > 0.5).astype(np.float32)


@pytest.fixture(scope="module")
def clean(rig):
    cache = {}

    def get(name, spp=1):
        if (name, spp) not in cache:
            cache[name, spp] = render_clean(scenes.load_scene(name), rig, None,
                                            settings=RenderSettings(spp=spp))
        return cache[name, spp]
    return get


def test_wall_ground_truth_is_exact(rig, clean, tmp_path):
    c = clean("wall")
    calib = read_calib_txt(rig.write_calib_txt(tmp_path / "calib.txt"))
    f, b, doffs = calib["cam0"][0, 0], calib["baseline"] / 1000.0, calib["doffs"]
    for gt in (c.gt_left, c.gt_right):
        assert gt.valid.all()  # the wall fills the view
        np.testing.assert_allclose(gt.depth, 1.5, rtol=1e-5, atol=0)
        np.testing.assert_allclose(gt.disparity, f * b / gt.depth.astype(np.float64) - doffs,
                                   atol=1e-4)
        np.testing.assert_allclose(gt.normals, np.broadcast_to([0, 0, -1], gt.normals.shape),
                                   atol=1e-6)
        assert set(np.unique(gt.object_id)) == {0}


def test_wall_projector_columns_and_masks_are_analytic(rig, clean):
    gt = clean("wall").gt_left
    h, w = gt.depth.shape
    xs = np.arange(w, dtype=np.float64)
    x_world = (xs - rig.left.cx) / rig.left.f * 1.5
    p = rig.projector
    col = p.focal * (x_world - 0.05) / 1.5 + (p.width - 1) / 2
    lit_cols = (col >= -0.5) & (col < p.width - 0.5)
    np.testing.assert_array_equal(gt.lit, np.broadcast_to(lit_cols, (h, w)))
    np.testing.assert_allclose(gt.proj_col[:, lit_cols],
                               np.broadcast_to(col[lit_cols], (h, lit_cols.sum())), atol=1e-4)
    # the right camera sees wall point x only if x - 0.10 is inside its image
    u_right = rig.right.f * (x_world - 0.10) / 1.5 + rig.right.cx
    np.testing.assert_array_equal(gt.nonoccluded[0], u_right >= -0.5)


def test_stripe_edges_land_where_the_projector_mapping_puts_them(rig):
    p = rig.projector
    stripe = 4
    row = ((np.arange(p.width) // stripe) % 2).astype(np.float32)
    pats = np.stack([np.tile(row, (p.height, 1)), np.ones((p.height, p.width), np.float32)])
    c = render_clean(scenes.load_scene("wall"), rig, pats)  # default settings (spp = 4)
    ratio = np.divide(c.left[0], c.left[1], out=np.zeros_like(c.left[0]), where=c.left[1] > 0)
    y = rig.left.height // 2
    prof = ratio[y]
    # detected edges: 0.5 crossings between neighbouring pixel centres (or exactly on one)
    s = prof - 0.5
    i = np.flatnonzero(s[:-1] * s[1:] < 0)
    on = np.flatnonzero((s[1:-1] == 0) & (s[:-2] * s[2:] < 0)) + 1
    found = np.sort(np.r_[i + (0.5 - prof[i]) / (prof[i + 1] - prof[i]), on])
    # analytic edges: projector column boundaries k * stripe - 0.5 seen at depth 1.5 m
    cb = np.arange(1, p.width // stripe) * stripe - 0.5
    x = (cb - (p.width - 1) / 2) * 1.5 / p.focal + 0.05
    u = rig.left.f * x / 1.5 + rig.left.cx
    u = u[(u > 1) & (u < rig.left.width - 2)]
    assert len(u) > 40 and len(found) == len(u)
    err = np.abs(found[:, None] - u[None, :]).min(1)
    assert err.max() < 0.5
    assert np.abs(u[:, None] - found[None, :]).min(1).max() < 0.5


@pytest.mark.parametrize("name", ["table", "slanted"])
def test_left_pixels_reproject_to_where_the_right_gt_says(rig, clean, name):
    c = clean(name)
    gl, gr = c.gt_left, c.gt_right
    w = gl.depth.shape[1]
    ys, xs = np.nonzero(gl.nonoccluded)
    pts = rig.left.backproject(xs, ys, gl.depth[ys, xs].astype(np.float64))
    uv = rig.right.project(pts)
    np.testing.assert_allclose(uv[:, 1], ys, atol=1e-6)
    # the left GT disparity is the same correspondence
    np.testing.assert_allclose(xs - gl.disparity[ys, xs], uv[:, 0], atol=1e-3)
    ur = uv[:, 0]
    i0 = np.floor(ur).astype(int)
    keep = (i0 >= 1) & (i0 + 2 < w)
    ys, xs, ur, i0 = ys[keep], xs[keep], ur[keep], i0[keep]
    a = ur - i0
    dr = gr.disparity.astype(np.float64)
    oid = gl.object_id[ys, xs]
    same = np.all([gr.object_id[ys, i0 + k] == oid for k in (-1, 0, 1, 2)], axis=0)
    d0, d1 = dr[ys, i0], dr[ys, i0 + 1]
    # where the right disparity is locally linear, interpolating it is exact
    curv = np.maximum(np.abs(dr[ys, i0 - 1] - 2 * d0 + d1), np.abs(d0 - 2 * d1 + dr[ys, i0 + 2]))
    smooth = same & (curv < 1e-3)
    assert smooth.sum() > 0.8 * len(xs)
    residual = ur + (1 - a) * d0 + a * d1 - xs
    assert np.abs(residual[smooth]).max() < 0.01


def _segments_blocked(p0, p1, tri):
    """Brute-force Moller-Trumbore: does segment p0 -> p1 cross any triangle?"""
    out = np.zeros(len(p0), bool)
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    for s in range(0, len(p0), 128):
        d = (p1 - p0)[s:s + 128, None]
        o = p0[s:s + 128, None] - v0[None]
        h = np.cross(d, e2[None])
        a = np.einsum("rtk,tk->rt", h, e1)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = 1.0 / a
            u = f * np.einsum("rtk,rtk->rt", o, h)
            q = np.cross(o, e1[None])
            v = f * np.einsum("rtk,rtk->rt", d, q)
            t = f * np.einsum("tk,rtk->rt", e2, q)
        hit = (np.abs(a) > 1e-15) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6) & (t < 1)
        out[s:s + 128] = hit.any(1)
    return out


def test_projector_shadows_behind_table_objects_match_shadow_rays(rig, clean):
    scene = scenes.load_scene("table")
    gt = clean("table").gt_left
    ys, xs = np.nonzero(gt.valid)
    pts = rig.left.backproject(xs, ys, gt.depth[ys, xs].astype(np.float64))
    n = gt.normals[ys, xs].astype(np.float64)
    p = rig.projector
    cr = p.project(pts)
    inside = ((cr[:, 0] >= -0.5) & (cr[:, 0] < p.width - 0.5) & (cr[:, 1] >= -0.5)
              & (cr[:, 1] < p.height - 0.5))
    facing = ((np.einsum("ij,ij->i", p.center - pts, n) > 0)
              & (np.einsum("ij,ij->i", rig.left.center - pts, n) > 0))
    lit = gt.lit[ys, xs]
    shadow = inside & facing & ~lit
    names = {scene.objects[i].name for i in gt.object_id[ys[shadow], xs[shadow]]}
    assert shadow.sum() >= 30 and {"back-wall", "table-top"} <= names
    # every shadow pixel, every pixel next to a lit/unlit boundary, and a sample of the rest
    lit_img = gt.lit
    boundary = np.zeros_like(lit_img)
    boundary[:, 1:] |= lit_img[:, 1:] != lit_img[:, :-1]
    boundary[1:] |= lit_img[1:] != lit_img[:-1]
    pick = shadow | boundary[ys, xs]
    rng = np.random.default_rng(1)
    pick[rng.choice(len(xs), 400, replace=False)] = True
    pick &= inside & facing
    tri = np.concatenate([o.vertices_at(0)[o.faces] for o in scene.objects])
    blocked = _segments_blocked(pts[pick], np.broadcast_to(p.center, pts[pick].shape), tri)
    np.testing.assert_array_equal(lit[pick], ~blocked)


@pytest.mark.parametrize("name", ["table", "slanted"])
@pytest.mark.parametrize("spp", [1, 4])
def test_lookup_agrees_with_mitsuba_direct_render(odd_rig, name, spp):
    scene = scenes.load_scene(name)
    rng = np.random.default_rng(2)
    pats = (rng.random((2, 192, 256)) > 0.5).astype(np.float32) * 0.7 + 0.1
    # sharp: Mitsuba's projector and cameras are pinholes
    c = render_clean(scene, odd_rig, pats, settings=RenderSettings(spp=spp, optics=None))
    ref_l, ref_r = render_reference(scene, odd_rig, pats, spp=spp)
    for mine, ref in ((c.left, ref_l), (c.right, ref_r)):
        diff = np.abs(mine - ref)
        assert diff.mean() < 1e-4 * ref.max()
        assert (diff > 1e-4 * ref.max()).any(0).mean() < (0.002 if spp == 1 else 0.01)
    # the 'mitsuba' method (parameter update, no reload) gives the same images
    m = render_clean(scene, odd_rig, pats, settings=RenderSettings(spp=spp, method="mitsuba"))
    np.testing.assert_array_equal(m.left, ref_l)
    np.testing.assert_array_equal(m.gt_left.depth, c.gt_left.depth)


def test_supersampling_integrates_over_the_pixel(rig):
    """A wall lit by a half-white projector image: the edge pixel's value at spp 16 is the
    covered fraction of the pixel, which the analytic edge position predicts."""
    p = rig.projector
    edge_col = 127.5  # boundary between projector columns 127 and 128
    pat = np.zeros((p.height, p.width), np.float32)
    pat[:, 128:] = 1
    c = render_clean(scenes.load_scene("wall"), rig, np.stack([pat, np.ones_like(pat)]),
                     settings=RenderSettings(spp=16, optics=None))  # no lens blur
    ratio = np.divide(c.left[0], c.left[1], out=np.zeros_like(c.left[0]),
                      where=c.left[1] > 0)[rig.left.height // 2]
    x = (edge_col - (p.width - 1) / 2) * 1.5 / p.focal + 0.05
    u = rig.left.f * x / 1.5 + rig.left.cx
    k = int(np.floor(u + 0.5))
    covered = (k + 0.5) - u  # fraction of pixel k right of the edge
    assert ratio[k - 1] == pytest.approx(0, abs=1e-6) and ratio[k + 1] == pytest.approx(1)
    assert ratio[k] == pytest.approx(covered, abs=0.125)  # 4 x 4 samples: 1/8 px steps


def test_dynamic_scene_frames_have_their_own_pattern_and_gt(rig, random_patterns):
    scene = scenes.load_scene("table-moving", frames=3)
    assert scene.is_dynamic
    cap = render_capture(scene, rig, random_patterns, sensor=SensorModel(noise=False),
                         settings=RenderSettings(spp=1), cache=False)
    assert cap.n_frames == 3 and list(cap.pattern_index) == [0, 1, 0]
    moving = [i for i, o in enumerate(scene.objects) if o.name == "box-white"][0]
    d0, d1 = cap.gt_left[0], cap.gt_left[1]
    changed = d0.depth != d1.depth
    assert changed.sum() > 20
    near_box = (d0.object_id == moving) | (d1.object_id == moving)
    assert not (changed & ~near_box).any()
    for f in range(3):
        ref = render_clean(scene, rig, random_patterns, frame=f, settings=RenderSettings(spp=1))
        np.testing.assert_array_equal(cap.radiance_left[f], ref.left[f % 2])
        np.testing.assert_array_equal(cap.gt_right[f].disparity, ref.gt_right.disparity)


def test_static_capture_cycles_patterns_with_fresh_noise(rig, random_patterns):
    scene = scenes.load_scene("wall")
    cap = render_capture(scene, rig, random_patterns, n_frames=4, seed=3, cache=False)
    assert list(cap.pattern_index) == [0, 1, 0, 1]
    np.testing.assert_array_equal(cap.radiance_left[0], cap.radiance_left[2])
    assert not np.array_equal(cap.left[0], cap.left[2])  # independent noise per frame
    again = render_capture(scene, rig, random_patterns, n_frames=4, seed=3, cache=False)
    assert again.left.tobytes() == cap.left.tobytes()
    assert cap.redraw(seed=4).left.tobytes() != cap.left.tobytes()
    assert not np.array_equal(cap.left, cap.right)


def test_ambient_is_the_albedo_and_textures_show(rig):
    sharp = RenderSettings(optics=None)  # the lens would blur the albedo across edges
    c = render_clean(scenes.load_scene("slanted"), rig, None, settings=sharp)
    gt = c.gt_left
    albedo = np.array([o.albedo for o in scenes.load_scene("slanted").objects])
    interior = np.zeros_like(gt.valid)
    interior[1:-1, 1:-1] = True
    for k in (-1, 0, 1):
        for j in (-1, 0, 1):
            interior &= np.roll(np.roll(gt.object_id, k, 0), j, 1) == gt.object_id
    inner = interior & gt.valid
    np.testing.assert_allclose(c.ambient_left[inner], albedo[gt.object_id[inner]], rtol=1e-6)
    assert np.all(c.left == 0)  # projector off
    tex = render_clean(scenes.load_scene("wall-textured"), rig, None, settings=sharp).ambient_left
    assert tex.std() > 0.02 and tex.max() <= 0.8 + 1e-6


def test_pattern_and_input_validation(rig):
    with pytest.raises(ValueError, match="1024x768"):
        pattern_images(np.zeros((1, 768, 1024)), rig)
    for bad in (-1.0, np.nan, np.inf):
        pats = np.ones((2, 192, 256), np.float32)
        pats[1, 100, 7] = bad
        with pytest.raises(ValueError, match="finite and >= 0"):
            pattern_images(pats, rig)
    assert pattern_images(np.ones((192, 256)), rig).shape == (1, 192, 256)
    with pytest.raises(ValueError):
        RenderSettings(spp=3)
    with pytest.raises(ValueError):
        RenderSettings(method="path")
    with pytest.raises(ValueError):
        render_clean("wall", rig, None)
    with pytest.raises(ValueError):
        trace_view(scenes.load_scene("wall"), rig, "middle")


def test_backend_finds_a_usable_llvm_and_honours_the_override(rig, monkeypatch):
    lib = backend.find_libllvm()
    if lib is not None:
        assert backend._llvm_version(lib) in backend.ACCEPTED_LLVM
    for name, v in (("libLLVM.so.19.1", 19), ("libLLVM-15.so.1", 15), ("libLLVM-14.so", 14)):
        assert backend._llvm_version(f"/usr/lib/x86_64-linux-gnu/{name}") == v
    assert 14 not in backend.ACCEPTED_LLVM and 15 not in backend.ACCEPTED_LLVM
    tiny = Rig.default(scale=0.05)
    scene = scenes.load_scene("wall")
    default = render_clean(scene, tiny, None, settings=RenderSettings(spp=1))
    monkeypatch.setenv(backend.ENV_VARIANT, "scalar_rgb")
    try:
        backend.reset()
        assert backend.variant() == "scalar_rgb"
        scalar = render_clean(scene, tiny, None, settings=RenderSettings(spp=1))
        monkeypatch.setenv(backend.ENV_VARIANT, "no_such_variant")
        with pytest.raises(ValueError, match="no_such_variant"):
            backend.reset()
    finally:
        monkeypatch.delenv(backend.ENV_VARIANT)
        backend.reset()
    np.testing.assert_allclose(scalar.gt_left.depth, default.gt_left.depth, rtol=1e-9)
    np.testing.assert_array_equal(scalar.gt_left.lit, default.gt_left.lit)
    np.testing.assert_array_equal(scalar.gt_right.nonoccluded, default.gt_right.nonoccluded)


def test_distorted_camera_ground_truth_reprojects_to_pixel_centres(rig):
    import cv2

    k = rig.left.K
    cam = replace(rig.left, dist=np.array([-0.15, 0.03, 0.0005, -0.0005, 0.0]))
    drig = replace(rig, left=cam)
    c = render_clean(scenes.load_scene("wall"), drig, None, settings=RenderSettings(spp=4))
    gt = c.gt_left
    assert gt.valid.all()
    np.testing.assert_allclose(gt.depth, 1.5, rtol=1e-5)
    # the pixel's ray, undistorted by OpenCV, meets the wall where the projector column says
    ys, xs = np.mgrid[0:cam.height, 0:cam.width]
    pix = np.c_[xs.ravel(), ys.ravel()].astype(np.float64).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    ab = cv2.undistortPoints(pix, k, cam.dist, criteria=crit).reshape(-1, 2)
    p = drig.projector
    col = p.focal * (ab[:, 0] * 1.5 - 0.05) / 1.5 + (p.width - 1) / 2
    lit = gt.lit.ravel()
    assert lit.mean() > 0.8
    np.testing.assert_allclose(gt.proj_col.ravel()[lit], col[lit], atol=1e-3)
    # the right camera has no distortion: its view of the wall is unchanged
    ref = render_clean(scenes.load_scene("wall"), rig, None, settings=RenderSettings(spp=4))
    np.testing.assert_array_equal(c.gt_right.depth, ref.gt_right.depth)


def test_projector_defocus_blurs_an_edge_like_a_gaussian(rig):
    from math import erf, sqrt

    p = rig.projector
    pat = np.zeros((p.height, p.width), np.float32)
    pat[:, 128:] = 1
    sigma = 3.0
    c = render_clean(scenes.load_scene("wall"), rig, np.stack([pat, np.ones_like(pat)]),
                     settings=RenderSettings(spp=16, projector_blur=sigma))
    y = rig.left.height // 2
    ratio = np.divide(c.left[0, y], c.left[1, y], out=np.zeros(rig.left.width, np.float32),
                      where=c.left[1, y] > 0)
    u = np.arange(rig.left.width, dtype=np.float64)
    col = p.focal * ((u - rig.left.cx) / rig.left.f * 1.5 - 0.05) / 1.5 + (p.width - 1) / 2
    near = np.abs(col - 127.5) < 4 * sigma
    expected = np.array([0.5 * (1 + erf((c_ - 127.5) / (sigma * sqrt(2)))) for c_ in col])
    assert near.sum() > 10
    np.testing.assert_allclose(ratio[near], expected[near], atol=0.05)


@pytest.mark.parametrize("name,view", [("table", "left"), ("hand", "right")])
def test_plane_shortcut_equals_tracing_every_sample(odd_rig, monkeypatch, name, view):
    """Sub-samples of pixels inside one triangle are mapped through its plane, those at
    triangle seams and the image border through the neighbourhood's triangles, instead of
    being traced; tracing all of them must give the same images."""
    from sim.render import shortcuts

    scene = scenes.load_scene(name)
    pats = (np.random.default_rng(3).random((2, 192, 256)) > 0.5).astype(np.float32)
    lt, _ = trace_view(scene, odd_rig, view, spp=4)
    h, w = lt.shape
    assert (lt.tables.tri >= 0).mean() > 0.5
    seam_y, seam_x = np.divmod(lt.tables.seam, w)
    on_border = (seam_x == 0) | (seam_y == 0) | (seam_x == w - 1) | (seam_y == h - 1)
    assert on_border.sum() > 100 and (~on_border).sum() > 100  # sphere / finger seams
    assert len(lt.tables.sel) < 0.1 * h * w

    def trace_every_pixel(*args):  # outputs cls, tri, scale: every pixel TRACED
        cls, tri, scale = args[-3:]
        cls.fill(shortcuts.TRACED)
        tri.fill(-1)
        scale.fill(0.0)

    monkeypatch.setattr(shortcuts, "pixel_classes", trace_every_pixel)
    traced, _ = trace_view(scene, odd_rig, view, spp=4)
    assert (traced.tables.tri >= 0).sum() == 0 and len(traced.tables.seam) == 0
    np.testing.assert_allclose(lt.render(pats), traced.render(pats), atol=1e-6)
    np.testing.assert_allclose(lt.ambient, traced.ambient, atol=1e-6)


_FAULTS_SCRIPT = """
import resource, sys
import numpy as np
from sim.render import tuning
tuning.keep_freed_memory()
def capture_like():  # 24 arrays of 1.2 MB, written, then freed (one capture's outputs)
    arrays = [np.empty(300_000, np.float32) for _ in range(24)]
    for a in arrays:
        a.fill(1.0)
for _ in range(3):
    capture_like()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
capture_like()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc",
                    reason="glibc's malloc only")
def test_freed_capture_memory_is_reused_not_faulted_in_again():
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    env.pop("ACTIVESTEREO_KEEP_FREED_MEMORY", None)
    out = subprocess.run([sys.executable, "-c", _FAULTS_SCRIPT], capture_output=True, text=True,
                         env=env, check=True)
    pages = 24 * 300_000 * 4 // 4096
    assert int(out.stdout.split()[-1]) < 0.05 * pages  # the freed pages came back, no new ones


def test_keep_freed_memory_can_be_turned_off(monkeypatch):
    from sim.render import tuning as render_mod

    calls = []

    class Libc:
        def mallopt(self, param, value):
            calls.append((param, value))

    monkeypatch.setattr(render_mod.ctypes, "CDLL", lambda *a: Libc())
    monkeypatch.setattr(render_mod.sys, "platform", "linux")
    monkeypatch.setenv("ACTIVESTEREO_KEEP_FREED_MEMORY", "0")
    monkeypatch.setattr(render_mod, "_memory_kept", False)
    render_mod.keep_freed_memory()
    assert calls == []
    monkeypatch.setenv("ACTIVESTEREO_KEEP_FREED_MEMORY", "1")
    monkeypatch.setattr(render_mod, "_memory_kept", False)
    render_mod.keep_freed_memory()
    render_mod.keep_freed_memory()  # once per process
    assert calls == [(-3, 32 << 20), (-1, 256 << 20)]  # M_MMAP_THRESHOLD, M_TRIM_THRESHOLD


def test_gomp_spin_default_keeps_a_user_value():
    code = "import os, sim; print(os.environ['GOMP_SPINCOUNT'])"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    env.pop("GOMP_SPINCOUNT", None)
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          check=True).stdout.strip() == "30000"
    env["GOMP_SPINCOUNT"] = "7"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          check=True).stdout.strip() == "7"


def test_binary_pattern_bits_match_numpy():
    from sim.render.pattern_input import binary_planes

    rng = np.random.default_rng(4)
    flat = (rng.random((5, 3000)) > 0.5).astype(np.float32)
    ref = sum((flat[t] == 1).astype(np.uint32) << t for t in range(5))
    np.testing.assert_array_equal(binary_planes(flat), ref)
    grey = flat.copy()
    grey[3, 1234] = 0.5
    assert binary_planes(grey).size == 0  # not binary: the lookup gathers the floats
    assert binary_planes(np.zeros((33, 10), np.float32)).size == 0  # more than 32 planes


def test_lookup_is_linear_in_the_pattern_on_both_paths(odd_rig, random_patterns):
    """Binary patterns go through their packed bits, others through the float images: half a
    binary pattern must give exactly half its radiance."""
    lt, _ = trace_view(scenes.load_scene("table"), odd_rig, "left", spp=4)
    binary = lt.render(random_patterns)
    half = lt.render(random_patterns * np.float32(0.5))
    assert binary.max() > 0.01
    np.testing.assert_array_equal(half, binary * np.float32(0.5))


def test_only_edges_and_textures_are_ray_traced_per_sample():
    """The pixel classes of docs/render-model.md: on the untextured built-in scenes all but a
    few percent of the pixels take a triangle's exact map (PLANE, or a seam's nearest
    triangle); a textured object is traced at every pixel."""
    small = Rig.default(scale=0.25)
    for name in scenes.builtin_names():
        transport, _ = trace_view(scenes.load_scene(name), small, "left")
        t, n = transport.tables, transport.shape[0] * transport.shape[1]
        plane, seam, traced = (t.tri >= 0).sum() / n, len(t.seam) / n, len(t.sel) / n
        assert plane + seam + traced == pytest.approx(1.0), name
        if name == "wall-textured":
            assert traced == 1.0
        else:  # measured at 160 x 120: 0-8.4 % (at 640 x 480: 0-2.6 %)
            assert traced < 0.10 and plane > 0.8, (name, plane, seam, traced)


def test_at_the_default_size_under_three_percent_of_pixels_are_traced():
    """docs/render-model.md's shares at 640 x 480 (left view): on every untextured built-in
    scene under 3 % of the pixels trace their samples (measured 0 % on `wall` to 2.6 % on
    `table`), the edges being a smaller share of a larger image."""
    full = Rig.default(scale=1.0)
    for name in scenes.builtin_names():
        if name == "wall-textured":
            continue
        transport, _ = trace_view(scenes.load_scene(name), full, "left")
        traced = len(transport.tables.sel) / (transport.shape[0] * transport.shape[1])
        assert traced < 0.03, (name, traced)
