"""Structured light end to end: the decodable pattern sets (against OpenCV contrib's
generate() and their definitions), the projector's response, the exact projector-coordinate
ground truth (against the rig's geometry), ``activestereo decode`` on renders (against that
ground truth and against OpenCV contrib's getProjPixel), decoders as engines of points, and
the bench kind. The decoders themselves: tests/test_decoding.py."""

from __future__ import annotations

import json
import os

import cv2
import numpy as np
import pytest

from experiments.cli import main
from experiments.evaluation.correspondence import correspondence_scores, interior_pixels
from sim.geometry import Projector, Rig
from sim.patterns import PatternSet, pattern_set
from sim.render import render_capture
from sim.sensor import SensorModel

SCALE = 0.25  # 160 x 120 cameras, a 256 x 192 projector


def _gray(i):
    return i ^ (i >> 1)


# --------------------------------------------------------------------------------------------
# the pattern sets
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("width,height", [(64, 32), (100, 37), (1024, 768)])
def test_gray_complementary_is_opencv_generate(width, height):
    ps = pattern_set("gray-complementary", width=width, height=height, stripe_px=1, rows=1)
    _, images = cv2.structured_light.GrayCodePattern.create(width, height).generate()
    theirs = np.asarray(images, np.float32) / 255
    np.testing.assert_array_equal(ps.images[:-2], theirs)
    np.testing.assert_array_equal(ps.images[-2], 0)  # black, then white
    np.testing.assert_array_equal(ps.images[-1], 1)
    assert ps.params["decode"]["black"] == ps.n_frames - 2
    assert PatternSet.from_dict(ps.to_dict()).sha256 == ps.sha256


@pytest.mark.parametrize("family,base_stripe", [("xor-02", 2), ("xor-04", 4)])
def test_xor_codes_are_gray_xor_the_base_plane(family, base_stripe):
    ps = pattern_set(family, width=256, height=8, stripe_px=2)
    layout = ps.params["decode"]["columns"]
    bits = np.stack([ps.images[i, 0, ::2] > 0.5 for i in layout["planes"]]).astype(int)
    np.testing.assert_array_equal(
        np.stack([ps.images[i, 0, ::2] > 0.5 for i in layout["inverses"]]), bits == 0)
    base = layout["xor_base"]
    stripes = np.arange(128)
    # the base plane is the Gray plane whose stripes are base_stripe wide, as it is
    base_bit = (_gray(stripes) >> (bits.shape[0] - 1 - base)) & 1
    np.testing.assert_array_equal(bits[base], base_bit)
    assert np.all(np.diff(np.flatnonzero(np.diff(bits[base]))) == base_stripe)
    # the planes coarser than the base XOR it (Gupta et al.); XOR-ing it back gives Gray
    decoded = bits ^ (np.arange(len(bits)) < base)[:, None] * bits[base]
    code = (decoded * (1 << np.arange(len(bits) - 1, -1, -1))[:, None]).sum(0)
    np.testing.assert_array_equal(code, _gray(stripes))
    # every projected plane is of high frequency: no run longer than 2 * base_stripe stripes,
    # and the narrowest stripes are half the base's (XOR-02: 1, XOR-04: 2, as Gray's)
    runs = [np.diff(np.flatnonzero(np.diff(np.r_[-1, plane, -1]))) for plane in bits]
    assert max(r.max() for r in runs) <= 2 * base_stripe
    inner = [np.diff(np.flatnonzero(np.diff(plane))) for plane in bits]
    assert min(r.min() for r in inner if r.size) == base_stripe // 2


