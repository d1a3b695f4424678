"""Structured-light decoding against analytic renders, OpenCV contrib and direct algebra."""

import math

import cv2
import numpy as np
import pytest

from stereo.decoding import (
    BinaryCode,
    PhaseCode,
    decode_binary,
    decode_phase,
    decode_sequence,
    depth_from_columns,
    gray_bits,
    gray_lookup,
    match_columns,
    pair_table,
    pinhole_rays,
    xor_bits,
)

H, W = 40, 48
BLACK_LEVEL, AMBIENT = 0.02, 0.01


def plane_u(dx=0.0, dy=0.0, a=1.6, b=0.1, c=3.2, h=H, w=W):
    """Projector column seen at camera point (x + dx, y + dy): a plane u = a x + b y + c."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    return a * (x + dx) + b * (y + dy) + c


def footprint_u(n=8, **kw):
    """(n*n, H, W): u at n x n sub-samples over each camera pixel's square footprint."""
    offs = (np.arange(n) + 0.5) / n - 0.5
    return np.stack([plane_u(dx, dy, **kw) for dy in offs for dx in offs])


def albedo_map(shadow=True):
    y, x = np.mgrid[0:H, 0:W].astype(np.float64)
    alb = 0.3 + 0.7 * (0.5 + 0.5 * np.sin(0.31 * x) * np.cos(0.23 * y))
    if shadow:
        alb[10:18, 5:15] = 0.0
    return alb


def light(value, albedo):
    """Camera signal of a projected value in [0, 1]: linear projector and camera."""
    return albedo * (BLACK_LEVEL + (1 - BLACK_LEVEL) * value) + AMBIENT


def binary_stack(bits, stripe_px, albedo, *, inverses=True, noise=0.003, seed=0, us=None):
    """Frames of a binary code seen through footprint_u: each plane (then its inverse), then
    white, black. Returns float32 (T, H, W), the code and the centre u."""
    us = footprint_u() if us is None else us
    stripe = np.floor((us + 0.5) / stripe_px).astype(np.int64)
    inside = (stripe >= 0) & (stripe < bits.shape[1])
    idx = np.clip(stripe, 0, bits.shape[1] - 1)
    frames = []
    for plane in bits:
        on = np.where(inside, plane[idx], 0)
        frames.append(light(on.mean(0), albedo))
        if inverses:
            frames.append(light(np.where(inside, 1 - on, 0).mean(0), albedo))
    frames += [light(inside.mean(0), albedo), light(0.0, albedo)]
    rng = np.random.default_rng(seed)
    stack = np.stack(frames) + rng.normal(0, noise, (len(frames), H, W))
    n = bits.shape[0]
    step = 2 if inverses else 1
    code = BinaryCode(tuple(range(0, step * n, step)),
                      tuple(range(1, 2 * n, 2)) if inverses else (),
                      white=step * n, black=step * n + 1,
                      lookup=gray_lookup(bits.shape[1], n), stripe_px=stripe_px)
    return stack.astype(np.float32), code


def edge_distance(u, stripe_px):
    e = (u + 0.5) / stripe_px
    return np.abs(e - np.rint(e)) * stripe_px


# ---------------------------------------------------------------------------------------------
# Gray code tables
# ---------------------------------------------------------------------------------------------

def test_gray_tables_are_the_reflected_gray_code():
    bits = gray_bits(48)
    assert bits.shape == (6, 48) and bits.dtype == np.uint8
    assert (np.abs(np.diff(bits.astype(int), axis=1)).sum(0) == 1).all()  # one bit per step
    words = (bits.astype(np.int64) << np.arange(5, -1, -1)[:, None]).sum(0)
    table = gray_lookup(48)
    assert table.shape == (64,) and table.dtype == np.int64
    assert (table[words] == np.arange(48)).all()
    assert (np.sort(table[table >= 0]) == np.arange(48)).all() and (table < 0).sum() == 16
    assert gray_lookup(1).tolist() == [0, -1] and gray_lookup(5, 4).shape == (16,)
    base = 4  # Gupta et al.: the planes coarser than the base XOR it, the rest as they are
    want = bits ^ np.where(np.arange(6)[:, None] < base, bits[base][None, :], 0)
    assert (xor_bits(48, base) == want).all()


