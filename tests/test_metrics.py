"""experiments.evaluation.metrics against hand computations and the definitions in evaluation.md."""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments.evaluation.metrics import (
    RunningDisparityStats,
    average_results,
    disparity_std_map,
    disparity_std_over_trials,
    evaluate_disparity,
    evaluate_frames,
    evaluated_pixels,
    missing_estimate,
)
from experiments.evaluation.registry import threshold_key

INF = np.inf
NAN = np.nan

# 3 x 4 case. Width 4: any |d| > 4 is a hole.
GT = np.array([[1.0, 2.0, 3.0, 2.5],
               [1.5, INF, 2.0, 3.0],
               [0.5, 1.0, 3.5, 2.0]], dtype=np.float32)
MASK = np.array([[255, 255, 255, 255],
                 [255, 0, 255, 255],
                 [255, 128, 128, 255]], dtype=np.uint8)
EST = np.array([[1.0, 2.5, NAN, 3.5],    # e = 0, 0.5 (exactly t), hole, 1.0 (exactly t)
                [3.6, 2.0, 4.5, 0.0],    # e = 2.1, no GT, hole (|d| > width), -3.0
                [0.5, 3.0, INF, -2.5]],  # e = 0, 2.0 (exactly t), hole, -4.5
               dtype=np.float32)

# errors of the estimated pixels, by hand
ERR_ALL = np.array([0.0, 0.5, 1.0, 3.6 - 1.5, -3.0, 0.0, 2.0, -4.5])  # 11 evaluated, 3 holes
ERR_NONOCC = np.array([0.0, 0.5, 1.0, 3.6 - 1.5, -3.0, 0.0, -4.5])  # 9 evaluated, 2 holes


def test_threshold_keys():
    assert [threshold_key(t) for t in (0.5, 1, 2.0, 4)] == ["0_5", "1_0", "2_0", "4_0"]


def test_threshold_definitions_name_their_threshold():
    from experiments.evaluation.registry import metric
    assert metric("bad_1_0").definition.startswith("#(|e| > 1) / n_estimated (ETH3D)")
    assert metric("totbad_0_5").definition.startswith("bad-all-0.5 + invalid")


def test_missing_rule():
    est = np.array([[NAN, INF, -INF, 4.0, 4.01, -4.01, -1.0, 0.0]])
    # width 4: |d| > 4 is missing, |d| == 4 is not
    np.testing.assert_array_equal(missing_estimate(est, 4),
                                  [[True, True, True, False, True, True, False, False]])


def test_all_mask_hand_computed():
    r = evaluate_disparity(EST, GT, MASK)["all"]
    assert r["n_evaluated"] == 11 and r["n_estimated"] == 8 and r["n_missing"] == 3
    assert r["coverage"] == pytest.approx(8 / 11)
    assert r["invalid"] == pytest.approx(3 / 11)
    # strict thresholds: 0.5, 1.0 and 2.0 exactly are not bad at their own threshold
    assert r["bad_0_5"] == pytest.approx(5 / 8)  # 1.0, 2.0, 2.1, 3.0, 4.5
    assert r["bad_1_0"] == pytest.approx(4 / 8)  # 2.0, 2.1, 3.0, 4.5
    assert r["bad_2_0"] == pytest.approx(3 / 8)  # 2.1, 3.0, 4.5
    assert r["bad_4_0"] == pytest.approx(1 / 8)  # 4.5
    assert r["bad_all_1_0"] == pytest.approx(4 / 11)
    assert r["totbad_1_0"] == pytest.approx(7 / 11)
    assert r["totbad_4_0"] == pytest.approx(4 / 11)
    assert r["avgerr"] == pytest.approx(13.1 / 8, rel=1e-6)
    assert r["rms"] == pytest.approx(math.sqrt((0.25 + 1 + 2.1**2 + 9 + 4 + 4.5**2) / 8),
                                     rel=1e-6)
    # sorted |e| = 0, 0, .5, 1, 2, 2.1, 3, 4.5; index floor(8 Q)
    assert r["a50"] == 2.0  # index 4
    assert r["a90"] == 4.5 and r["a95"] == 4.5 and r["a99"] == 4.5  # index 7
    # KITTI: only |e| = 4.5 (gt 2) is > 3 px and > 5 %; |e| = 3.0 is not > 3
    assert r["d1"] == pytest.approx(1 / 8)
    assert r["d1_total"] == pytest.approx((1 + 3) / 11)
    assert r["region"] == "all" and r["aggregation"] == "pooled over pixels"
    assert r["resolution"] == {"width": 4, "height": 3}
    assert r["thresholds"] == [0.5, 1.0, 2.0, 4.0]


