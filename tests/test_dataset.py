"""experiments.dataset.load_dataset on folders written here with sim.formats."""

from __future__ import annotations

import json

import numpy as np
import pytest

from experiments.dataset import load_dataset, to_grey_float
from sim.formats import write_calib_txt, write_pfm, write_png

H, W = 6, 9


def calib(width=W, height=H, ndisp=8):
    k = np.array([[50.0, 0, (width - 1) / 2], [0, 50.0, (height - 1) / 2], [0, 0, 1]])
    return {"cam0": k, "cam1": k, "doffs": 0.0, "baseline": 100.0, "width": width,
            "height": height, "ndisp": ndisp}


def write_capture(root, n_frames=3, *, per_frame=True, seed=0):
    """A dataset in our layout: frame folders, GT with INF, masks, per-frame GT."""
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    write_calib_txt(root / "calib.txt", calib())
    lefts = rng.integers(0, 256, (n_frames, H, W), dtype=np.uint8)
    rights = rng.integers(0, 256, (n_frames, H, W), dtype=np.uint8)
    for i in range(n_frames):
        write_png(root / "im0" / f"{i:04d}.png", lefts[i])
        write_png(root / "im1" / f"{i:04d}.png", rights[i])
    write_png(root / "im0.png", lefts[0])
    write_png(root / "im1.png", rights[0])
    gt = rng.uniform(1, 5, (H, W)).astype(np.float32)
    gt[0, :] = np.inf
    write_pfm(root / "disp0GT.pfm", gt)
    write_pfm(root / "disp1GT.pfm", gt + 0.5)
    write_pfm(root / "depth0GT.pfm", 5.0 / gt)
    mask = np.full((H, W), 255, np.uint8)
    mask[0] = 0
    mask[:, 0] = 128
    write_png(root / "mask0nocc.png", mask)
    gts = []
    if per_frame:
        for i in range(n_frames):
            g = gt + i
            gts.append(g)
            write_pfm(root / "disp0GT" / f"{i:04d}.pfm", g)
            write_png(root / "mask0nocc" / f"{i:04d}.png", np.roll(mask, i, axis=1))
    (root / "capture.json").write_text(json.dumps({"scene": "synthetic", "seed": seed}))
    return lefts, rights, gt, mask, gts


def test_load_our_layout(tmp_path):
    lefts, rights, gt, mask, gts = write_capture(tmp_path / "ds")
    ds = load_dataset(tmp_path / "ds")
    assert ds.left.dtype == np.float32 and ds.left.shape == (3, H, W)
    np.testing.assert_allclose(ds.left, lefts / 255.0, atol=1e-7)
    np.testing.assert_allclose(ds.right, rights / 255.0, atol=1e-7)
    assert ds.n_frames == 3 and ds.shape == (H, W) and ds.ndisp == 8
    assert np.isnan(ds.gt_disparity[0]).all()  # INF -> NaN
    np.testing.assert_array_equal(ds.gt_disparity[1:], gt[1:])
    np.testing.assert_array_equal(ds.gt_disparity_right[1:], gt[1:] + 0.5)
    np.testing.assert_allclose(ds.depth[1:], 5.0 / gt[1:])
    np.testing.assert_array_equal(ds.mask, mask)
    assert ds.gt_disparity_frames.shape == (3, H, W)
    np.testing.assert_array_equal(ds.gt_disparity_frames[2, 1:], gts[2][1:])
    g2, m2 = ds.gt_for_frame(2)
    np.testing.assert_array_equal(m2, np.roll(mask, 2, axis=1))
    assert ds.meta == {"scene": "synthetic", "seed": 0}
    assert ds.focal_px == 50.0 and ds.baseline_m == pytest.approx(0.1)
    assert ds.path == tmp_path / "ds"
    with pytest.raises(ValueError, match="out of range"):
        ds.gt_for_frame(3)


def test_frames_limit_and_static_gt(tmp_path):
    write_capture(tmp_path / "ds", n_frames=4, per_frame=False)
    ds = load_dataset(tmp_path / "ds", frames=2)
    assert ds.left.shape == (2, H, W) and ds.gt_disparity_frames is None
    g, m = ds.gt_for_frame(1)  # static scene: frame 0's GT for every frame
    assert g is ds.gt_disparity and m is ds.mask