# ---------------------------------------------------------------------------------------------
# Binary decoding
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("stripe_px", [1, 2, 3])
@pytest.mark.parametrize("inverses", [True, False])
def test_gray_decode_matches_the_analytic_stripe(stripe_px, inverses):
    albedo = albedo_map()
    n_stripes = -(-90 // stripe_px)
    stack, code = binary_stack(gray_bits(n_stripes), stripe_px, albedo, inverses=inverses)
    d = decode_binary(stack, code)
    u = plane_u()
    truth = np.floor((u + 0.5) / stripe_px)
    lit = albedo > 0
    assert (d.shadow == ~lit).all()
    assert not d.valid[~lit].any() and (d.stripe[~lit] == -1).all()
    assert np.isnan(d.column[~lit]).all() and (d.confidence[~lit] == 0).all()
    far = lit & (edge_distance(u, stripe_px) > 0.2)
    assert d.valid[far].mean() > 0.95
    ok = far & d.valid
    assert (d.stripe[ok] == truth[ok]).all()
    assert (np.abs(d.stripe[d.valid] - truth[d.valid]) <= 1).all()
    centre = (d.stripe + 0.5) * stripe_px - 0.5
    assert np.array_equal(d.column[d.valid], centre[d.valid].astype(np.float32))
    assert d.stripe.dtype == np.int32 and d.column.dtype == np.float32
    assert (d.confidence[d.valid] >= 5 / 255).all()
    for again in (decode_binary(stack, code), decode_binary(stack.astype(np.float64), code),
                  decode_binary(np.asfortranarray(stack), code)):  # same bytes
        assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(d, again, strict=True))


def test_confidence_is_the_smallest_bit_margin():
    bits = gray_bits(64)
    stack, code = binary_stack(bits, 2, albedo_map(shadow=False), noise=0.0)
    d = decode_binary(stack, code)
    margins = np.abs(stack[0:12:2] - stack[1:12:2]).min(0)
    assert np.allclose(d.confidence, margins, atol=1e-7)
    strict = decode_binary(stack, code, white_threshold=0.2)
    assert strict.valid.sum() < d.valid.sum()
    assert (strict.valid == (d.valid & (d.confidence >= 0.2 - 1e-6))).all()


@pytest.mark.parametrize("base_stripe", [2, 4])
def test_xor_codes_decode_to_the_gray_stripes(base_stripe):
    albedo = albedo_map()
    gray = gray_bits(48)
    base = gray.shape[0] - base_stripe.bit_length() + 1  # XOR-02: last plane; XOR-04: next
    # Gupta et al.: the planes coarser than the base XOR it; the base (and, for XOR-04, the
    # finer plane) projected as they are
    projected = gray ^ np.where(np.arange(gray.shape[0])[:, None] < base, gray[base], 0)
    assert (np.diff(np.flatnonzero(np.diff(projected[base].astype(int)))) == base_stripe).all()
    # their narrowest stripes: 1 stripe for XOR-02, 2 for XOR-04 (as the Gray code's)
    runs = [np.diff(np.flatnonzero(np.diff(p.astype(int)))) for p in projected]
    assert min(r.min() for r in runs if r.size) == base_stripe // 2
    stack_g, code_g = binary_stack(gray, 2, albedo)
    stack_x, code_x = binary_stack(projected, 2, albedo)
    code_x = BinaryCode(code_x.planes, code_x.inverses, code_x.white, code_x.black,
                        xor_base=base, lookup=code_x.lookup, stripe_px=2)
    dg, dx = decode_binary(stack_g, code_g), decode_binary(stack_x, code_x)
    both = dg.valid & dx.valid
    assert both.sum() > 0.9 * dg.valid.sum()
    assert (dg.stripe[both] == dx.stripe[both]).all()
    far = (edge_distance(plane_u(), 2) > 0.2) & (albedo > 0)
    assert (dx.valid[far]).mean() > 0.95