def test_nonocc_mask_hand_computed():
    r = evaluate_disparity(EST, GT, MASK)["nonocc"]
    assert r["n_evaluated"] == 9 and r["n_estimated"] == 7
    assert r["coverage"] == pytest.approx(7 / 9)
    a = np.abs(ERR_NONOCC)
    for t in (0.5, 1.0, 2.0, 4.0):
        assert r[f"bad_{threshold_key(t)}"] == pytest.approx(np.sum(a > t) / 7)
    assert r["bad_1_0"] == pytest.approx(3 / 7)  # 2.1, 3.0, 4.5 (2.0 is occluded)
    assert r["totbad_2_0"] == pytest.approx((3 + 2) / 9)
    assert r["avgerr"] == pytest.approx(a.mean(), rel=1e-6)
    assert r["rms"] == pytest.approx(np.sqrt(np.mean(ERR_NONOCC ** 2)), rel=1e-6)
    assert r["a50"] == pytest.approx(1.0)  # sorted 0,0,.5,1,2.1,3,4.5 -> index 3
    assert r["region"] == "nonocc"


def test_mask_selection():
    np.testing.assert_array_equal(evaluated_pixels(GT, MASK, "all"), np.isfinite(GT))
    nonocc = evaluated_pixels(GT, MASK, "nonocc")
    assert nonocc.sum() == 9 and not nonocc[2, 1] and not nonocc[1, 1]
    with pytest.raises(ValueError, match="mask"):
        evaluated_pixels(GT, None, "nonocc")
    with pytest.raises(ValueError, match="'nonocc' or 'all'"):
        evaluated_pixels(GT, MASK, "occ")
    assert set(evaluate_disparity(EST, GT)) == {"all"}  # no mask: only "all"


def test_depth_errors_through_calibration():
    # f = 100 px, B = 100 mm -> f B = 10 px m; d + doffs <= 0 is left out of depth errors
    calib = {"cam0": np.diag([100.0, 100.0, 1.0]), "baseline": 100.0, "doffs": 0.0}
    r = evaluate_disparity(EST, GT, MASK, calib=calib)["all"]
    pairs = np.array([(1.0, 1.0), (2.5, 2.0), (3.5, 2.5), (3.6, 1.5), (0.5, 0.5), (3.0, 1.0)],
                     dtype=np.float32).astype(np.float64)
    z_est, z_gt = 10.0 / pairs[:, 0], 10.0 / pairs[:, 1]
    dz = z_est - z_gt
    assert r["n_depth"] == 6
    assert r["depth_rms_m"] == pytest.approx(np.sqrt(np.mean(dz ** 2)))
    assert r["depth_avgerr_m"] == pytest.approx(np.mean(np.abs(dz)))
    assert r["depth_rel"] == pytest.approx(np.mean(np.abs(dz) / z_gt))
    # doffs = 1: Z = fB / (d + 1); d = 0 now counts, d = -2.5 still does not
    calib["doffs"] = 1.0
    r = evaluate_disparity(EST, GT, MASK, calib=calib)["all"]
    pairs = np.vstack([pairs, [(0.0, 3.0)]])
    dz = 10.0 / (pairs[:, 0] + 1) - 10.0 / (pairs[:, 1] + 1)
    assert r["n_depth"] == 7
    assert r["depth_rms_m"] == pytest.approx(np.sqrt(np.mean(dz ** 2)))


