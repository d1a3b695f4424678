"""`activestereo match` and `activestereo eval` end to end, in process, on tiny datasets."""

from __future__ import annotations

import json
import math
import sys
import types

import numpy as np
import pytest

import stereo
from experiments.cli import main
from sim.formats import read_pfm, write_calib_txt, write_pfm, write_png


def write_dataset(root, gt, mask, left, right, *, f=100.0, ndisp=16):
    """Our layout: im0/NNNN.png frames (and im0.png), disp0GT.pfm, mask0nocc.png, calib.txt."""
    left, right = np.asarray(left), np.asarray(right)  # (F, H, W) uint8
    h, w = gt.shape
    k = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]])
    write_calib_txt(root / "calib.txt", {"cam0": k, "cam1": k, "doffs": 0.0, "baseline": 100.0,
                                         "width": w, "height": h, "ndisp": ndisp})
    for i, (a, b) in enumerate(zip(left, right, strict=True)):
        write_png(root / "im0" / f"{i:04d}.png", a)
        write_png(root / "im1" / f"{i:04d}.png", b)
    write_png(root / "im0.png", left[0])
    write_png(root / "im1.png", right[0])
    write_pfm(root / "disp0GT.pfm", gt)
    write_png(root / "mask0nocc.png", mask)
    return root


# A hand-checkable case: 8 x 10, GT = 3 px; row 0 has no GT (mask 0), column 0 occluded (128).
H, W = 8, 10


@pytest.fixture
def known(tmp_path):
    gt = np.full((H, W), 3.0, np.float32)
    gt[0] = np.inf
    mask = np.full((H, W), 255, np.uint8)
    mask[:, 0] = 128
    mask[0] = 0
    img = np.zeros((1, H, W), np.uint8)
    root = write_dataset(tmp_path / "ds", gt, mask, img, img)
    est = gt.copy()
    est[0] = 7.0  # no GT there: ignored
    est[2, 3] = 4.5  # e = +1.5 (non-occluded)
    est[4, 5] = np.nan  # hole (non-occluded)
    est[5, 0] = 0.0  # e = -3.0 (occluded column)
    write_pfm(tmp_path / "est.pfm", est)
    return root, tmp_path / "est.pfm"


def test_eval_known_pfm_hand_numbers(known, capsys):
    root, est = known
    assert main(["eval", str(root), str(est)]) == 0
    out = json.loads(capsys.readouterr().out)
    non, all_ = out["nonocc"], out["all"]
    # nonocc: rows 1..7 x columns 1..9 = 63 pixels, one hole, one error of 1.5
    assert non["n_evaluated"] == 63 and non["n_estimated"] == 62
    assert non["coverage"] == pytest.approx(62 / 63)
    assert non["bad_1_0"] == pytest.approx(1 / 62) and non["bad_2_0"] == 0.0
    assert non["totbad_1_0"] == pytest.approx(2 / 63)
    assert non["rms"] == pytest.approx(math.sqrt(1.5 ** 2 / 62))
    # depth: f B = 100 px * 0.1 m = 10 px m
    dz = 10 / 4.5 - 10 / 3.0
    assert non["depth_rms_m"] == pytest.approx(math.sqrt(dz ** 2 / 62))
    assert non["depth_rel"] == pytest.approx(abs(dz) / (10 / 3.0) / 62)
    # all: 70 pixels with GT, one hole, errors 1.5 and -3.0
    assert all_["n_evaluated"] == 70 and all_["n_estimated"] == 69
    assert all_["bad_1_0"] == pytest.approx(2 / 69) and all_["bad_2_0"] == pytest.approx(1 / 69)
    assert all_["bad_4_0"] == 0.0
    assert all_["avgerr"] == pytest.approx(4.5 / 69)
    # sorted |e| = 67 zeros, 1.5, 3.0: a99 at index floor(69 * .99) = 68, a95 at 65
    assert all_["a99"] == 3.0 and all_["a95"] == 0.0
    # KITTI: 3.0 is not > 3 px
    assert all_["d1"] == 0.0 and all_["d1_total"] == pytest.approx(1 / 70)
    for r in (non, all_):
        assert r["resolution"] == {"width": W, "height": H}
        assert r["aggregation"] == "pooled over pixels"
        assert r["thresholds"] == [0.5, 1.0, 2.0, 4.0]
    assert out["frame"] == 0 and out["estimate"] == str(est)