def _opencv_scene(seed=3):
    """OpenCV's generate() for a 48 x 20 projector, seen through a known map, 8-bit."""
    pw, ph = 48, 20
    pattern = cv2.structured_light.GrayCodePattern.create(pw, ph)
    ok, images = pattern.generate()
    assert ok and len(images) == 2 * (6 + 5)
    black, white = pattern.getImagesForShadowMasks(np.zeros((ph, pw), np.uint8),
                                                   np.zeros((ph, pw), np.uint8))
    h, w = 44, 64
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    u = 0.7 * x + 0.05 * y + 1.2  # projector column and row; bilinear in both
    v = 0.42 * y + 0.03 * x + 0.4
    j0, i0 = np.floor(u).astype(int), np.floor(v).astype(int)
    wu, wv = u - j0, v - i0
    inside = (j0 >= 0) & (j0 + 1 < pw) & (i0 >= 0) & (i0 + 1 < ph)
    j0, i0 = np.clip(j0, 0, pw - 2), np.clip(i0, 0, ph - 2)
    albedo = np.clip(0.03 + 1.1 * x / w, 0, 1) * (0.8 + 0.2 * np.cos(0.4 * y))
    rng = np.random.default_rng(seed)

    def see(img):
        top = (1 - wu) * img[i0, j0] + wu * img[i0, j0 + 1]
        bottom = (1 - wu) * img[i0 + 1, j0] + wu * img[i0 + 1, j0 + 1]
        seen = (1 - wv) * top + wv * bottom
        value = albedo * np.where(inside, seen, 0.0) + 6 + rng.normal(0, 1.5, (h, w))
        return np.clip(np.rint(value), 0, 255).astype(np.uint8)

    cams = [see(img.astype(np.float64)) for img in images]
    return pattern, cams, see(white.astype(np.float64)), see(black.astype(np.float64))


def test_opencv_gray_code_pattern_reference():
    pattern, cams, white, black = _opencv_scene()
    h, w = white.shape
    shadow_cv = ~(np.abs(white.astype(int) - black.astype(int)) > 40)  # computeShadowMasks
    ok_cv = np.zeros((h, w), bool)
    col_cv = np.full((h, w), -1)
    row_cv = np.full((h, w), -1)
    for yy in range(h):
        for xx in range(w):
            error, (px, py) = pattern.getProjPixel(cams, xx, yy)  # True on error
            ok_cv[yy, xx] = not error and not shadow_cv[yy, xx]
            col_cv[yy, xx], row_cv[yy, xx] = px, py
    stack = np.stack([*cams, white, black]).astype(np.float32) / 255
    n_col, n_row = 6, 5
    cols = BinaryCode(tuple(range(0, 2 * n_col, 2)), tuple(range(1, 2 * n_col, 2)), white=22,
                      black=23, lookup=gray_lookup(48, n_col))
    rows = BinaryCode(tuple(range(2 * n_col, 22, 2)), tuple(range(2 * n_col + 1, 22, 2)),
                      white=22, black=23, lookup=gray_lookup(20, n_row))
    # OpenCV's default thresholds (5 and 40 of 255), as its GrayCodePattern has them
    dc = decode_binary(stack, cols, white_threshold=5 / 255, black_threshold=40 / 255)
    dr = decode_binary(stack, rows, white_threshold=5 / 255, black_threshold=40 / 255)
    assert (dc.shadow == shadow_cv).all()
    # OpenCV fails a pixel when its column or its row fails: the same pixels as ours
    assert ((dc.valid & dr.valid) == ok_cv).all()
    assert (dc.valid >= ok_cv).all() and (dr.valid >= ok_cv).all()
    assert dc.valid.sum() > ok_cv.sum() > 0.3 * h * w  # some rows fail, columns decode
    assert (dc.stripe[ok_cv] == col_cv[ok_cv]).all() and (dr.stripe[ok_cv] == row_cv[ok_cv]).all()
    assert ((~dc.valid) & ~dc.shadow).sum() > 10  # the white threshold did fail some pixels


# ---------------------------------------------------------------------------------------------
# Phase shifting
# ---------------------------------------------------------------------------------------------

def phase_stack(u, steps, period_px, *, gamma=2.2, gray_stripe_px=None, gray_shift=0.0,
                noise=0.0, seed=1, flat=None):
    """Steps (v ** gamma through the projector), Gray code of floor((u + shift + 0.5) / S)
    (S = gray_stripe_px, with inverses), white, black; float32, and the PhaseCode."""
    albedo = albedo_map()
    frames = []
    for n in range(steps):
        v = 0.5 + 0.5 * np.cos(2 * np.pi * (u + 0.5) / period_px - 2 * np.pi * n / steps)
        if flat is not None:
            v[flat] = 0.5
        frames.append(light(v ** gamma, albedo))
    periods = None
    if gray_stripe_px is not None:
        n_stripes = 256 // gray_stripe_px
        bits = gray_bits(n_stripes)
        s = np.clip(np.floor((u + gray_shift + 0.5) / gray_stripe_px).astype(int), 0,
                    n_stripes - 1)
        first = len(frames)
        for plane in bits:
            frames += [light(plane[s], albedo), light(1 - plane[s], albedo)]
        nb = bits.shape[0]
        periods = BinaryCode(tuple(range(first, first + 2 * nb, 2)),
                             tuple(range(first + 1, first + 2 * nb, 2)),
                             lookup=gray_lookup(n_stripes, nb), stripe_px=gray_stripe_px)
    frames += [light(1.0, albedo), light(0.0, albedo)]
    stack = np.stack(frames)
    if noise:
        stack = stack + np.random.default_rng(seed).normal(0, noise, stack.shape)
    code = PhaseCode(tuple(range(steps)), period_px, white=len(frames) - 2,
                     black=len(frames) - 1, periods=periods, gamma=gamma)
    return stack.astype(np.float32), code, albedo > 0