def test_phase_shift_images_and_complementary_gray():
    period, steps = 16, 3
    ps = pattern_set("phase-shift", width=100, height=4, steps=steps, period_px=period,
                     precompensate=0)
    u = np.arange(100)
    layout = ps.params["decode"]
    for n, i in enumerate(layout["phase"]["steps"]):
        want = 0.5 + 0.5 * np.cos(2 * np.pi * (u + 0.5) / period - 2 * np.pi * n / steps)
        np.testing.assert_allclose(ps.images[i, 2], want, atol=1e-6)
    cols = layout["columns"]
    assert cols["stripe_px"] == period // 2 and cols["n_stripes"] == -(-200 // period)
    last = ps.images[cols["planes"][-1], 0]
    # the extra plane changes only in the middle of a period, never at a period's edge
    edges = np.flatnonzero(np.diff(last)) + 1  # first column after each change
    assert np.all((edges % period) == period // 2)
    pre = pattern_set("phase-shift", width=100, height=4, steps=steps, period_px=period)
    np.testing.assert_allclose(pre.images[0] ** 2.2, ps.images[0], atol=1e-5)
    one = pattern_set("phase-shift", width=64, height=4, period_px=64)
    assert "columns" not in one.params["decode"] and one.n_frames == 4 + 2


@pytest.mark.parametrize("family,args,message", [
    ("xor-04", {"stripe_px": 80}, "xor-04 needs a Gray code of at least 3 planes"),
    ("phase-shift", {"period_px": 15}, "needs an even period_px"),
    ("gray-complementary", {"stripe_px": 256}, "has one stripe: nothing to decode"),
    ("gray-complementary", {"rows": 2}, "rows"),
])
def test_decodable_sets_refuse_bad_parameters(family, args, message):
    with pytest.raises(ValueError, match=message):
        pattern_set(family, width=256, height=64, **args)


# --------------------------------------------------------------------------------------------
# the projector's response
# --------------------------------------------------------------------------------------------

def test_projector_response_and_rig_files(tmp_path):
    p = Projector(gamma=2.2, black_level=0.01)
    np.testing.assert_array_equal(p.response(np.array([0.0, 1.0])), np.float32([0.01, 1.0]))
    np.testing.assert_allclose(p.response(np.array([0.5])), 0.01 + 0.99 * 0.5**2.2, rtol=1e-6)
    assert Projector().response(np.array([0.0, 1.0])).tolist() == [0.0, 1.0]
    for bad in ({"gamma": 0.0}, {"black_level": 1.0}, {"gamma": float("nan")}):
        with pytest.raises(ValueError, match="projector"):
            Projector(**bad)
    rig = Rig.default(SCALE)
    assert "projector_gamma" not in rig.opencv_yaml()  # default files unchanged
    assert "gamma" not in rig.to_dict()["projector"]
    custom = Rig(rig.left, rig.right, Projector(256, 192, 240.0, t=rig.projector.t, gamma=1.8,
                                                black_level=0.002), ndisp=rig.ndisp)
    path = custom.write_opencv_yaml(tmp_path / "rig.yaml")
    back = Rig.from_opencv_yaml(path)
    assert back.projector.gamma == 1.8 and back.projector.black_level == 0.002
    assert Rig.from_dict(custom.to_dict()).projector.gamma == 1.8


def test_grey_patterns_pass_through_the_projector_gamma():
    from dataclasses import replace

    import scenes

    scene = scenes.load_scene("wall")
    rig = Rig.default(SCALE)
    hp, wp = rig.projector.height, rig.projector.width
    pats = np.stack([np.ones((hp, wp)), np.full((hp, wp), 0.5)]).astype(np.float32)
    quiet = SensorModel(noise=False)
    got = {}
    for gamma in (2.2, 1.0):
        r = replace(rig, projector=replace(rig.projector, gamma=gamma))
        cap = render_capture(scene, r, pats, sensor=quiet, cache=False)
        lit = cap.gt_left[0].evaluated
        got[gamma] = np.median(cap.radiance_left[1][lit] / cap.radiance_left[0][lit])
    assert got[2.2] == pytest.approx(0.5**2.2, rel=1e-4)
    assert got[1.0] == pytest.approx(0.5, rel=1e-4)


# --------------------------------------------------------------------------------------------
# ground truth of correspondences, decoding renders
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def wall_gray(tmp_path_factory):
    root = tmp_path_factory.mktemp("sl") / "wall-gray"
    assert main(["render", "wall", "--pattern", "gray-complementary", "--scale", str(SCALE),
                 "--stripe-px", "4", "--out", str(root), "--quiet"]) == 0
    return root


def test_projector_ground_truth_files_follow_the_geometry(wall_gray):
    from sim.dataset import load_dataset

    ds = load_dataset(wall_gray)
    rig = Rig.from_dict(ds.meta["rig"])
    lit = np.isfinite(ds.proj_col)
    assert lit.mean() > 0.8 and np.array_equal(lit, np.isfinite(ds.proj_row))
    assert np.array_equal(lit, ds.mask == 255) or lit.sum() >= (ds.mask == 255).sum()
    ys, xs = np.nonzero(lit)
    points = rig.left.backproject(xs, ys, ds.depth[ys, xs].astype(np.float64))
    uv = rig.projector.project(points)
    # depth0GT.pfm is float32: 1e-3 px is its rounding seen from the projector
    np.testing.assert_allclose(ds.proj_col[ys, xs], uv[:, 0], atol=2e-3)
    np.testing.assert_allclose(ds.proj_row[ys, xs], uv[:, 1], atol=2e-3)
    assert ds.proj_col_right is not None and np.isfinite(ds.proj_col_right).mean() > 0.8


def test_decode_gray_render_against_ground_truth(wall_gray, tmp_path):
    out = tmp_path / "decoded"
    assert main(["decode", str(wall_gray), "--out", str(out)]) == 0
    record = json.loads((out / "decode.json").read_text())
    left = record["correspondence"]["left"]["all"]
    assert left["interior_px"] > 1000 and left["interior_decoded"] > 0.9
    assert left["stripe_correct_interior"] == 1.0
    assert record["disparity"]["stereo"]["nonocc"]["bad_2_0"] < 0.05
    for name in ("projcol0.pfm", "projcol1.pfm", "depth0.pfm", "disp0_projector.pfm",
                 "disp0_stereo.pfm", "projcol0.png", "points.ply"):
        assert (out / name).is_file(), name


def test_decoded_columns_equal_opencv_getprojpixel_on_a_clean_render():
    import scenes
    from experiments.harness.decode import decode_source

    rig = Rig.default(SCALE)
    wp, hp = rig.projector.width, rig.projector.height
    ps = pattern_set("gray-complementary", width=wp, height=hp, stripe_px=1, rows=1)
    cap = render_capture(scenes.load_scene("wall"), rig, ps, sensor=SensorModel(noise=False),
                         cache=False)
    ours = decode_source(cap, white_threshold=5 / 255, black_threshold=10 / 255)
    gen = cv2.structured_light.GrayCodePattern.create(wp, hp)
    gen.setWhiteThreshold(5)
    gen.setBlackThreshold(10)
    frames = list(cap.left[:-2])
    black, white = cap.left[-2], cap.left[-1]
    shadow = (white.astype(int) - black.astype(int)) <= 10
    h, w = cap.shape
    both = agree = 0
    for y in range(0, h, 2):
        for x in range(0, w, 2):
            if shadow[y, x]:
                continue
            error, (col, row) = gen.getProjPixel(frames, x, y)
            if error or not (np.isfinite(ours.column[0, y, x]) and np.isfinite(ours.row[0, y, x])):
                continue
            both += 1
            agree += int(ours.column[0, y, x] == col and ours.row[0, y, x] == row)
    assert both > 500
    assert agree == both


@pytest.mark.parametrize("scene", ["wall", "slanted"])
def test_phase_shift_on_a_clean_plane_and_triangulated_depth(scene, tmp_path):
    import scenes
    from experiments.harness.decode import decode_source

    rig = Rig.default(SCALE)
    ps = pattern_set("phase-shift", width=rig.projector.width, height=rig.projector.height,
                     period_px=16)
    cap = render_capture(scenes.load_scene(scene), rig, ps, sensor=SensorModel(noise=False),
                         cache=False)
    found = decode_source(cap)
    gt = cap.gt_left[0]
    scores = correspondence_scores(found.column[0], gt.proj_col)
    err = np.abs(found.column[0] - gt.proj_col)
    assert np.nanmax(err) < 16 / 2  # no unwrapping error (a period is 16 px)
    # mixed pixels at the wall's edges and where a camera pixel spans 3.4 projector px
    assert scores["coverage"] > 0.9 and scores["within_1"] > 0.995 * scores["coverage"]
    assert scores["median_abs"] < 0.05 and scores["rms"] < 0.15
    assert abs(scores["bias"]) < 0.02  # a half-pixel slip of a convention would show here
    # the exact columns triangulate to the exact depth: the geometry of decode is the render's
    from experiments.harness.decode import camera_rays
    from stereo.decoding import depth_from_columns

    rotation, translation = rig.projector_pose()
    exact = depth_from_columns(gt.proj_col, camera_rays(rig.left), rotation, translation,
                               rig.projector.focal, (rig.projector.width - 1) / 2)
    lit = gt.evaluated
    np.testing.assert_allclose(exact[lit], gt.depth[lit], rtol=1e-5)
    # decoded: a 0.05 px column error is 0.3 % of depth with this 5 cm, 240 px projector
    ok = np.isfinite(found.depth) & lit
    rel = np.abs(found.depth[ok] - gt.depth[ok]) / gt.depth[ok]
    assert np.median(rel) < 5e-3


@pytest.mark.parametrize("scene,argv,message", [
    ("wall", ["--frames", "5"], "needs 14 frames but the dataset has 5"),
    ("table-moving", [], "is a moving scene: a code of many frames cannot be decoded"),
])
def test_decode_refuses_datasets_it_cannot_decode(tmp_path, capsys, scene, argv, message):
    root = tmp_path / "short"
    assert main(["render", scene, "--pattern", "gray-complementary", "--scale", str(SCALE),
                 "--stripe-px", "4", "--out", str(root), "--quiet", *argv]) == 0
    capsys.readouterr()
    assert main(["decode", str(root), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_decode_refuses_a_mismatched_code_and_a_stereo_pattern(wall_gray, tmp_path, capsys):
    assert main(["decode", str(wall_gray), "--pattern", "xor-02", "--out",
                 str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "rendered with gray-complementary; pass --pattern gray-comp" in err[0]
    snb = tmp_path / "snb"
    assert main(["render", "wall", "--pattern", "snb", "--scale", str(SCALE), "--out", str(snb),
                 "--quiet"]) == 0
    capsys.readouterr()
    assert main(["decode", str(snb), "--out", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "snb cannot be decoded into projector coordinates" in err[0]


def test_render_refuses_a_code_too_long_for_the_projector(tmp_path, capsys):
    assert main(["render", "wall", "--pattern", "xor-04", "--scale", str(SCALE), "--stripe-px",
                 "100", "--out", str(tmp_path / "x"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "xor-04 needs a Gray code of at least 3 planes" in err[0]


# --------------------------------------------------------------------------------------------
# decoders as engines of points; metrics; bench
# --------------------------------------------------------------------------------------------

def test_decoders_are_engines_of_points():
    from experiments.harness.point import run_point

    base = {"scene": "wall", "pattern": "gray-complementary", "scale": SCALE, "stripe_px": 4}
    stereo = run_point({**base, "engine": "decode-stereo"}, cache=False)
    projector = run_point({**base, "engine": "decode-projector"}, cache=False)
    assert stereo["params"]["wt"] == 1 and stereo["frames"] == [0]
    assert stereo["metrics"]["nonocc"]["bad_2_0"] < 0.05
    assert projector["metrics"]["nonocc"]["coverage"] > 0.5
    ps3 = run_point({**base, "pattern": "phase-shift", "pattern_options": {"steps": 3,
                     "period_px": 16}, "engine": "decode-stereo"}, cache=False)
    assert ps3["metrics"]["nonocc"]["bad_1_0"] < 0.05
    with pytest.raises(ValueError, match="pattern_options: gray-complementary takes rows"):
        run_point({**base, "engine": "decode-stereo", "pattern_options": {"steps": 3}})


def test_correspondence_scores_by_brute_force():
    rng = np.random.default_rng(3)
    gt = rng.uniform(0, 100, (20, 30))
    gt[0, :5] = np.nan  # unlit
    col = gt + rng.normal(0, 0.4, gt.shape)
    col[5, :10] = np.nan  # not decoded
    s = correspondence_scores(col, gt, stripe_px=4)
    lit = np.isfinite(gt)
    dec = lit & np.isfinite(col)
    err = (col - gt)[dec]
    assert s["lit_px"] == lit.sum() and s["coverage"] == pytest.approx(dec.sum() / lit.sum())
    assert s["within_0.5"] == pytest.approx((np.abs(err) <= 0.5).sum() / lit.sum())
    assert s["rms"] == pytest.approx(np.sqrt(np.mean(err**2)))
    assert s["bias"] == pytest.approx(err.mean())
    right = [np.floor((c + 0.5) / 4) == np.floor((g + 0.5) / 4)
             for c, g in zip(col[dec], gt[dec], strict=True)]
    assert s["stripe_correct"] == pytest.approx(np.mean(right))
    assert s["stripe_exact"] == pytest.approx(np.sum(right) / lit.sum())
    ramp = np.tile(np.arange(40, dtype=float) * 1.6 + 0.37, (3, 1))  # 1.6 projector px a pixel
    inside = interior_pixels(ramp, 4)
    # brute force: the pixel's footprint, [c - 0.8, c + 0.8] projector px, lies in one stripe
    lo, hi = np.floor((ramp - 0.8 + 0.5) / 4), np.floor((ramp + 0.8 + 0.5) / 4)
    np.testing.assert_array_equal(inside[:, 1:-1], (lo == hi)[:, 1:-1])


def test_bench_decode_kind_times_ours_and_opencv(tmp_path):
    suite = tmp_path / "decode.yaml"
    suite.write_text("name: tiny-decode\nkind: decode\nrepeats: 2\nsettings:\n  width: 96\n"
                     "  height: 64\n  projector_width: 256\n  projector_height: 128\n")
    out = tmp_path / "bench.json"
    assert main(["bench", str(suite), "--json", str(out)]) == 0
    record = json.loads(out.read_text())
    names = [r["engine"] for r in record["results"]]
    assert names == ["decode_binary+match_columns", "opencv-graycode"]
    assert record["results"][0]["coverage"] > 0.9
    assert record["ratio_median"] > 0 and "meets_target" in record


def test_render_takes_the_family_parameters(tmp_path, capsys):
    root = tmp_path / "ps3"
    assert main(["render", "wall", "--pattern", "phase-shift", "--steps", "3", "--period-px",
                 "16", "--scale", str(SCALE), "--out", str(root), "--quiet"]) == 0
    record = json.loads((root / "capture.json").read_text())["patterns"]
    assert record["parameters"]["steps"] == 3 and record["parameters"]["period_px"] == 16
    assert record["n_patterns"] == 3 + 2 * ((2 * 256 // 16 - 1).bit_length()) + 2
    capsys.readouterr()
    assert main(["render", "wall", "--pattern", "snb", "--steps", "3", "--scale", str(SCALE),
                 "--out", str(tmp_path / "x"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--steps does not apply to snb (only to phase-shift)" in err[0]


def _row(scene, transport, pattern, stripes, psf=None, engine="decode-stereo"):
    from experiments.harness.parameters import check_point

    params = check_point({"scene": scene, "transport": transport, "pattern": pattern,
                          "engine": engine, "projector_psf": psf, "scale": SCALE,
                          "stripe_px": 4})
    return {"status": "ok", "params": params,
            "metrics": {"nonocc": {"correct": 0.8, "coverage": 0.9}},
            "correspondence": {"nonocc": {"stripe_exact": stripes, "within_1": 0.5,
                                          "rms": 1.0}}}


def test_gupta_verdicts_follow_the_numbers():
    from experiments.paper.analyses.structured_light import (
        structured_light_table,
        structured_light_verdicts,
    )

    codes = ("gray-complementary", "xor-02", "xor-04")
    rows = [_row("corner", "direct", c, 1.0) for c in codes]
    rows += [_row("corner", "path", c, s) for c, s in zip(codes, (0.90, 0.99, 0.98),
                                                          strict=True)]
    rows += [_row("table", "direct", c, 1.0) for c in codes]
    rows += [_row("table", "direct", c, s, psf=4.0) for c, s in zip(codes, (0.99, 0.30, 0.97),
                                                                    strict=True)]
    v = structured_light_verdicts(structured_light_table(rows))
    assert v["interreflection"]["holds"] is True
    assert v["interreflection"]["numbers"]["corner"]["GRAY+INV"]["drop"] == pytest.approx(0.10)
    assert v["defocus"]["holds"] is True
    assert v["defocus"]["numbers"]["min_stripe_width"] == {"GRAY+INV": 2, "XOR-04": 2,
                                                           "XOR-02": 1}
    # XOR failing under interreflection too, and Gray failing under defocus: neither holds
    rows[4] = _row("corner", "path", "xor-02", 0.80)
    rows[9] = _row("table", "direct", "gray-complementary", 0.50, psf=4.0)
    v = structured_light_verdicts(structured_light_table(rows))
    assert v["interreflection"]["holds"] is False and v["defocus"]["holds"] is False


def test_a_shipped_sweep_finds_its_scene_files_from_any_folder(tmp_path, monkeypatch):
    from experiments.cli.sweep import shipped_sweep
    from experiments.harness.pointfile import load_sweep

    monkeypatch.chdir(tmp_path)
    config = load_sweep(shipped_sweep("interreflection"))
    files = [p["scene"] for p in config.points if p["scene"].endswith(".yaml")]
    assert len(files) == 6 and all(os.path.isabs(f) and os.path.isfile(f) for f in files)


def test_decode_snb_render_places_its_periods_by_the_working_range(tmp_path):
    root, out = tmp_path / "wall-snb", tmp_path / "decoded"
    assert main(["render", "slanted", "--pattern", "snb-complementary", "--scale", str(SCALE),
                 "--stripe-px", "4", "--out", str(root), "--quiet"]) == 0
    record = json.loads((root / "capture.json").read_text())["patterns"]
    assert record["n_patterns"] == 2 * 3 + 2 and record["params"]["decode"]["columns"][
        "period_stripes"] == 42
    assert main(["decode", str(root), "--out", str(out)]) == 0
    left = json.loads((out / "decode.json").read_text())["correspondence"]["left"]["all"]
    # 64 stripes of 4 px at scale 0.25: one period and a half; each pixel's repetition of the
    # period follows from the working range: a wrong one would be 42 stripes off
    assert left["interior_decoded"] > 0.8 and left["stripe_correct"] > 0.97
    # measured: 3 of 10 400 pixels inside a stripe read their neighbour's symbol (the lenses'
    # blur reaches past the footprint), one stripe off
    assert left["stripe_correct_interior"] > 0.999 and left["within_1"] > 0.3
    assert left["rms"] < 2.0
