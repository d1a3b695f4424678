"""OpenCV baselines (StereoBM, StereoSGBM) with this package's conventions.

Both take float32 images in [0, 1] (rounded to 8 bits) or uint8, search
d = min_disp .. max_disp - 1, and return float32 disparity (OpenCV's fixed point / 16) with
NaN where OpenCV marks a pixel invalid ((minDisparity - 1) * 16 or less). OpenCV needs
numDisparities to be a multiple of 16: a range max_disp - min_disp that is not is searched
rounded up to the next multiple of 16 and the result cropped to the range asked for (an
integer winner at max_disp or beyond becomes NaN, one at max_disp - 1 loses a sub-pixel offset
towards max_disp; OpenCV leaves its usual band of min_disp + numDisparities columns at the
left border invalid).
"""

from __future__ import annotations

import cv2
import numpy as np

from .validation import check_choice, check_number, check_problem

__all__ = ["opencv_bm", "opencv_sgbm", "SGBM_MODES", "to_uint8", "from_opencv"]

SGBM_MODES = {
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "sgbm3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "hh4": cv2.STEREO_SGBM_MODE_HH4,
}


def to_uint8(grey: np.ndarray) -> np.ndarray:
    """uint8 image from float32 grey levels (0..255), rounded and clipped."""
    return np.ascontiguousarray(np.clip(np.rint(grey), 0, 255).astype(np.uint8))


def from_opencv(disp16: np.ndarray, min_disp: int) -> np.ndarray:
    """float32 disparity from OpenCV's int16 (x16) output; NaN where OpenCV marks a pixel
    invalid ((min_disp - 1) * 16 or less)."""
    d = disp16.astype(np.float32) / np.float32(16.0)
    d[disp16 <= (min_disp - 1) * 16] = np.nan
    return d