@pytest.mark.parametrize("steps", [3, 4, 5])
@pytest.mark.parametrize("gray_stripe_px", [16, 8])
def test_phase_columns_are_exact_without_noise(steps, gray_stripe_px):
    u = plane_u()
    stack, code, lit = phase_stack(u, steps, 16.0, gray_stripe_px=gray_stripe_px)
    d = decode_phase(stack, code)
    assert (d.valid == lit).all() and (d.shadow == ~lit).all()
    assert np.abs(d.column[lit] - u[lit]).max() < 1e-3
    d64 = decode_phase(stack.astype(np.float64), code)
    assert np.abs(d64.column[lit] - d.column[lit]).max() < 1e-4
    assert np.isnan(d.column[~lit]).all() and (d.period[~lit] == -1).all()
    assert (d.period[lit] == np.floor((u[lit] + 0.5) / 16)).all()
    want = np.mod(2 * np.pi * (u + 0.5) / 16, 2 * np.pi)  # the sign of the wrapped phase
    diff = np.angle(np.exp(1j * (d.wrapped[lit] - want[lit])))
    assert np.abs(diff).max() < 1e-4
    assert ((d.wrapped[lit] >= 0) & (d.wrapped[lit] < 2 * np.pi)).all()
    assert np.allclose(d.modulation[lit], 1.0, atol=1e-3) and (d.modulation[~lit] == 0).all()


@pytest.mark.parametrize("gamma,rms", [(1.0, 0.03), (2.2, 0.08)])
def test_phase_with_noise_is_accurate(gamma, rms):
    """Noise of 0.003 (0.8 grey levels); linearising gamma 2.2 amplifies it in dark steps."""
    u = plane_u()
    stack, code, lit = phase_stack(u, 4, 16.0, gamma=gamma, gray_stripe_px=8, noise=0.003)
    d = decode_phase(stack, code)
    assert d.valid[lit].mean() > 0.99
    err = d.column[d.valid] - u[d.valid]
    assert np.sqrt(np.mean(err ** 2)) < rms and np.abs(err).max() < 0.5  # no period slips


@pytest.mark.parametrize("shift", [2.0, -2.0])
def test_unwrapping_corrects_a_gray_index_off_by_one_at_the_edges(shift):
    u = plane_u()
    stack, code, lit = phase_stack(u, 4, 16.0, gray_stripe_px=8, gray_shift=shift)
    gray = decode_binary(stack, code.periods)
    wrong = lit & (gray.stripe != np.floor((u + 0.5) / 8))
    assert wrong.sum() > 0.1 * lit.sum()  # the Gray code is misregistered by P / 8
    d = decode_phase(stack, code)
    assert (d.valid == lit).all() and np.abs(d.column[lit] - u[lit]).max() < 1e-3


def test_aligned_period_code_cannot_correct_an_edge_error():
    """Gray stripes = periods: the nearest-centre rule is k = k_gray (see stereo.decoding.phase)
    and a misregistered Gray index costs exactly one period."""
    u = plane_u()
    stack, code, lit = phase_stack(u, 4, 16.0, gray_stripe_px=16, gray_shift=2.0)
    d = decode_phase(stack, code)
    err = d.column[lit] - u[lit]
    off = np.abs(err) > 1e-3
    assert off.any() and np.allclose(np.abs(err[off]), 16.0, atol=1e-3)