def test_rms_within_one_pixel_by_hand():
    """rms_within_1 and depth_rms_within_1_m: over the estimates within 1 px only (of the depth
    pairs above, errors 0, 0.5, 1.0, 2.1, 0, 2.0: 2.1 and 2.0 are left out)."""
    calib = {"cam0": np.diag([100.0, 100.0, 1.0]), "baseline": 100.0, "doffs": 0.0}
    r = evaluate_disparity(EST, GT, MASK, calib=calib)["all"]
    pairs = np.array([(1.0, 1.0), (2.5, 2.0), (3.5, 2.5), (3.6, 1.5), (0.5, 0.5), (3.0, 1.0)],
                     dtype=np.float32).astype(np.float64)
    e = pairs[:, 0] - pairs[:, 1]
    est, gt = EST[np.isfinite(GT)], GT[np.isfinite(GT)]
    errors = (est - gt)[np.isfinite(est)].astype(np.float64)
    within = errors[np.abs(errors) <= 1]
    assert r["rms_within_1"] == pytest.approx(np.sqrt(np.mean(within ** 2)))
    keep = np.abs(e) <= 1
    dz = 10.0 / pairs[keep, 0] - 10.0 / pairs[keep, 1]
    assert r["depth_rms_within_1_m"] == pytest.approx(np.sqrt(np.mean(dz ** 2)))
    assert r["depth_rms_within_1_m"] < r["depth_rms_m"]


def test_nothing_estimated():
    gt = np.full((3, 5), 2.0, np.float32)
    est = np.full((3, 5), np.nan, np.float32)
    calib = {"cam0": np.eye(3) * 100, "baseline": 100.0}
    r = evaluate_disparity(est, gt, calib=calib)["all"]
    assert r["n_estimated"] == 0 and r["coverage"] == 0.0 and r["invalid"] == 1.0
    for t in ("0_5", "1_0", "2_0", "4_0"):
        assert r[f"bad_{t}"] == 1.0 and r[f"totbad_{t}"] == 1.0 and r[f"bad_all_{t}"] == 0.0
    for k in ("avgerr", "rms", "a50", "a90", "a95", "a99", "depth_rms_m", "depth_rel"):
        assert r[k] == math.inf
    assert r["d1"] == 1.0 and r["d1_total"] == 1.0


def test_nothing_evaluated_is_nan_not_crash():
    r = evaluate_disparity(np.ones((2, 3)), np.full((2, 3), np.inf))["all"]
    assert r["n_evaluated"] == 0 and math.isnan(r["coverage"])


def test_quantile_index_floor_n_q():
    rng = np.random.default_rng(0)
    for n in (1, 7, 10, 20, 100, 201):
        errs = rng.permutation(np.arange(n, dtype=np.float64))  # sorted |e| = 0..n-1
        gt = np.full((1, n), 0.5)
        r = evaluate_disparity(gt + errs[None] * 1e-3, gt)["all"]
        for q in (50, 90, 95, 99):
            idx = min(int(np.floor(n * q / 100)), n - 1)
            assert r[f"a{q}"] == pytest.approx(idx * 1e-3, abs=1e-9), (n, q)
    # n = 100: a99 is the largest error (index 99), a50 index 50
    errs = np.arange(100) * 0.01
    r = evaluate_disparity((5.0 + errs)[None], np.full((1, 100), 5.0))["all"]
    assert r["a99"] == pytest.approx(0.99) and r["a50"] == pytest.approx(0.50)


def test_kitti_d1_relative_criterion():
    # wide image so large disparities are estimates, not holes
    gt = np.array([[100.0, 50.0, 10.0, 10.0, 60.0]])
    est = gt + np.array([[4.0, 4.0, 3.0, 3.5, -3.5]])
    w = np.full((1, 200), np.nan)
    g = np.full((1, 200), np.nan)
    w[:, :5], g[:, :5] = est, gt
    r = evaluate_disparity(w, g)["all"]
    # 4/100 = 4 % no; 4/50 = 8 % yes; 3.0 not > 3; 3.5/10 yes; 3.5/60 = 5.8 % yes
    assert r["d1"] == pytest.approx(3 / 5)


def test_max_disparity_clips_like_middlebury():
    pad = np.full((1, 7), np.nan)  # width 10, so 3.9 is an estimate
    gt = np.hstack([[[1.0, 3.0, 2.0]], pad])
    est = np.hstack([[[-1.0, 3.9, 2.0]], pad])
    r = evaluate_disparity(est, gt)["all"]
    assert r["avgerr"] == pytest.approx((2.0 + 0.9) / 3)
    r = evaluate_disparity(est, gt, max_disparity=3)["all"]
    assert r["avgerr"] == pytest.approx((1.0 + 0.0) / 3)  # -1 -> 0, 3.9 -> 3
    assert r["max_disparity"] == 3.0


