"""Pseudo-random dot patterns (sim.patterns.dots, the family ``dots``): the spacing, count and
size of the dots by brute force, the speckle field against its gamma law, seeds, and a render
matched by SGM."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from sim.patterns import pattern_set
from sim.patterns.dots import dot_centres


def test_poisson_disc_centres_keep_their_spacing():
    rng = np.random.default_rng(5)
    centres = dot_centres(1000, 320, 240, 6.0, rng)
    assert centres.shape == (1000, 2)
    d = np.sqrt(((centres[:, None, :] - centres[None, :, :]) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    assert d.min() >= 6.0  # brute force over every pair
    assert (centres[:, 0] >= -0.5).all() and (centres[:, 0] < 319.5).all()
    assert abs(centres[:, 0].mean() - 159.5) < 8 and abs(centres[:, 1].mean() - 119.5) < 6
    with pytest.raises(ValueError, match="do not fit a 320x240 projector"):
        dot_centres(20000, 320, 240, 6.0, np.random.default_rng(0))


def test_dots_are_disks_one_per_centre():
    ps = pattern_set("dots", width=320, height=240, n_dots=900, dot_px=3, spacing_px=6)
    img = ps.images[0]
    assert set(np.unique(img).tolist()) == {0.0, 1.0}
    n, labels, stats, _ = cv2.connectedComponentsWithStats((img > 0).astype(np.uint8), 4)
    areas = stats[1:, cv2.CC_STAT_AREA]
    # disks 6 px apart never touch; a 3-px disk covers the pixel centres within 1.5 px: 5 to 9
    # of them (fewer at the image's edge)
    assert n - 1 == 900
    assert areas.max() <= 9 and np.median(areas) >= 5
    assert ps.params["fill"] == pytest.approx(img.mean())


def test_dots_follow_their_seed_and_planes():
    a = pattern_set("dots", width=200, height=100, n_dots=300, seed=1)
    b = pattern_set("dots", width=200, height=100, n_dots=300, seed=1)
    c = pattern_set("dots", width=200, height=100, n_dots=300, seed=2)
    assert a.sha256 == b.sha256 and a.sha256 != c.sha256
    moving = pattern_set("dots", width=200, height=100, n_dots=300, n_planes=3, seed=1)
    assert moving.n_frames == 3 and not np.array_equal(moving.images[0], moving.images[1])


def test_speckle_follows_its_gamma_law():
    plain = pattern_set("dots", width=400, height=300, n_dots=1200, dot_px=5, spacing_px=7)
    speckled = pattern_set("dots", width=400, height=300, n_dots=1200, dot_px=5, spacing_px=7,
                           speckle_looks=1)
    lit = plain.images[0] > 0
    np.testing.assert_array_equal(speckled.images[0] > 0, lit)  # the same dots
    v = speckled.images[0][lit]
    # one look: Gamma(1, 1) = Exp(1); clipped at 1, so P(value < 1) = 1 - exp(-1)
    assert (v < 1).mean() == pytest.approx(1 - np.exp(-1), abs=0.02)
    assert (v > 0).all() and v.max() == 1.0


def test_a_dot_render_is_matched(tmp_path):
    import json

    from experiments.cli import main

    out = tmp_path / "dots"
    assert main(["render", "wall", "--pattern", "dots", "--n-dots", "3000", "--scale", "0.5",
                 "--out", str(out), "--quiet"]) == 0
    record = json.loads((out / "capture.json").read_text())["patterns"]
    assert record["family"] == "dots" and record["parameters"]["n_dots"] == 3000
    assert main(["match", str(out), "--engine", "sgm", "--pfm", str(tmp_path / "d.pfm")]) == 0
    assert main(["eval", str(out), str(tmp_path / "d.pfm"), "--json",
                 str(tmp_path / "e.json")]) == 0
    scores = json.loads((tmp_path / "e.json").read_text())
    nonocc = scores.get("nonocc") or scores["results"][0]["nonocc"]
    assert nonocc["bad_1_0"] < 0.1


def test_nan_median_filter_by_brute_force():
    from stereo.depth_camera import nan_median_filter

    rng = np.random.default_rng(4)
    d = rng.uniform(0, 30, (9, 11)).astype(np.float32)
    d[rng.random(d.shape) < 0.3] = np.nan
    got = nan_median_filter(d, 3)
    pad = np.pad(d, 1, mode="edge")
    for y in range(9):
        for x in range(11):
            window = pad[y:y + 3, x:x + 3]
            want = np.nan if np.isnan(d[y, x]) else np.median(window[np.isfinite(window)])
            np.testing.assert_allclose(got[y, x], want, rtol=1e-6, equal_nan=True)
    with pytest.raises(ValueError, match="odd integer"):
        nan_median_filter(d, 2)


def test_the_depth_camera_chain_beside_opencv_sgbm(tmp_path):
    """The depth-camera engine (census, 4-path SGM, L/R, median) and cv2.StereoSGBM on the same
    dot render: both estimate most pixels, within a pixel mostly (measured on `table` at
    640 x 480: ours 3.3 % bad-1 at 91 % coverage, SGBM 3.1 % at 93 %)."""
    import json

    from experiments.cli import main
    from stereo import ENGINES

    assert "median" in ENGINES["depth-camera"].options
    out = tmp_path / "dots"
    assert main(["render", "table", "--pattern", "dots", "--scale", "0.5", "--out", str(out),
                 "--quiet"]) == 0
    scores = {}
    for engine in ("depth-camera", "opencv-sgbm"):
        pfm, js = tmp_path / f"{engine}.pfm", tmp_path / f"{engine}.json"
        assert main(["match", str(out), "--engine", engine, "--pfm", str(pfm)]) == 0
        assert main(["eval", str(out), str(pfm), "--json", str(js)]) == 0
        record = json.loads(js.read_text())
        scores[engine] = record.get("nonocc") or record["results"][0]["nonocc"]
    # at half size (measured: ours 9.0 % bad-1 at 83 % coverage, SGBM 5.5 % at 93 %): most
    # pixels, mostly right; fewer gross errors (bad-2) than SGBM's (1.8 % against 4.0 %)
    for s in scores.values():
        assert s["coverage"] > 0.7 and s["bad_1_0"] < 0.15
    assert scores["depth-camera"]["bad_2_0"] < scores["opencv-sgbm"]["bad_2_0"]