def test_one_period_and_low_modulation():
    u = plane_u(a=0.9, b=0.2, c=1.0)  # u < 60: inside one period of 64
    flat = np.zeros(u.shape, bool)
    flat[25:35, 30:40] = True  # no fringe there
    stack, code, lit = phase_stack(u, 4, 64.0, flat=flat)
    d = decode_phase(stack, code)
    assert (d.modulation[flat] < 1e-6).all() and not d.valid[flat].any()
    good = lit & ~flat
    assert (d.valid == good).all() and np.abs(d.column[good] - u[good]).max() < 1e-3
    assert (d.period[good] == 0).all()
    lin = PhaseCode(code.steps, 64.0, code.white, code.black, gamma=1.0)
    assert np.abs(decode_phase(stack, lin).column[good] - u[good]).max() > 0.05  # gamma matters


# ---------------------------------------------------------------------------------------------
# Triangulation and matching
# ---------------------------------------------------------------------------------------------

K_CAM = np.array([[500.0, 0.0, 31.5], [0.0, 480.0, 23.5], [0.0, 0.0, 1.0]])
F_PROJ, CX_PROJ = 600.0, 40.0


def rig():
    a = math.radians(-6.0)  # projector turned towards the camera about y
    R = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    centre = np.array([0.12, 0.01, 0.02])  # projector centre in camera coordinates, metres
    return R, -R @ centre


def project_column(X, R, t):
    Xp = X @ R.T + t
    return F_PROJ * Xp[..., 0] / Xp[..., 2] + CX_PROJ


def test_depth_of_a_fronto_parallel_plane():
    R, t = rig()
    rays = pinhole_rays(K_CAM, (48, 64))
    assert rays.shape == (48, 64, 3) and (rays[..., 2] == 1).all()
    back = np.einsum("ij,hwj->hwi", K_CAM, rays)
    assert np.allclose(back[..., :2], np.mgrid[0:48, 0:64][::-1].transpose(1, 2, 0))
    u = project_column(rays * 1.0, R, t)
    depth = depth_from_columns(u, rays, R, t, np.array(F_PROJ), np.float32(CX_PROJ))
    assert depth.dtype == np.float32 and np.abs(depth - 1.0).max() <= 1e-9
    u32 = depth_from_columns(u.astype(np.float32), rays, R, t, F_PROJ, CX_PROJ)
    assert np.abs(u32 - 1.0).max() < 1e-5


def test_depth_matches_two_view_triangulation():
    R, t = rig()
    rng = np.random.default_rng(7)
    X = np.column_stack([rng.uniform(-0.2, 0.2, 20), rng.uniform(-0.15, 0.15, 20),
                         rng.uniform(0.5, 2.5, 20)])
    pix = X @ K_CAM.T
    pix = pix[:, :2] / pix[:, 2:]
    rays = (X / X[:, 2:])[None]  # the camera rays through the (sub-pixel) points, z = 1
    u = project_column(X, R, t)[None]
    depth = depth_from_columns(u, rays, R, t, F_PROJ, CX_PROJ)[0]
    assert np.allclose(depth, X[:, 2], rtol=1e-6)
    Kp = np.array([[F_PROJ, 0, CX_PROJ], [0, F_PROJ, 30.0], [0, 0, 1]])
    Xp = X @ R.T + t
    proj = (Xp @ Kp.T)[:, :2] / Xp[:, 2:]
    Xh = cv2.triangulatePoints(K_CAM @ np.eye(3, 4), Kp @ np.column_stack([R, t]), pix.T,
                               proj.T)
    assert np.allclose(depth, Xh[2] / Xh[3], rtol=1e-5)


def test_depth_is_nan_for_nan_parallel_and_behind():
    R, t = np.eye(3), np.array([-0.1, 0.0, 0.0])  # projector 0.1 m to the right
    rays = np.array([[[0.05, 0.0, 1.0]] * 4])
    u = CX_PROJ + F_PROJ * np.array([[np.nan, 0.05, 0.2, -0.05]])
    depth = depth_from_columns(u, rays, R, t, F_PROJ, CX_PROJ)
    # NaN column; the ray lies in the column plane's direction; the point is behind
    assert np.isnan(depth[0, :3]).all()
    assert depth[0, 3] == pytest.approx(0.1 / 0.1)


