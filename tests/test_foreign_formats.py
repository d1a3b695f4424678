"""sim.dataset.foreign: KITTI 16-bit disparity PNGs against the KITTI devkit's definition (and
Pillow as an independent PNG codec), and the ground truth of every layout ``eval`` reads, on
tiny folders written here with known arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image
from test_dataset import synthetic_capture

from sim.dataset import (
    GroundTruth,
    ground_truth_layout,
    kitti_png_values,
    load_ground_truth,
    read_estimate,
    read_kitti_disparity,
    write_dataset,
    write_kitti_disparity,
)
from sim.io import write_calib_txt, write_pfm, write_png

H, W = 5, 7


def devkit_value(d: float) -> int:
    """One pixel as the KITTI devkit's disp_write.m stores it: I = D * 256, I(D == 0) = 1,
    I(I < 0) = 0 (negative or invalid: no value), then MATLAB's uint16, which rounds halves
    away from zero (a value that rounds to 0 would read back as "no value": both devkits keep
    a valid pixel at >= 1)."""
    if not math.isfinite(d) or d < 0:
        return 0
    return max(1, int(math.floor(d * 256 + 0.5)))


def pil_read(path) -> np.ndarray:
    with Image.open(path) as im:
        assert im.mode in ("I;16", "I;16B", "I")
        return np.array(im, dtype=np.int64)


def calib(width=W, height=H, f=50.0, baseline=100.0):
    k = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]])
    return {"cam0": k, "cam1": k, "doffs": 0.0, "baseline": baseline, "width": width,
            "height": height, "ndisp": 16}


# ------------------------------------------------------------------------------ KITTI PNGs


@pytest.mark.parametrize("d, value", [
    (0.0, 1),                  # d = 0 is stored as 1 (0 means "no value")
    (1 / 1024, 1),             # 0.25 rounds to 0: kept valid at 1
    (1 / 512, 1),              # 0.5: halves away from zero
    (3 / 512, 2),              # 1.5 -> 2
    (5 / 512, 3),              # 2.5 -> 3 (round-half-even would give 2)
    (1.0, 256),
    (100.25, 25664),
    (65535 / 256, 65535),      # the largest storable disparity
    (float("nan"), 0), (float("inf"), 0), (-1.0, 0),
])
def test_kitti_encoding_matches_the_devkit(d, value):
    assert devkit_value(d) == value  # the reference itself, by hand
    assert kitti_png_values(np.array([[d]]))[0, 0] == value


def test_kitti_round_trip_against_pillow(tmp_path):
    rng = np.random.default_rng(7)
    d = rng.uniform(0, 250, (H, W)).astype(np.float32)
    d[0, 0], d[0, 1], d[0, 2], d[1, 0] = np.nan, np.inf, -2.0, 0.0
    write_kitti_disparity(tmp_path / "d.png", d)
    raw = pil_read(tmp_path / "d.png")  # decoded by another library than the writer's
    expected = np.array([[devkit_value(float(v)) for v in row] for row in d])
    np.testing.assert_array_equal(raw, expected)
    back = read_kitti_disparity(tmp_path / "d.png")
    assert back.dtype == np.float32 and back.shape == (H, W)
    valid = expected > 0
    np.testing.assert_array_equal(np.isnan(back), ~valid)
    np.testing.assert_array_equal(back[valid], expected[valid] / 256.0)
    ok = valid & (d >= 1 / 256)
    assert np.all(np.abs(back[ok] - d[ok]) <= 1 / 512)  # rounding to the nearest 1/256 px
    assert back[1, 0] == 1 / 256


def test_reading_a_kitti_png_written_by_pillow(tmp_path):
    raw = np.array([[0, 1, 256, 65535], [300, 0, 12345, 2]], dtype=np.uint16)
    Image.fromarray(raw).save(tmp_path / "gt.png")
    d = read_kitti_disparity(tmp_path / "gt.png")
    expected = np.where(raw == 0, np.nan, raw / 256.0)
    np.testing.assert_array_equal(d, expected.astype(np.float32))
    np.testing.assert_array_equal(read_estimate(tmp_path / "gt.png"), d)


def test_kitti_pngs_that_are_not_16_bit_grey_are_refused(tmp_path):
    write_png(tmp_path / "grey8.png", np.zeros((H, W), np.uint8))
    write_png(tmp_path / "rgb16.png", np.zeros((H, W, 3), np.uint16))
    (tmp_path / "junk.png").write_bytes(b"not a png at all")
    for name, text in (("grey8.png", "uint8 with 1 channel"), ("rgb16.png", "3 channel"),
                       ("junk.png", "not a readable PNG")):
        with pytest.raises(ValueError, match=text) as exc:
            read_kitti_disparity(tmp_path / name)
        assert name in str(exc.value) and len(str(exc.value).splitlines()) == 1
    with pytest.raises(FileNotFoundError):
        read_kitti_disparity(tmp_path / "absent.png")


def test_a_disparity_beyond_the_kitti_range_is_refused():
    with pytest.raises(ValueError, match="2 pixel.*255.996 px.*PFM"):
        kitti_png_values(np.array([[10.0, 256.0, 300.0]]))


def test_read_estimate_takes_one_channel_pfms(tmp_path):
    d = np.arange(H * W, dtype=np.float32).reshape(H, W)
    d[1, 1] = np.inf
    write_pfm(tmp_path / "d.pfm", d)
    np.testing.assert_array_equal(read_estimate(tmp_path / "d.pfm"), d)
    write_pfm(tmp_path / "rgb.pfm", np.zeros((H, W, 3), np.float32))
    with pytest.raises(ValueError, match="1-channel"):
        read_estimate(tmp_path / "rgb.pfm")


# ---------------------------------------------------------------------------- the layouts


def _gt(seed=0, shape=(H, W)):
    g = np.random.default_rng(seed).uniform(1, 9, shape).astype(np.float32)
    g[0, :2] = np.inf
    return g


def _mask(shape=(H, W)):
    m = np.full(shape, 255, np.uint8)
    m[:, 0] = 128
    m[0, :2] = 0
    return m


def _nan(a):
    return np.where(np.isfinite(a), a, np.nan)


def test_our_dynamic_dataset_gives_every_frame(tmp_path):
    cap = synthetic_capture(3, dynamic=True)
    root = write_dataset(cap, tmp_path / "ds")
    assert ground_truth_layout(root) == "activestereo"
    gt = load_ground_truth(root, right=True)
    assert isinstance(gt, GroundTruth) and gt.dynamic and gt.n_frames == 3
    assert gt.calib["baseline"] == pytest.approx(100.0)  # mm
    for f in range(3):
        disp, mask = gt.for_frame(f)
        np.testing.assert_array_equal(disp, _nan(cap.gt_left[f].disparity))
        np.testing.assert_array_equal(mask, cap.gt_left[f].mask())
    np.testing.assert_array_equal(gt.disparity_right, _nan(cap.gt_right[0].disparity))
    with pytest.raises(ValueError, match="frame 3 out of range.*0..2"):
        gt.for_frame(3)


def test_middeval3_folder_needs_no_images(tmp_path):
    root = tmp_path / "mev3"
    write_pfm(root / "disp0GT.pfm", _gt())
    write_png(root / "mask0nocc.png", _mask())
    write_calib_txt(root / "calib.txt", calib())
    gt = load_ground_truth(root)
    assert gt.layout == "middeval3" and not gt.dynamic and gt.n_frames == 1
    np.testing.assert_array_equal(gt.disparity, _nan(_gt()))
    np.testing.assert_array_equal(gt.mask, _mask())
    assert gt.mask_source == "mask0nocc.png" and gt.calib["cam0"][0, 0] == 50.0
    # without calib.txt: no calibration (disparity metrics only)
    (root / "calib.txt").unlink()
    assert load_ground_truth(root).calib is None


def test_middeval3_size_mismatches_are_one_line_each(tmp_path):
    root = tmp_path / "mev3"
    write_pfm(root / "disp0GT.pfm", _gt())
    write_calib_txt(root / "calib.txt", calib(width=W + 1))
    with pytest.raises(ValueError, match=f"width={W + 1} height={H}.*{W}x{H}"):
        load_ground_truth(root)
    write_calib_txt(root / "calib.txt", calib())
    write_png(root / "mask0nocc.png", _mask((H + 1, W)))
    with pytest.raises(ValueError, match=f"mask0nocc.png: {W}x{H + 1} but disp0GT.pfm"):
        load_ground_truth(root)


def test_a_hand_made_sequence_with_per_frame_gt(tmp_path):
    root = tmp_path / "seq"
    for f in range(3):
        write_pfm(root / "disp0GT" / f"{f:04d}.pfm", _gt(seed=f))
        write_png(root / "mask0nocc" / f"{f:04d}.png", np.roll(_mask(), f, axis=1))
    gt = load_ground_truth(root)
    assert gt.layout == "middeval3" and gt.dynamic and gt.n_frames == 3
    np.testing.assert_array_equal(gt.disparity, _nan(_gt(seed=0)))  # frame 0 stands for it
    disp, mask = gt.for_frame(2)
    np.testing.assert_array_equal(disp, _nan(_gt(seed=2)))
    np.testing.assert_array_equal(mask, np.roll(_mask(), 2, axis=1))
    (root / "disp0GT" / "0001.pfm").unlink()
    with pytest.raises(ValueError, match="frame 1 is missing.*0002.pfm"):
        load_ground_truth(root)


def test_a_static_sequence_has_the_frames_of_its_images(tmp_path):
    root = tmp_path / "seq"
    write_pfm(root / "disp0GT.pfm", _gt())
    for f in range(4):
        write_png(root / "im0" / f"{f:04d}.png", np.zeros((H, W), np.uint8))
    gt = load_ground_truth(root)
    assert gt.n_frames == 4 and not gt.dynamic
    np.testing.assert_array_equal(gt.for_frame(3)[0], gt.disparity)


def test_middlebury_2014_folder(tmp_path):
    """disp0.pfm is the GT; the mask is optional; disp1.pfm is the right view's."""
    root = tmp_path / "Adirondack-perfect"
    write_pfm(root / "disp0.pfm", _gt())
    write_pfm(root / "disp1.pfm", _gt(seed=1))
    write_calib_txt(root / "calib.txt", calib())
    write_png(root / "im0.png", np.zeros((H, W), np.uint8))
    gt = load_ground_truth(root)
    assert gt.layout == "middlebury2014" and gt.mask is None and gt.disparity_right is None
    np.testing.assert_array_equal(gt.disparity, _nan(_gt()))
    np.testing.assert_array_equal(load_ground_truth(root, right=True).disparity_right,
                                  _nan(_gt(seed=1)))
    write_png(root / "mask0nocc.png", _mask())
    np.testing.assert_array_equal(load_ground_truth(root).mask, _mask())
    # a MiddEval3 GT beside it is the one read
    write_pfm(root / "disp0GT.pfm", _gt(seed=5))
    gt = load_ground_truth(root)
    assert gt.layout == "middeval3"
    np.testing.assert_array_equal(gt.disparity, _nan(_gt(seed=5)))