def test_frames_pooled_by_concatenating_pixels():
    rng = np.random.default_rng(3)
    gts = rng.uniform(1, 20, (2, 6, 30))
    ests = gts + rng.normal(0, 1.5, gts.shape)
    ests[0, :2] = np.nan  # frame 0 has many holes
    masks = np.where(rng.random(gts.shape) < 0.8, 255, 128).astype(np.uint8)
    pooled = evaluate_frames(ests, gts, masks)
    # same as one image made of both frames stacked vertically (same width)
    tall = evaluate_disparity(ests.reshape(12, 30), gts.reshape(12, 30), masks.reshape(12, 30))
    for which in ("nonocc", "all"):
        for k in ("coverage", "bad_1_0", "rms", "a50", "a95", "d1_total", "n_evaluated"):
            assert pooled[which][k] == pytest.approx(tall[which][k])
    assert pooled["all"]["n_frames"] == 2
    # a static GT is broadcast to every frame
    static = evaluate_frames(ests, gts[0])["all"]
    assert static["n_evaluated"] == 2 * gts[0].size


def test_average_results_means_per_image():
    gt = np.full((1, 4), 2.0)
    a = evaluate_disparity(np.array([[2.0, 2.0, 2.0, 3.5]]), gt)  # bad_1_0 = 1/4
    b = evaluate_disparity(np.array([[2.0, np.nan, np.nan, np.nan]]), gt)  # bad_1_0 = 0
    avg = average_results([a, b])["all"]
    assert avg["bad_1_0"] == pytest.approx((0.25 + 0.0) / 2)
    assert avg["coverage"] == pytest.approx((1.0 + 0.25) / 2)
    assert avg["n_evaluated"] == 8 and avg["n_estimated"] == 5
    assert avg["aggregation"] == "mean over 2 images"
    one = average_results([a["all"], b["all"]])
    assert one["rms"] == pytest.approx((1.5 / 2 + 0.0) / 2)  # sqrt(1.5^2 / 4) and 0
    with pytest.raises(ValueError):
        average_results([])


def test_std_over_trials():
    # values kept below the width (2 px) so that none counts as a hole
    stack = np.array([
        [[1.0, 2.0], [0.5, 0.0]],
        [[1.5, 2.0], [np.nan, 0.0]],
        [[0.2, 2.0], [0.7, 1.9]],
    ])
    sd = disparity_std_map(stack)
    assert sd[0, 0] == pytest.approx(np.std([1.0, 1.5, 0.2]))
    assert sd[0, 1] == 0.0 and np.isnan(sd[1, 0])  # a hole in one trial: no value
    # pixels estimated in all trials: (0,0), (0,1), (1,1)
    expected = np.mean([np.std([1.0, 1.5, 0.2]), 0.0, np.std([0, 0, 1.9])])
    assert disparity_std_over_trials(stack) == pytest.approx(expected)
    mask = np.array([[255, 128], [255, 255]], np.uint8)
    expected = np.mean([np.std([1.0, 1.5, 0.2]), np.std([0, 0, 1.9])])
    assert disparity_std_over_trials(stack, mask) == pytest.approx(expected)
    assert disparity_std_over_trials(stack, ddof=1) > disparity_std_over_trials(stack)
    assert np.isnan(disparity_std_over_trials(np.full((3, 2, 2), np.nan)))
    with pytest.raises(ValueError, match="R >= 2"):
        disparity_std_map(stack[:1])


def _trial_stack(rng, trials, h, w, spread):
    """float32 (trials, h, w) sub-pixel disparities with holes (NaN, inf, |d| > w) and
    outlier trials, as a matcher gives them."""
    base = rng.uniform(0.5, w - 1.0, (h, w))
    stack = (base + rng.normal(0, spread, (trials, h, w))).astype(np.float32)
    holes = rng.random(stack.shape)
    stack[holes < 0.05] = np.nan
    stack[(holes >= 0.05) & (holes < 0.06)] = np.inf
    stack[(holes >= 0.06) & (holes < 0.065)] = w + 3.0
    outliers = (holes >= 0.065) & (holes < 0.08)
    stack[outliers] = rng.uniform(0, w, outliers.sum()).astype(np.float32)
    return stack