def test_match_columns_recovers_subpixel_disparity():
    h, w = 5, 64
    x = np.arange(w, dtype=np.float64)
    for slope, disp in ((1.3, 7.3 + 0 * x), (-0.8, 4.0 + 0.05 * x)):
        right = np.tile(slope * x + 2.0, (h, 1))
        xr = x - disp
        left = np.tile(slope * xr + 2.0, (h, 1))
        d = match_columns(left, right, 16)
        inside = xr >= 0
        assert np.abs(d[:, inside] - disp[inside]).max() < 1e-3
        assert np.isnan(d[:, ~inside]).all()
    right = np.tile(1.3 * x + 2.0, (h, 1))
    left = np.tile(1.3 * (x - 7.3) + 2.0, (h, 1))
    holes = right.copy()
    holes[:, 20:23] = np.nan
    d = match_columns(left, holes, 16)
    gap = (x - 7.3 > 19.01) & (x - 7.3 < 22.99)
    assert np.isnan(d[:, gap]).all() and np.isfinite(d[:, (x > 8) & ~gap]).all()
    assert np.isnan(match_columns(left, right, 7)).all()  # 7.3 is beyond max_disp - 1
    assert np.isnan(match_columns(left, right, 16, min_disp=8)).all()
    left_nan = left.copy()
    left_nan[2, 30] = np.nan
    assert np.isnan(match_columns(left_nan, right, 16)[2, 30])


def test_match_columns_of_stripe_centres_is_within_a_stripe():
    """Piecewise-constant maps: flat pairs match at their middle, ties follow the row."""
    x = np.arange(60)
    right = (np.floor(x / 3) * 3 + 1.0)[None].repeat(2, 0)
    left = np.full_like(right, np.nan)
    left[:, 6:] = right[:, :-6]  # disparity 6 exactly
    d = match_columns(left, right, 12)
    ok = np.isfinite(d)
    assert ok[:, 8:].all() and (np.abs(d[ok] - 6) <= 1.5).all()
    assert np.array_equal(d, match_columns(left, right, 12), equal_nan=True)


def test_match_columns_prefers_a_local_bracket_over_a_jump():
    x = np.arange(40, dtype=np.float64)
    right = np.where(x < 20, 100 + 2 * x, 2 * x)[None].copy()  # a jump down at x = 20
    left = right.copy()
    left[0, 30] = 2 * 25.5  # its match: x_r = 25.5, d = 4.5; the jump brackets it too
    d = match_columns(left, right, 16)
    assert d[0, 30] == pytest.approx(4.5)
    assert np.isnan(match_columns(left, right, 16, max_step=1.0)[0, 30])  # steps are 2


# ---------------------------------------------------------------------------------------------
# Bad input: each message names the problem
# ---------------------------------------------------------------------------------------------

def _stack(t=4):
    return np.zeros((t, 3, 5), np.float32)


def _nan_stack():
    s = _stack()
    s[3, 1, 2] = np.nan
    return s


_GOOD = dict(planes=(0,), inverses=(1,), white=2, black=3)
_R, _T = np.eye(3), np.zeros(3)
_COL = np.zeros((2, 3))
_RAYS = np.ones((2, 3, 3))
_PHASE = dict(steps=(0, 1, 2), period_px=8.0, white=3, black=4)

