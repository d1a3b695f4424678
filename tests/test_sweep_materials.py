"""The materials experiment: depth-band regions and the signed bias of experiments.harness.point
against brute-force pixel loops, and experiments.paper.analyses's ``materials`` analysis on
made-up rows whose answers are known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments.evaluation import metrics, regions
from experiments.harness import parameters
from experiments.harness import point as runner
from experiments.paper.analyses import materials as materials_analysis

BANDS = [1.2, 1.45, 1.7, 1.8]


def _brute_region(est, gt, mask, depth, lo, hi, width):
    """(n_evaluated, coverage, correct, bias) of the pixels with mask 255 and lo <= depth < hi,
    by a loop over pixels."""
    n = n_est = n_ok = 0
    total = 0.0
    for y in range(gt.shape[0]):
        for x in range(gt.shape[1]):
            if mask[y, x] != 255 or not math.isfinite(gt[y, x]):
                continue
            if not lo <= depth[y, x] < hi:
                continue
            n += 1
            d = float(est[y, x])
            if not math.isfinite(d) or abs(d) > width:
                continue
            n_est += 1
            e = d - float(gt[y, x])
            total += e
            n_ok += abs(e) <= 1.0
    return n, n_est / n, n_ok / n, (total / n_est if n_est else math.nan)


def test_depth_band_regions_match_a_brute_force_mask():
    p = parameters.check_point({"scene": "corner", "transport": "direct", "scale": 0.125,
                            "stripe_px": 4, "pattern": "snb", "wt": 3, "depth_bands": BANDS})
    _, _, capture = runner.render_point(p, cache=False)
    maps = runner.match_point(p, capture)
    scores = regions.score_maps(capture, maps, p["wt"], p["depth_bands"])
    gt, mask = regions.gt_arrays(capture, 0)
    depth = capture.gt_left[0].depth
    est = maps[0]
    names = [k for k in scores if k.startswith("depth:")]
    assert names == ["depth:1.2-1.45", "depth:1.45-1.7", "depth:1.7-1.8"]
    counted = 0
    for name, lo, hi in zip(names, BANDS, BANDS[1:], strict=False):
        n, cov, correct, bias = _brute_region(est, gt, mask, depth, lo, hi, gt.shape[1])
        s = scores[name]
        assert n > 20 and s["n_evaluated"] == n
        assert s["coverage"] == pytest.approx(cov, abs=1e-12)
        assert s["correct"] == pytest.approx(correct, abs=1e-12)
        assert s["bias"] == pytest.approx(bias, abs=1e-6)
        counted += n
    # the bands tile the corner's depths (1.21 .. 1.8 m): every evaluated pixel is in one
    assert counted == scores["nonocc"]["n_evaluated"]


def test_bias_is_the_signed_mean_error_over_estimates():
    rng = np.random.default_rng(3)
    gt = rng.uniform(5, 30, 200)
    est = gt + rng.normal(0.3, 0.5, 200)
    est[:15] = np.nan
    est[15:20] = 1e6  # |d| > width: holes
    r = metrics.evaluate_pixels(est, gt, width=64)
    ok = slice(20, None)
    assert r["bias"] == pytest.approx(float(np.sum(est[ok] - gt[ok])) / 180, rel=1e-12)
    assert math.isnan(metrics.evaluate_pixels(np.full(3, np.nan), gt[:3], width=64)["bias"])


@pytest.mark.parametrize("bands, what", [([1.0], "at least 2"), ([1.4, 1.2], "increasing"),
                                         ([0.0, 1.0], "> 0"), ([1.0, 1.0], "increasing")])
def test_check_point_refuses_bad_depth_bands(bands, what):
    with pytest.raises(ValueError, match=r"^depth_bands: expected at least 2 increasing "
                                         r"depths > 0 m"):
        parameters.check_point({"depth_bands": bands})


def test_depth_bands_are_part_of_the_point():
    assert parameters.point_key({"depth_bands": [1, 2]}) != parameters.point_key({})
    assert parameters.point_key({"depth_bands": [1, 2]}) != parameters.point_key({"depth_bands": [1, 3]})


# ---------------------------------------------------------------------------------------------
# the analysis on made-up rows
# ---------------------------------------------------------------------------------------------

def _region(correct, coverage, bias, n=1000):
    return {"correct": correct, "coverage": coverage, "bias": bias, "n_evaluated": n}


def _row(pattern, wt, engine, scene, transport, metrics_):
    return {"status": "ok", "params": {"pattern": pattern, "wt": wt, "engine": engine,
                                       "scene": scene, "transport": transport},
            "metrics": {"nonocc": _region(0.9, 0.95, 0.0), **metrics_}}


def _made_up_rows():
    mats_snb = {"material:diffuse": _region(0.95, 0.97, 0.01),
                "material:roughplastic": _region(0.93, 0.94, 0.02),   # -2 points: no failure
                "material:roughconductor": _region(0.70, 0.80, -0.1),  # -25: a gloss failure
                "material:dielectric": _region(0.20, 0.60, -2.5)}      # -75, seen behind
    mats_gray = {"material:diffuse": _region(0.90, 0.92, 0.0),
                 "material:roughplastic": _region(0.80, 0.90, 0.05),   # -10, wrong estimates
                 "material:roughconductor": _region(0.88, 0.90, 0.0),  # -2
                 "material:dielectric": _region(0.87, 0.88, 0.4)}      # -3, bias positive
    near, far = "depth:1.7-1.8", "depth:1.2-1.7"
    return [
        _row("snb", 3, "spacetime", "materials", "path", mats_snb),
        _row("gray", 6, "spacetime", "materials", "path", mats_gray),
        _row("snb", 3, "spacetime", "corner", "path",
             {near: _region(0.80, 0.90, -0.3), far: _region(0.97, 0.98, 0.0)}),
        _row("snb", 3, "spacetime", "corner", "direct",
             {near: _region(0.95, 0.96, 0.0), far: _region(0.98, 0.99, 0.0)}),
        _row("gray", 6, "spacetime", "corner", "path",
             {near: _region(0.94, 0.95, 0.0), far: _region(0.95, 0.96, 0.0)}),
        _row("gray", 6, "spacetime", "corner", "direct",
             {near: _region(0.96, 0.97, 0.0), far: _region(0.96, 0.96, 0.0)}),
        {"status": "error", "params": {}, "error": "boom"},
    ]


def test_materials_verdicts_decide_from_the_rows():
    table = materials_analysis.materials_table(_made_up_rows())
    snb, gray = "SNB w_t=3 spacetime", "GRAY w_t=6 spacetime"
    assert table["methods"] == [snb, gray] and table["failed"] == 1
    assert list(table["bands"]["path"][snb]) == ["1.2-1.7", "1.7-1.8"]  # sorted by depth
    v = materials_analysis.materials_verdicts(table)
    inter = v["interreflection"]
    assert inter[snb]["worst"] == "1.7-1.8" and inter[snb]["fails"]
    assert inter[snb]["drop"] == pytest.approx(0.15)
    # 0.15 lost = 0.06 more holes + 0.09 more wrong estimates
    assert inter[snb]["holes"] == pytest.approx(0.06) and inter[snb]["wrong"] == pytest.approx(
        0.09)
    assert inter[snb]["bands"]["1.7-1.8"]["bias_change"] == pytest.approx(-0.3)
    assert not inter[gray]["fails"] and inter[gray]["drop"] == pytest.approx(0.02)
    gloss = v["gloss"]
    assert gloss[snb]["roughconductor"]["fails"] and not gloss[snb]["roughplastic"]["fails"]
    assert gloss[gray]["roughplastic"]["fails"] and not gloss[gray]["roughconductor"]["fails"]
    assert gloss[gray]["roughplastic"]["holes"] == pytest.approx(0.02)
    assert gloss[gray]["roughplastic"]["wrong"] == pytest.approx(0.08)
    trans = v["transmission"]
    assert trans[snb]["dielectric"]["fails"] and not trans[gray]["dielectric"]["fails"]
    assert trans[snb]["dielectric"]["drop"] == pytest.approx(0.75)


def test_materials_markdown_and_figure(tmp_path):
    table = materials_analysis.materials_table(_made_up_rows())
    v = materials_analysis.materials_verdicts(table)
    md = materials_analysis.materials_markdown(table, v, "made-up", ["materials_error_x.png"])
    inter = md.split("**Interreflection.**")[1].split("\n")[0]
    assert "worst change is -15.0 points" in inter and "SNB w_t=3 spacetime at 1.7-1.8 m" in inter
    assert "some band: SNB w_t=3 spacetime." in inter  # GRAY loses 2 points only
    gloss = md.split("**Gloss**")[1].split("\n")[0]
    assert "-25.0 points" in gloss and "on roughconductor" in gloss
    assert ("SNB w_t=3 spacetime (roughconductor), GRAY w_t=6 spacetime (roughplastic)."
            in gloss)
    trans = md.split("**Transmission**")[1].split("\n")[0]
    assert "-75.0 points" in trans and "1 of 2 methods have a negative bias" in trans
    assert "| SNB w_t=3 spacetime | 95.0 | 93.0 | 70.0 | 20.0 |" in md  # correct %
    assert "`materials_error_x.png`" in md and "1 failed points" in md
    png = materials_analysis.draw_materials(table, tmp_path / "m.png", "made-up")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_missing_controls_are_said_not_guessed():
    rows = [r for r in _made_up_rows() if r["params"].get("transport") != "direct"]
    table = materials_analysis.materials_table(rows)
    v = materials_analysis.materials_verdicts(table)
    assert v["interreflection"] == {}
    md = materials_analysis.materials_markdown(table, v)
    assert "**Interreflection.** Not measured" in md