@pytest.mark.parametrize("trials, spread", [(2, 0.3), (5, 0.01), (20, 1e-4), (20, 0.5),
                                            (50, 2.0)])
def test_running_stats_equal_the_two_pass_std(trials, spread):
    rng = np.random.default_rng(trials)
    h, w = 60, 80
    stack = _trial_stack(rng, trials, h, w, spread)
    stack[:, 0, 0] = 7.25  # the same value in every trial: std exactly 0
    running = RunningDisparityStats()
    for disparity in stack:
        running.add(disparity)
    assert running.count == trials and running.shape == (h, w)
    np.testing.assert_array_equal(running.std_map(), disparity_std_map(stack))
    np.testing.assert_array_equal(running.std_map(ddof=1), disparity_std_map(stack, ddof=1))
    assert running.std_map()[0, 0] == 0.0
    mask = rng.choice(np.array([0, 128, 255], np.uint8), (h, w), p=[0.1, 0.2, 0.7])
    for m in (None, mask, mask == 128):
        assert running.std_over_trials(m) == disparity_std_over_trials(stack, m)
    estimated = ~missing_estimate(stack).any(axis=0)
    mean = running.mean_map()
    np.testing.assert_array_equal(np.isfinite(mean), estimated)
    np.testing.assert_allclose(mean[estimated], stack[:, estimated].mean(axis=0, dtype=np.float64),
                               rtol=1e-13)


def test_running_stats_edge_cases():
    running = RunningDisparityStats()
    with pytest.raises(ValueError, match="at least 1 maps"):
        running.mean_map()
    running.add(np.full((2, 3), np.nan))
    with pytest.raises(ValueError, match="at least 2 maps"):
        running.std_map()
    running.add(np.ones((2, 3)))
    assert np.isnan(running.std_over_trials())  # no pixel estimated in both trials
    with pytest.raises(ValueError, match="differs"):
        running.add(np.ones((3, 3)))
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        running.add(np.ones((2, 2, 3)))
    with pytest.raises(ValueError, match="differs"):
        running.std_over_trials(np.ones((3, 3), np.uint8))


def test_bad_input():
    with pytest.raises(ValueError, match="differs"):
        evaluate_disparity(np.zeros((3, 4)), np.zeros((3, 5)))
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        evaluate_disparity(np.zeros((2, 3, 4)), np.zeros((3, 4)))
    with pytest.raises(ValueError, match="thresholds"):
        evaluate_disparity(EST, GT, thresholds=(-1.0,))
    with pytest.raises(ValueError, match="mask shape"):
        evaluate_disparity(EST, GT, MASK[:2])
    with pytest.raises(ValueError, match="calib"):
        evaluate_disparity(EST, GT, calib={"baseline": 1.0})


def test_random_map_against_a_per_pixel_loop():
    rng = np.random.default_rng(7)
    h, w = 12, 40
    gt = rng.uniform(0, 30, (h, w))
    gt[rng.random((h, w)) < 0.1] = np.inf
    est = gt + rng.normal(0, 1.5, (h, w))
    est[rng.random((h, w)) < 0.15] = np.nan
    est[0, :3] = 55.0  # beyond the width: holes
    mask = rng.choice(np.array([0, 128, 255], np.uint8), (h, w), p=[0.05, 0.15, 0.8])
    res = evaluate_disparity(est, gt, mask)
    for which in ("nonocc", "all"):
        errs, n_eval = [], 0
        for y in range(h):
            for x in range(w):
                if not np.isfinite(gt[y, x]) or (which == "nonocc" and mask[y, x] != 255):
                    continue
                n_eval += 1
                d = est[y, x]
                if np.isfinite(d) and abs(d) <= w:
                    errs.append(d - gt[y, x])
        errs = np.array(errs)
        r = res[which]
        assert r["n_evaluated"] == n_eval and r["n_estimated"] == len(errs)
        assert r["bad_2_0"] == pytest.approx(np.sum(np.abs(errs) > 2) / len(errs))
        assert r["totbad_2_0"] == pytest.approx(
            (np.sum(np.abs(errs) > 2) + n_eval - len(errs)) / n_eval)
        assert r["rms"] == pytest.approx(np.sqrt(np.mean(errs ** 2)))
        assert r["a90"] == pytest.approx(np.sort(np.abs(errs))[int(len(errs) * 0.9)])