BAD = [
    (lambda: decode_binary([[0.0]], BinaryCode(**_GOOD)), "must be a numpy array"),
    (lambda: decode_binary(np.zeros((3, 5), np.float32), BinaryCode(**_GOOD)), r"\(T, H, W\)"),
    (lambda: decode_binary(_stack().astype(np.uint8), BinaryCode(**_GOOD)),
     "float32 or float64"),
    (lambda: decode_binary(_nan_stack(), BinaryCode(**_GOOD)), r"frames\[3\] holds NaN"),
    (lambda: decode_binary(_stack(3), BinaryCode(**_GOOD)), "black = 3 is out of range"),
    (lambda: decode_binary(_stack(), BinaryCode((0, 5), (1, 2))), r"planes\[1\] = 5 is out"),
    (lambda: decode_binary(_stack(), _GOOD), "code must be a BinaryCode"),
    (lambda: decode_binary(_stack(), BinaryCode(**_GOOD), white_threshold=-1),
     "white_threshold must be finite and >= 0"),
    (lambda: BinaryCode(()), "at least one plane"),
    (lambda: BinaryCode(tuple(range(31))), "more than 30"),
    (lambda: BinaryCode((0, 1), (2,)), "inverses has 1 frames for 2 planes"),
    (lambda: BinaryCode((0, 1)), "needs a threshold"),
    (lambda: BinaryCode((0,), white=1), "both white and black"),
    (lambda: BinaryCode((0, 1), (1, 2)), r"frame indices \[1\] are used more than once"),
    (lambda: BinaryCode((0, 1), (2, 3), xor_base=2), "xor_base 2 is out of range"),
    (lambda: BinaryCode((0, 1), (2, 3), lookup=np.zeros(3, int)), r"lookup has shape \(3,\)"),
    (lambda: BinaryCode((0,), (1,), lookup=np.array([0.5, 1.0])), "integer stripes"),
    (lambda: BinaryCode((0,), (1,), lookup=np.array([0, -2])), "integer stripes"),
    (lambda: BinaryCode((0,), (1,), stripe_px=0), "stripe_px must be an integer >= 1"),
    (lambda: BinaryCode((-1,), (1,)), r"planes\[0\] must be a frame index >= 0"),
    (lambda: BinaryCode((0.5,), (1,)), "integer frame index"),
    (lambda: BinaryCode(3, (1,)), "sequence of frame indices"),
    (lambda: gray_lookup(9, 3), "9 stripes need 4 to 30 bits"),
    (lambda: gray_bits(-3), "n_stripes must be >= 1, got -3"),
    (lambda: gray_lookup(4.0), "n_stripes must be an integer"),
    (lambda: gray_lookup(4, 2.0), "n_bits must be an integer number of bits"),
    (lambda: BinaryCode((0,), (1,), xor_base=-1), "xor_base must be a position in planes >= 0"),
    (lambda: xor_bits(8, 3), "xor_base 3 is out of range for 3 planes"),
    (lambda: PhaseCode((0, 1), 8.0, 2, 3), "N >= 3 steps"),
    (lambda: PhaseCode(**{**_PHASE, "period_px": 0}), "period_px must be finite and > 0"),
    (lambda: PhaseCode(**_PHASE, gamma=-2.2), "gamma must be finite and > 0"),
    (lambda: PhaseCode(**_PHASE, periods=(5, 6)), "periods must be a BinaryCode"),
    (lambda: PhaseCode((0, 1, 2), 8.0, 2, 3), r"frame indices \[2\] are used more than once"),
    (lambda: decode_phase(_stack(), PhaseCode(**_PHASE)), "black = 4 is out of range"),
    (lambda: decode_phase(_stack(5), PhaseCode((0, 1, 5), 8.0, 3, 4)), r"steps\[2\] = 5"),
    (lambda: decode_phase(_stack(6), PhaseCode(**_PHASE, periods=BinaryCode((5,), (6,)))),
     r"inverses\[0\] = 6 is out of range"),
    (lambda: decode_phase(np.concatenate([_nan_stack(), _stack(1)]), PhaseCode(**_PHASE)),
     r"frames\[3\] holds NaN"),
    (lambda: decode_phase(_stack(5), PhaseCode(**_PHASE), modulation_threshold=np.nan),
     "modulation_threshold must be finite"),
    (lambda: decode_phase(_stack(5), _PHASE), "code must be a PhaseCode"),
    (lambda: depth_from_columns(np.zeros(3), _RAYS, _R, _T, 1.0, 0.0),
     "column must be a float32 / float64 \\(H, W\\) map"),
    (lambda: depth_from_columns(_COL, np.ones((2, 4, 3)), _R, _T, 1.0, 0.0),
     r"rays must be a float \(H, W, 3\) array matching column \(2, 3\)"),
    (lambda: depth_from_columns(_COL, 2 * _RAYS, _R, _T, 1.0, 0.0), "rays must have z = 1"),
    (lambda: depth_from_columns(_COL, _RAYS, np.eye(4), _T, 1.0, 0.0),
     r"rotation must be a numeric \(3, 3\) array"),
    (lambda: depth_from_columns(_COL, _RAYS, 2 * _R, _T, 1.0, 0.0),
     "rotation must be a proper rotation"),
    (lambda: depth_from_columns(_COL, _RAYS, _R, [0, np.nan, 0], 1.0, 0.0),
     "translation holds NaN"),
    (lambda: depth_from_columns(_COL, _RAYS, _R, _T, 0.0, 0.0),
     "proj_focal must be finite and > 0"),
    (lambda: depth_from_columns(_COL, _RAYS, _R, _T, 1.0, "0"), "proj_cx must be a number"),
    (lambda: depth_from_columns(_COL, _RAYS, _R, _T, 1j, 0.0), "proj_focal must be a number"),
    (lambda: pinhole_rays(np.eye(3) * 2, (2, 3)), r"K must be \[\[fx, s, cx\]"),
    (lambda: pinhole_rays(K_CAM, (2, 0)), r"shape must be \(H, W\)"),
    (lambda: match_columns(_COL, np.zeros((2, 4)), 4), "must have the same shape"),
    (lambda: match_columns(_COL, _COL, 4, min_disp=4), "need 0 <= min_disp < max_disp"),
    (lambda: match_columns(_COL, _COL, 4.0), "max_disp must be an integer"),
    (lambda: match_columns(_COL, _COL, 4, max_step=0), "max_step must be finite and > 0"),
    (lambda: match_columns(_COL.astype(int), _COL, 4), "column_left must be a float32"),
]


