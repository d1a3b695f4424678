"""OpenCV adapters against OpenCV called directly, and the engine registry."""

import cv2
import numpy as np
import pytest
from test_stereo_local import planar_pair, projected_stack

from stereo import block_match, opencv_bm, opencv_sgbm, sgm, spacetime_match
from stereo.engines import ENGINES, describe, run_engine


def direct(matcher, left, right, min_disp):
    """OpenCV's output converted by hand: /16, invalid ((minDisparity - 1) * 16) -> NaN."""
    raw = matcher.compute(left, right)
    out = raw.astype(np.float32) / 16
    out[raw <= (min_disp - 1) * 16] = np.nan
    return out


def pair_u8(seed):
    left, right, _ = planar_pair(seed, h=40, w=96)
    return (np.rint(left[0] * 255).astype(np.uint8), np.rint(right[0] * 255).astype(np.uint8),
            left[0], right[0])


@pytest.mark.parametrize("min_disp,max_disp,block,lr", [(0, 16, 5, None), (2, 34, 7, 1)])
def test_opencv_bm_matches_opencv(min_disp, max_disp, block, lr):
    lu, ru, lf, rf = pair_u8(20)
    bm = cv2.StereoBM_create(numDisparities=max_disp - min_disp, blockSize=block)
    bm.setMinDisparity(min_disp)
    bm.setDisp12MaxDiff(-1 if lr is None else lr)
    want = direct(bm, lu, ru, min_disp)
    for lft, rgt in ((lu, ru), (lf, rf)):  # uint8, and float32 in [0, 1]
        got = opencv_bm(lft, rgt, max_disp, block, min_disp=min_disp, lr_tolerance=lr)
        assert got.dtype == np.float32
        np.testing.assert_array_equal(got, want)
    assert 0.3 < np.isfinite(want).mean() < 1


@pytest.mark.parametrize("mode,cv_mode", [("sgbm", cv2.STEREO_SGBM_MODE_SGBM),
                                          ("hh", cv2.STEREO_SGBM_MODE_HH)])
def test_opencv_sgbm_matches_opencv(mode, cv_mode):
    lu, ru, lf, rf = pair_u8(21)
    sg = cv2.StereoSGBM_create(minDisparity=1, numDisparities=16, blockSize=5, P1=200,
                               P2=800, disp12MaxDiff=1, mode=cv_mode)
    want = direct(sg, lu, ru, 1)
    got = opencv_sgbm(lf, rf, 17, 5, min_disp=1, P1=200, P2=800, lr_tolerance=1, mode=mode)
    np.testing.assert_array_equal(got, want)
    assert 0.3 < np.isfinite(want).mean() < 1
    # default penalties are OpenCV's advice 8 and 32 times the block area
    np.testing.assert_array_equal(opencv_sgbm(lu, ru, 17, 5, min_disp=1, lr_tolerance=1,
                                              mode=mode), want)


@pytest.mark.parametrize("engine", ["bm", "sgbm"])
def test_opencv_range_not_a_multiple_of_16_is_rounded_up_and_cropped(engine):
    """max_disp - min_disp = 20: OpenCV searches 32 disparities; integer winners >= max_disp
    (d >= 20.5) are NaN, winners at 20 keep no offset towards 21."""
    lu, ru, _, _ = pair_u8(23)
    if engine == "bm":
        m = cv2.StereoBM_create(numDisparities=32, blockSize=5)
        m.setMinDisparity(1)
        got = opencv_bm(lu, ru, 21, 5, min_disp=1)
    else:
        m = cv2.StereoSGBM_create(minDisparity=1, numDisparities=32, blockSize=5, P1=200,
                                  P2=800)
        got = opencv_sgbm(lu, ru, 21, 5, min_disp=1, P1=200, P2=800)
    want = direct(m, lu, ru, 1)
    want[want >= 20.5] = np.nan
    want[want > 20] = 20
    np.testing.assert_array_equal(got, want)
    assert np.isfinite(got).mean() > 0.3 and np.nanmax(got) <= 20


def test_opencv_rejects_what_opencv_cannot_do():
    lu, ru, _, _ = pair_u8(22)
    with pytest.raises(ValueError, match="rounds up to 96"):
        opencv_bm(lu, ru, 90, 5)  # 90 -> 96 disparities do not fit the 96-px image
    with pytest.raises(ValueError, match="between 5 and 255"):
        opencv_bm(lu, ru, 16, 3)
    with pytest.raises(ValueError, match="odd"):
        opencv_sgbm(lu, ru, 16, 4)
    with pytest.raises(ValueError, match="mode"):
        opencv_sgbm(lu, ru, 16, 5, mode="fast")
    with pytest.raises(ValueError, match="P2"):
        opencv_sgbm(lu, ru, 16, 5, P1=100, P2=10)


# ---------------------------------------------------------------------------------------------
# Registry
# ---------------------------------------------------------------------------------------------

def test_registry_names_and_descriptions():
    assert set(ENGINES) == {"bm", "spacetime", "sgm", "spacetime-sgm", "dp", "depth-camera",
                            "opencv-bm", "opencv-sgbm"}
    assert set(describe()) == set(ENGINES)
    assert all(isinstance(v, str) and v for v in describe().values())
    assert {n for n, e in ENGINES.items() if e.spacetime} == {"spacetime", "spacetime-sgm"}


def test_every_engine_runs_on_pairs_and_stacks():
    left, right, d = projected_stack(4, h=24, w=64)
    for name in ENGINES:
        for lft, rgt in ((left[0], right[0]), (left, right)):
            out = run_engine(name, lft, rgt, max_disp=16)
            assert out.shape == (24, 64) and out.dtype == np.float32
            assert np.isfinite(out).mean() > 0.3
    # spatial engines match frame 0 of a stack; space-time engines use every frame
    np.testing.assert_array_equal(run_engine("bm", left, right, max_disp=16),
                                  block_match(left[0], right[0], 16))
    np.testing.assert_array_equal(run_engine("spacetime", left, right, max_disp=16),
                                  spacetime_match(left, right, 16))
    np.testing.assert_array_equal(run_engine("spacetime-sgm", left, right, max_disp=16,
                                             window=(3, 3), paths=5),
                                  sgm(left, right, 16, (3, 3), paths=5))
    np.testing.assert_array_equal(run_engine("opencv-bm", left, right, max_disp=16,
                                             window=(7, 7), lr_check=False),
                                  opencv_bm(left[0], right[0], 16, 7))


def test_run_engine_errors():
    left, right, _ = projected_stack(2, h=16, w=40)
    with pytest.raises(ValueError, match="unknown engine .* bm"):
        run_engine("nope", left, right, max_disp=8)
    with pytest.raises(ValueError, match="no option 'P1'.*window"):
        run_engine("bm", left, right, max_disp=16, P1=3)
    with pytest.raises(ValueError, match="square"):
        run_engine("opencv-bm", left, right, max_disp=16, window=(5, 7))
    with pytest.raises(ValueError, match="cost"):
        run_engine("opencv-sgbm", left, right, max_disp=16, cost="census")
