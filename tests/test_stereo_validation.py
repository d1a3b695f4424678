"""Every engine checks its inputs at the door with a ValueError saying what to pass."""

import numpy as np
import pytest

from stereo import (
    block_match,
    opencv_bm,
    opencv_sgbm,
    scanline_dp,
    sgm,
    spacetime_match,
    spacetime_sequence,
)

H, W = 16, 40
IMG = np.random.default_rng(0).random((H, W)).astype(np.float32)
STACK = np.random.default_rng(1).random((3, H, W)).astype(np.float32)

ENGINES_2D = [block_match, spacetime_match, sgm, scanline_dp]
with_nan = IMG.copy()
with_nan[3, 4] = np.nan
with_inf = IMG.copy()
with_inf[0, 0] = np.inf

COMMON = [
    # (left, right, max_disp, kwargs, message)
    (IMG.tolist(), IMG, 8, {}, "numpy array"),
    (IMG.astype(np.int32), IMG.astype(np.int32), 8, {}, "pass float32"),
    (IMG, IMG.astype(np.float64), 8, {}, "same dtype"),
    (IMG, IMG[:, :-1], 8, {}, "same size"),
    (IMG[0], IMG[0], 8, {}, "dimensions"),
    (with_nan, IMG, 8, {}, "NaN or inf"),
    (IMG, with_inf, 8, {}, "NaN or inf"),
    (IMG, IMG, 8, {"cost": "mse"}, "sad, ssd, zncc, census"),
    (IMG, IMG, 8, {"window": (4, 5)}, "odd"),
    (IMG, IMG, 8, {"window": (5, 17)}, "larger than the image"),
    (IMG, IMG, 8, {"window": 5}, r"\(wx, wy\)"),
    (IMG, IMG, 8, {"window": (5.0, 5)}, "integer"),
    (IMG, IMG, 8, {"window": (9, 9), "cost": "census"}, "at most 65 pixels"),
    (IMG, IMG, 8, {"min_disp": -1}, "min_disp >= 0"),
    (IMG, IMG, 4, {"min_disp": 4}, "must exceed min_disp"),
    (IMG, IMG, W, {}, "less than the image width"),
    (IMG, IMG, 8.5, {}, "integer"),
    (IMG, IMG, 8, {"lr_tolerance": -1}, "lr_tolerance"),
    (IMG, IMG, 8, {"subpixel": "cubic"}, "parabola"),
]


@pytest.mark.parametrize("engine", ENGINES_2D, ids=lambda f: f.__name__)
@pytest.mark.parametrize("left,right,max_disp,kwargs,message", COMMON)
def test_common_errors(engine, left, right, max_disp, kwargs, message):
    with pytest.raises(ValueError, match=message):
        engine(left, right, max_disp, **kwargs)


def test_engine_specific_errors():
    with pytest.raises(ValueError, match=r"\(H, W\) images"):
        block_match(STACK, STACK, 8)
    with pytest.raises(ValueError, match="1 <= wt <= 3"):
        spacetime_match(STACK, STACK, 8, (5, 3, 4))
    with pytest.raises(ValueError, match="1 <= wt <= 3"):
        spacetime_match(STACK, STACK, 8, (5, 3, 0))
    with pytest.raises(ValueError, match="uniqueness_ratio"):
        block_match(IMG, IMG, 8, uniqueness_ratio=-0.1)
    with pytest.raises(ValueError, match="uniqueness_ratio"):
        spacetime_match(STACK, STACK, 8, uniqueness_ratio="high")
    with pytest.raises(ValueError, match="pass 4, 5 or 8"):
        sgm(IMG, IMG, 8, paths=6)
    with pytest.raises(ValueError, match="P2 >= P1"):
        sgm(IMG, IMG, 8, P1=10, P2=5)
    with pytest.raises(ValueError, match="P1"):
        sgm(IMG, IMG, 8, P1=-1)
    with pytest.raises(ValueError, match="'potts', 'l1'"):
        scanline_dp(IMG, IMG, 8, smoothness="huber")
    with pytest.raises(ValueError, match="lam"):
        scanline_dp(IMG, IMG, 8, lam=-2)
    with pytest.raises(ValueError, match=r"\(wx, wy, wt\)"):
        spacetime_sequence(STACK, STACK, 8, (5, 3))
    with pytest.raises(ValueError, match=r"\(F, H, W\)"):
        spacetime_sequence(IMG, IMG, 8, (5, 3, 1))
    with pytest.raises(ValueError, match="1 <= wt <= 3"):
        spacetime_sequence(STACK, STACK, 8, (5, 3, 5))
    with pytest.raises(ValueError, match="same size"):
        opencv_bm(IMG, IMG[1:], 16)
    with pytest.raises(ValueError, match="NaN"):
        opencv_sgbm(with_nan, IMG, 16)


def test_valid_inputs_pass():
    for engine in ENGINES_2D:
        out = engine(IMG, IMG, 8)
        assert out.shape == (H, W) and out.dtype == np.float32
    assert spacetime_sequence(STACK, STACK, 8, (5, 3, 2)).shape == (3, H, W)