def test_eval_json_file_mask_and_error_map(known, tmp_path, capsys):
    root, est = known
    rc = main(["eval", str(root), str(est), "--mask", "nonocc", "--json",
               str(tmp_path / "r.json"), "--error-map", str(tmp_path / "err.png"),
               "--thresholds", "1.5,0.25"])
    assert rc == 0
    out = json.loads((tmp_path / "r.json").read_text())
    assert "all" not in out and out["nonocc"]["mask"] == "nonocc"
    assert out["nonocc"]["bad_1_5"] == 0.0  # 1.5 is not > 1.5
    assert out["nonocc"]["bad_0_25"] == pytest.approx(1 / 62)
    assert (tmp_path / "err.png").stat().st_size > 0
    assert "r.json" in capsys.readouterr().out


def test_eval_errors(known, tmp_path, capsys):
    root, _ = known
    write_pfm(tmp_path / "small.pfm", np.zeros((H, W - 1), np.float32))
    assert main(["eval", str(root), str(tmp_path / "small.pfm")]) == 2
    err = capsys.readouterr().err
    assert "9x8" in err and "10x8" in err
    assert main(["eval", str(root), str(tmp_path / "absent.pfm")]) == 2
    assert "absent.pfm" in capsys.readouterr().err
    (root / "disp0GT.pfm").unlink()
    write_pfm(tmp_path / "ok.pfm", np.zeros((H, W), np.float32))
    assert main(["eval", str(root), str(tmp_path / "ok.pfm")]) == 2
    assert "disp0GT.pfm" in capsys.readouterr().err
    assert main(["eval", str(root), str(tmp_path / "ok.pfm"), "--thresholds", "x"]) == 2


# --------------------------------------------------------------------------------- match

def textured_pair(h, w, d, seed=0, frames=1):
    """Random texture; right[y, x] = left[y, x + d], so GT disparity is d everywhere."""
    rng = np.random.default_rng(seed)
    big = rng.integers(0, 256, (frames, h, w + d), dtype=np.uint8)
    return big[:, :, :w], big[:, :, d:]


@pytest.fixture
def fake_engines(monkeypatch):
    """A stand-in registry that records calls (the real one is tested by the stereo helper)."""
    calls = []

    def run_engine(name, left, right, *, max_disp, **options):
        calls.append({"name": name, "left": left, "right": right, "max_disp": max_disp,
                      "options": options})
        h, w = left.shape[-2:]
        out = np.full((h, w), 2.0, np.float32)
        out[0, 0] = np.nan
        return out

    fake = types.ModuleType("stereo.engines")
    fake.ENGINES = {"fake-bm": None, "spacetime-fake": None}
    fake.run_engine = run_engine
    monkeypatch.setitem(sys.modules, "stereo.engines", fake)
    monkeypatch.setattr(stereo, "engines", fake, raising=False)
    return calls