@pytest.mark.parametrize("call,message", BAD, ids=[m for _, m in BAD])
def test_bad_input_names_the_problem(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_codes_compare_by_value():
    a = BinaryCode((0, 1), (2, 3), lookup=gray_lookup(3, 2))
    b = BinaryCode((0, 1), (2, 3), lookup=gray_lookup(3, 2))
    assert a == b and hash(a) == hash(b) and a != BinaryCode((0, 1), (2, 3))
    assert not a.lookup.flags.writeable
    assert PhaseCode(**_PHASE, periods=a) == PhaseCode(**_PHASE, periods=b)


# ---------------------------------------------------------------------------------------------
# stripe-sequence (SNB) decoding
# ---------------------------------------------------------------------------------------------

def _snb7():
    """SNB(2, 7) (the project's, as sim.patterns.codes.snb builds it, written out here: every
    ordered pair of distinct symbols 0..6 once in 42 stripes)."""
    from sim.patterns.codes import snb

    return np.asarray(snb(7))


def test_pair_table_names_every_stripe_of_an_snb_period():
    seq = _snb7()
    table = pair_table(seq, 7)
    # brute force: each (a, b), a != b, occurs once cyclically, and the table says where
    for a in range(7):
        for b in range(7):
            where = [j for j in range(42) if seq[j] == a and seq[(j + 1) % 42] == b]
            assert table[a, b] == (where[0] if where else -1) and len(where) <= 1
    assert (table >= 0).sum() == 42 and (np.diag(table) == -1).all()
    with pytest.raises(ValueError, match="show the same symbol"):
        pair_table([0, 1, 1, 2], 3)
    with pytest.raises(ValueError, match="occurs twice"):
        pair_table([0, 1, 0, 1], 2)
    with pytest.raises(ValueError, match="must be 1-D symbols 0..2"):
        pair_table([0, 3], 3)


def test_sequence_decoding_places_every_stripe_on_a_plane():
    seq = _snb7()
    stripes = 48 * 2  # more than two periods over the plane's u range
    symbols = seq[np.arange(stripes) % 42]
    bits = ((symbols[None, :] >> np.arange(2, -1, -1)[:, None]) & 1).astype(np.uint8)
    albedo = albedo_map()
    us = footprint_u()
    idx = np.clip(np.floor((us + 0.5) / 2).astype(np.int64), 0, stripes - 1)
    frames = []
    for plane in bits:  # each plane, then its inverse, averaged over the pixel's footprint
        frames += [light(plane[idx].mean(0), albedo), light(1 - plane[idx].mean(0), albedo)]
    frames += [light(1.0, albedo), light(0.0, albedo)]
    rng = np.random.default_rng(1)
    stack = (np.stack(frames) + rng.normal(0, 0.003, (len(frames), H, W))).astype(np.float32)
    code = BinaryCode((0, 2, 4), (1, 3, 5), white=6, black=7,
                      lookup=np.array([0, 1, 2, 3, 4, 5, 6, -1]), stripe_px=2)
    found = decode_sequence(stack, code, seq, 7)
    u = plane_u()
    true_stripe = np.floor((u + 0.5) / 2).astype(int)
    far = (edge_distance(u, 2) > 0.3) & (albedo > 0)
    ok = found.valid & far
    assert ok.sum() > 0.9 * far.sum()
    assert (found.index[ok] == true_stripe[ok] % 42).all()  # the place in the period
    assert (found.symbol[ok] == seq[true_stripe[ok] % 42]).all()
    assert not found.valid[10:18, 5:15].any()  # the shadow
    with pytest.raises(ValueError, match="max_gap must be an integer >= 0"):
        decode_sequence(stack, code, seq, 7, max_gap=-1)