@pytest.mark.parametrize("occ, noc", [("disp_occ_0", "disp_noc_0"), ("disp_occ", "disp_noc")])
def test_kitti_gt_file_with_its_non_occluded_sibling(tmp_path, occ, noc):
    """KITTI 2015 (disp_occ_0 / disp_noc_0) and 2012 (disp_occ / disp_noc) folders."""
    rng = np.random.default_rng(3)
    occ_raw = rng.integers(1, 20000, (H, W)).astype(np.uint16)
    occ_raw[0] = 0  # no GT
    noc_raw = occ_raw.copy()
    noc_raw[:, :2] = 0  # occluded
    Image.fromarray(occ_raw).save(tmp_path / "x.png")  # Pillow makes the folders' files
    (tmp_path / occ).mkdir()
    (tmp_path / noc).mkdir()
    Image.fromarray(occ_raw).save(tmp_path / occ / "000000_10.png")
    Image.fromarray(noc_raw).save(tmp_path / noc / "000000_10.png")
    gt = load_ground_truth(tmp_path / occ / "000000_10.png")
    assert gt.layout == "kitti" and gt.calib is None and gt.n_frames == 1
    np.testing.assert_array_equal(gt.disparity, np.where(occ_raw == 0, np.nan,
                                                         occ_raw / 256.0).astype(np.float32))
    expected = np.zeros((H, W), np.uint8)
    for y in range(H):
        for x in range(W):
            if occ_raw[y, x]:
                expected[y, x] = 255 if noc_raw[y, x] else 128
    np.testing.assert_array_equal(gt.mask, expected)
    assert gt.mask_source == f"{noc}/000000_10.png"
    # the non-occluded file alone, or a file outside KITTI's folders: no mask
    assert load_ground_truth(tmp_path / noc / "000000_10.png").mask is None
    assert load_ground_truth(tmp_path / "x.png").mask is None


def test_folders_without_ground_truth(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError) as exc:
        load_ground_truth(tmp_path / "empty")
    text = str(exc.value)
    assert len(text.splitlines()) == 1
    assert all(name in text for name in ("capture.json", "disp0GT.pfm", "disp0.pfm", "KITTI"))
    # a folder of ours without capture.json was not written completely: that is said first
    write_pfm(tmp_path / "half" / "depth0GT.pfm", _gt())
    with pytest.raises(ValueError, match="not written completely"):
        load_ground_truth(tmp_path / "half")
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(ValueError, match="not a KITTI disparity PNG"):
        load_ground_truth(tmp_path / "notes.txt")
    with pytest.raises(FileNotFoundError):
        load_ground_truth(tmp_path / "nowhere")