def _prepare(left, right, max_disp, block_size, min_disp, engine):
    """(problem, left uint8, right uint8, OpenCV's numDisparities: the range rounded up to a
    multiple of 16)."""
    pb = check_problem(left, right, max_disp, (block_size, block_size), min_disp=min_disp,
                       spatial_only=True, engine=engine)
    n16 = -(-pb.ndisp // 16) * 16
    width = pb.left.shape[2]
    if n16 != pb.ndisp and pb.min_disp + n16 >= width:
        most = 16 * ((width - pb.min_disp - 1) // 16)
        raise ValueError(f"{engine}: OpenCV searches multiples of 16 disparities: {pb.ndisp} "
                         f"rounds up to {n16}, which the {width}-px wide image cannot hold; "
                         f"pass max_disp - min_disp <= {most}")
    return pb, to_uint8(pb.left[0]), to_uint8(pb.right[0]), n16


def _cropped(disp: np.ndarray, pb, n16: int) -> np.ndarray:
    """``disp`` of a range rounded up to ``n16`` disparities, cropped to min_disp ..
    max_disp - 1: NaN where the integer winner is max_disp or more (d >= max_disp - 0.5), and
    max_disp - 1 without its sub-pixel offset where OpenCV refined towards max_disp (our
    engines fit no offset at the end of the range either)."""
    if n16 == pb.ndisp:
        return disp
    top = np.float32(pb.max_disp - 1)
    disp[disp >= top + np.float32(0.5)] = np.nan
    disp[disp > top] = top
    return disp


def _lr(lr_tolerance, engine) -> int:
    if lr_tolerance is None:
        return -1
    return int(check_number(lr_tolerance, "lr_tolerance", low=0.0, engine=engine))


def opencv_bm(left, right, max_disp, block_size=5, *, min_disp=0, lr_tolerance=None,
              uniqueness_ratio=15, texture_threshold=10, prefilter_cap=31,
              speckle_window=0, speckle_range=0):
    """cv2.StereoBM on a rectified pair, as float32 disparity with NaN = invalid.

    Parameters
    ----------
    left, right : ndarray, (H, W)
        float32 in [0, 1] or uint8.
    max_disp : int
        One past the largest disparity (OpenCV searches max_disp - min_disp rounded up to a
        multiple of 16; the result is cropped to the range, see the module docstring).
    block_size : int
        Odd, 5..255 (OpenCV's limits).
    lr_tolerance : int or None
        OpenCV's disp12MaxDiff (None: no L/R check, OpenCV's default).
    uniqueness_ratio, texture_threshold, prefilter_cap, speckle_window, speckle_range
        The StereoBM settings of the same names (OpenCV's defaults).

    Returns
    -------
    ndarray, float32 (H, W)
    """
    engine = "opencv_bm"
    if not isinstance(block_size, (int, np.integer)) or not 5 <= block_size <= 255:
        raise ValueError(f"{engine}: block_size={block_size!r}; OpenCV's StereoBM needs an odd "
                         "block size between 5 and 255")
    pb, lu, ru, n16 = _prepare(left, right, max_disp, block_size, min_disp, engine)
    bm = cv2.StereoBM_create(numDisparities=n16, blockSize=int(block_size))
    bm.setMinDisparity(pb.min_disp)
    bm.setDisp12MaxDiff(_lr(lr_tolerance, engine))
    bm.setUniquenessRatio(int(uniqueness_ratio))
    bm.setTextureThreshold(int(texture_threshold))
    bm.setPreFilterCap(int(prefilter_cap))
    bm.setSpeckleWindowSize(int(speckle_window))
    bm.setSpeckleRange(int(speckle_range))
    return _cropped(from_opencv(bm.compute(lu, ru), pb.min_disp), pb, n16)


def opencv_sgbm(left, right, max_disp, block_size=5, *, min_disp=0, P1=None, P2=None,
                mode="sgbm", lr_tolerance=None, uniqueness_ratio=0, prefilter_cap=0,
                speckle_window=0, speckle_range=0):
    """cv2.StereoSGBM on a rectified pair, as float32 disparity with NaN = invalid.

    Parameters
    ----------
    block_size : int
        Odd, >= 1.
    P1, P2 : int or None
        Smoothness penalties; None: OpenCV's advice 8 * block_size^2 and 32 * block_size^2.
    mode : {"sgbm", "hh", "sgbm3way", "hh4"}
        "sgbm" = MODE_SGBM (5 directions), "hh" = 8 directions, "hh4" = 4.
    lr_tolerance : int or None
        disp12MaxDiff (None: no L/R check).
    uniqueness_ratio, prefilter_cap, speckle_window, speckle_range
        The StereoSGBM settings of the same names (OpenCV's defaults: 0).

    Returns
    -------
    ndarray, float32 (H, W)
    """
    engine = "opencv_sgbm"
    if not isinstance(block_size, (int, np.integer)) or block_size < 1 or block_size % 2 == 0:
        raise ValueError(f"{engine}: block_size={block_size!r}; pass an odd block size >= 1")
    check_choice(mode, "mode", tuple(SGBM_MODES), engine=engine)
    pb, lu, ru, n16 = _prepare(left, right, max_disp, block_size, min_disp, engine)
    n = int(block_size) ** 2
    p1 = 8 * n if P1 is None else int(check_number(P1, "P1", low=0.0, engine=engine))
    p2 = 32 * n if P2 is None else int(check_number(P2, "P2", low=0.0, engine=engine))
    if p2 < p1:
        raise ValueError(f"{engine}: P2={p2} is smaller than P1={p1}; pass P2 >= P1")
    sg = cv2.StereoSGBM_create(minDisparity=pb.min_disp, numDisparities=n16,
                               blockSize=int(block_size), P1=p1, P2=p2,
                               disp12MaxDiff=_lr(lr_tolerance, engine),
                               preFilterCap=int(prefilter_cap),
                               uniquenessRatio=int(uniqueness_ratio),
                               speckleWindowSize=int(speckle_window),
                               speckleRange=int(speckle_range), mode=SGBM_MODES[mode])
    return _cropped(from_opencv(sg.compute(lu, ru), pb.min_disp), pb, n16)