def test_match_plumbing(tmp_path, fake_engines, capsys):
    left, right = textured_pair(12, 20, 2, frames=4)
    gt = np.full((12, 20), 2.0, np.float32)
    root = write_dataset(tmp_path / "ds", gt, np.full((12, 20), 255, np.uint8), left, right,
                         ndisp=8)
    out = tmp_path / "o" / "d.pfm"
    assert main(["match", str(root), "--engine", "fake-bm", "--out", str(out), "--png",
                 "--window", "5x5", "--cost", "sad", "--no-lr-check", "--opt", "P1=8"]) == 0
    call = fake_engines[-1]
    assert call["left"].shape == (12, 20) and call["max_disp"] == 8  # ndisp from calib.txt
    np.testing.assert_allclose(call["left"], left[0] / 255.0, atol=1e-7)
    np.testing.assert_allclose(call["right"], right[0] / 255.0, atol=1e-7)
    assert call["options"] == {"window": (5, 5), "cost": "sad", "lr_check": False, "P1": 8}
    d = read_pfm(out)
    assert d[0, 0] == np.inf and (d.ravel()[1:] == 2.0).all()  # NaN written as INF
    assert out.with_suffix(".png").is_file()
    stdout = capsys.readouterr().out
    assert " ms " in stdout and "wrote" in stdout

    # space-time engine: the window's third number of frames, starting at --start
    assert main(["match", str(root), "--engine", "spacetime-fake", "--out", str(out),
                 "--window", "5x3x3", "--start", "1", "--max-disp", "6",
                 "--ply", str(tmp_path / "c.ply")]) == 0
    call = fake_engines[-1]
    assert call["left"].shape == (3, 12, 20) and call["max_disp"] == 6
    np.testing.assert_allclose(call["left"], left[1:4] / 255.0, atol=1e-7)
    assert call["options"] == {"window": (5, 3, 3)}
    assert (tmp_path / "c.ply").is_file()
    # no window: --frames, else every frame
    assert main(["match", str(root), "--engine", "spacetime-fake", "--out", str(out),
                 "--frames", "2"]) == 0
    assert fake_engines[-1]["left"].shape == (2, 12, 20)
    assert main(["match", str(root), "--engine", "spacetime-fake", "--out", str(out)]) == 0
    assert fake_engines[-1]["left"].shape == (4, 12, 20)


def test_match_errors(tmp_path, fake_engines, capsys):
    left, right = textured_pair(12, 20, 2, frames=2)
    root = write_dataset(tmp_path / "ds", np.full((12, 20), 2.0, np.float32),
                         np.full((12, 20), 255, np.uint8), left, right)
    out = str(tmp_path / "d.pfm")
    assert main(["match", str(root), "--engine", "nope", "--out", out]) == 2
    assert "fake-bm" in capsys.readouterr().err  # lists the choices
    assert main(["match", str(root), "--engine", "fake-bm", "--window", "5x3x3",
                 "--out", out]) == 2
    assert "spatial" in capsys.readouterr().err
    assert main(["match", str(root), "--engine", "spacetime-fake", "--window", "5x3x3",
                 "--out", out]) == 2  # 3 frames asked, 2 in the dataset
    assert "frames" in capsys.readouterr().err
    assert main(["match", str(root), "--engine", "spacetime-fake", "--window", "5x3x3",
                 "--frames", "2", "--out", out]) == 2
    assert main(["match", str(tmp_path / "nowhere"), "--engine", "fake-bm", "--out", out]) == 2
    with pytest.raises(SystemExit) as exc:
        main(["match", str(root), "--engine", "fake-bm", "--window", "5", "--out", out])
    assert exc.value.code == 2
    assert "5x5" in capsys.readouterr().err


def test_match_then_eval_with_opencv_bm(tmp_path, capsys):
    import stereo.engines as engines

    assert "opencv-bm" in engines.ENGINES
    h, w, d = 32, 64, 5
    left, right = textured_pair(h, w, d, seed=3)
    gt = np.full((h, w), float(d), np.float32)
    mask = np.full((h, w), 255, np.uint8)
    mask[:, :d] = 128  # their match lies outside the right image
    root = write_dataset(tmp_path / "ds", gt, mask, left, right, ndisp=16)
    out = tmp_path / "bm.pfm"
    assert main(["match", str(root), "--engine", "opencv-bm", "--out", str(out)]) == 0
    est = read_pfm(out)
    assert est.shape == (h, w)
    assert main(["eval", str(root), str(out), "--json", str(tmp_path / "r.json")]) == 0
    r = json.loads((tmp_path / "r.json").read_text())["nonocc"]
    # brute force: share of finite estimates within 1 px of the true shift
    finite = np.isfinite(est) & (mask == 255)
    assert r["n_estimated"] == int(finite.sum()) > 0.3 * h * w
    assert r["bad_1_0"] == pytest.approx(np.mean(np.abs(est[finite] - d) > 1))
    assert r["bad_1_0"] < 0.05