def test_middlebury_folder_colour_to_grey(tmp_path):
    import cv2

    rng = np.random.default_rng(1)
    root = tmp_path / "mb"
    root.mkdir()
    rgb0 = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    rgb1 = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    write_png(root / "im0.png", rgb0)
    write_png(root / "im1.png", rgb1)
    write_calib_txt(root / "calib.txt", calib())
    gt = rng.uniform(0, 4, (H, W)).astype(np.float32)
    gt[2, 3] = np.inf
    write_pfm(root / "disp0GT.pfm", gt)
    ds = load_dataset(root)
    assert ds.left.shape == (1, H, W)
    # OpenCV's grey conversion (same Rec. 601 weights, rounded to uint8)
    ref = cv2.cvtColor(rgb0, cv2.COLOR_RGB2GRAY) / 255.0
    np.testing.assert_allclose(ds.left[0], ref, atol=0.51 / 255)
    assert np.isnan(ds.gt_disparity[2, 3])
    assert ds.mask is None and ds.depth is None and ds.meta == {}


def test_to_grey_float_uint16():
    a = np.array([[0, 65535]], np.uint16)
    np.testing.assert_array_equal(to_grey_float(a), [[0.0, 1.0]])
    with pytest.raises(ValueError, match="uint8 or uint16"):
        to_grey_float(np.zeros((2, 2), np.float32))


def test_missing_files_named(tmp_path):
    write_capture(tmp_path / "ds", per_frame=False)
    (tmp_path / "ds" / "calib.txt").unlink()
    with pytest.raises(FileNotFoundError, match="calib.txt"):
        load_dataset(tmp_path / "ds")
    with pytest.raises(FileNotFoundError, match="no such dataset"):
        load_dataset(tmp_path / "nowhere")

    root = tmp_path / "mb"
    root.mkdir()
    write_calib_txt(root / "calib.txt", calib())
    write_png(root / "im0.png", np.zeros((H, W), np.uint8))
    with pytest.raises(FileNotFoundError, match="im1"):
        load_dataset(root)
    write_png(root / "im1.png", np.zeros((H, W), np.uint8))
    assert load_dataset(root).gt_disparity is None
    with pytest.raises(FileNotFoundError, match="disp0GT.pfm"):
        load_dataset(root, require_gt=True)


def test_mismatched_shapes(tmp_path):
    root = tmp_path / "mb"
    root.mkdir()
    write_calib_txt(root / "calib.txt", calib())
    write_png(root / "im0.png", np.zeros((H, W), np.uint8))
    write_png(root / "im1.png", np.zeros((H, W + 1), np.uint8))
    with pytest.raises(ValueError, match="right images"):
        load_dataset(root)
    write_png(root / "im1.png", np.zeros((H, W), np.uint8))
    write_pfm(root / "disp0GT.pfm", np.zeros((H - 1, W), np.float32))
    with pytest.raises(ValueError, match="disp0GT.pfm"):
        load_dataset(root)
    (root / "disp0GT.pfm").unlink()
    write_png(root / "mask0nocc.png", np.zeros((H, W - 2), np.uint8))
    with pytest.raises(ValueError, match="mask0nocc.png"):
        load_dataset(root)
    (root / "mask0nocc.png").unlink()
    write_calib_txt(root / "calib.txt", calib(width=W + 3))
    with pytest.raises(ValueError, match="calib.txt"):
        load_dataset(root)


def test_per_frame_gt_count_must_match(tmp_path):
    write_capture(tmp_path / "ds", n_frames=3)
    (tmp_path / "ds" / "disp0GT" / "0002.pfm").unlink()
    with pytest.raises(ValueError, match="disp0GT"):
        load_dataset(tmp_path / "ds")
    assert load_dataset(tmp_path / "ds", frames=2).gt_disparity_frames.shape == (2, H, W)


def test_frame_count_mismatch(tmp_path):
    write_capture(tmp_path / "ds", n_frames=3, per_frame=False)
    (tmp_path / "ds" / "im1" / "0002.png").unlink()
    with pytest.raises(ValueError, match="3 left frames but 2 right"):
        load_dataset(tmp_path / "ds")
