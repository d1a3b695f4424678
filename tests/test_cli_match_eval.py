"""`activestereo match` and `activestereo eval` end to end, in process, on tiny datasets."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import stereo
from experiments.cli import main
from sim.io import read_pfm, write_calib_txt, write_pfm, write_png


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
    assert main(["eval", str(root), str(est), "--print-json"]) == 0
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


def test_eval_prints_one_summary_line_per_mask_with_the_json_numbers(known, tmp_path, capsys):
    root, est = known
    assert main(["eval", str(root), str(est), "--json", str(tmp_path / "r.json")]) == 0
    lines = capsys.readouterr().out.splitlines()
    full = json.loads((tmp_path / "r.json").read_text())
    by_mask = {line.split(":", 1)[0]: line for line in lines if ":" in line}
    assert {"nonocc", "all"} <= set(by_mask)
    assert len(lines) < 6  # two summaries, the legend, "wrote": no JSON dump
    for mask in ("nonocc", "all"):
        r, line = full[mask], by_mask[mask]
        assert f"{r['n_evaluated']} px evaluated" in line
        assert f"coverage {100 * r['coverage']:.1f} %" in line
        for t, key in ((0.5, "bad_0_5"), (1, "bad_1_0"), (2, "bad_2_0"), (4, "bad_4_0")):
            assert f"bad-{t:g} {100 * r[key]:.1f} %" in line
        assert f"rms {r['rms']:.3f} px" in line and f"avgerr {r['avgerr']:.3f} px" in line
        assert f"depth rms {r['depth_rms_m']:.4f} m" in line
    # the hand numbers: 62 of 63 estimated, one error of 1.5 px
    assert "coverage 98.4 %" in by_mask["nonocc"] and "bad-1 1.6 %" in by_mask["nonocc"]
    assert any("wrote" in line and "r.json" in line for line in lines)


def test_eval_json_file_mask_and_error_map(known, tmp_path, capsys):
    root, est = known
    rc = main(["eval", str(root), str(est), "--region", "nonocc", "--json",
               str(tmp_path / "r.json"), "--error-map", str(tmp_path / "err.png"),
               "--thresholds", "1.5,0.25"])
    assert rc == 0
    out = json.loads((tmp_path / "r.json").read_text())
    assert "all" not in out and out["nonocc"]["region"] == "nonocc"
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
    assert main(["eval", str(root), str(tmp_path / "ok.pfm"), "--error-limit", "0"]) == 2
    assert "--error-limit" in capsys.readouterr().err


# --------------------------------------------------------------------------------- match

def textured_pair(h, w, d, seed=0, frames=1):
    """Random texture; right[y, x] = left[y, x + d], so GT disparity is d everywhere."""
    rng = np.random.default_rng(seed)
    big = rng.integers(0, 256, (frames, h, w + d), dtype=np.uint8)
    return big[:, :, :w], big[:, :, d:]


@pytest.fixture
def fake_engines(monkeypatch):
    """Two stand-in engines in stereo.ENGINES that record their calls (the real ones are
    tested by the stereo helper)."""
    from stereo.engines import Engine

    calls = []

    def options(left, right, max_disp, *, window=None, cost=None, lr_check=True, min_disp=0,
                P1=None):
        """The options the fakes take."""

    def fake_run(left, right, *, max_disp, **opts):
        calls.append({"left": left, "right": right, "max_disp": max_disp, "options": opts})
        h, w = left.shape[-2:]
        out = np.full((h, w), 2.0, np.float32)
        out[0, 0] = np.nan
        return out

    for name, spacetime in (("fake-bm", False), ("spacetime-fake", True)):
        monkeypatch.setitem(stereo.ENGINES, name, Engine(name, fake_run, options,
                                                         f"{name} stand-in", spacetime))
    return calls


def test_match_plumbing(tmp_path, fake_engines, capsys):
    left, right = textured_pair(12, 20, 2, frames=4)
    gt = np.full((12, 20), 2.0, np.float32)
    root = write_dataset(tmp_path / "ds", gt, np.full((12, 20), 255, np.uint8), left, right,
                         ndisp=8)
    out = tmp_path / "o" / "d.pfm"
    assert main(["match", str(root), "--engine", "fake-bm", "--pfm", str(out), "--png",
                 str(out.with_suffix(".png")), "--window", "5x5", "--cost", "sad",
                 "--no-lr-check", "--opt", "P1=8"]) == 0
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
    assert len(fake_engines) == 2  # a warm-up call (on the top rows), then the timed one
    assert fake_engines[0]["left"].shape == (12, 20)  # a 12-row image is its own crop

    # space-time engine: --wt frames, starting at --start
    assert main(["match", str(root), "--engine", "spacetime-fake", "--pfm", str(out),
                 "--window", "5x3", "--wt", "3", "--start", "1", "--max-disp", "6",
                 "--ply", str(tmp_path / "c.ply")]) == 0
    call = fake_engines[-1]
    assert call["left"].shape == (3, 12, 20) and call["max_disp"] == 6
    np.testing.assert_allclose(call["left"], left[1:4] / 255.0, atol=1e-7)
    # a hand-made folder (no capture.json) is foreign: the default cost is zncc, said on stderr
    assert call["options"] == {"window": (5, 3, 3), "cost": "zncc"}
    assert "cost zncc, the default on a dataset activestereo did not render" in \
        capsys.readouterr().err
    assert (tmp_path / "c.ply").is_file()
    # no window: --wt frames, else every frame
    assert main(["match", str(root), "--engine", "spacetime-fake", "--pfm", str(out),
                 "--wt", "2"]) == 0
    assert fake_engines[-1]["left"].shape == (2, 12, 20)
    assert main(["match", str(root), "--engine", "spacetime-fake", "--pfm", str(out)]) == 0
    assert fake_engines[-1]["left"].shape == (4, 12, 20)


def test_match_errors(tmp_path, fake_engines, capsys):
    left, right = textured_pair(12, 20, 2, frames=2)
    root = write_dataset(tmp_path / "ds", np.full((12, 20), 2.0, np.float32),
                         np.full((12, 20), 255, np.uint8), left, right)
    out = str(tmp_path / "d.pfm")
    assert main(["match", str(root), "--engine", "nope", "--pfm", out]) == 2
    assert "fake-bm" in capsys.readouterr().err  # lists the choices
    assert main(["match", str(root), "--engine", "fake-bm", "--cost", "nope", "--pfm", out]) == 2
    err = capsys.readouterr().err
    assert "--cost" in err and "census" in err and len(err.splitlines()) == 1
    assert main(["match", str(root), "--engine", "fake-bm", "--clip-depth", "2",
                 "--pfm", out]) == 2
    assert "--ply" in capsys.readouterr().err
    assert main(["match", str(root), "--engine", "fake-bm", "--min-disp", "4",
                 "--max-disp", "4", "--pfm", out]) == 2
    assert "--max-disp 6" in capsys.readouterr().err
    calls = len(fake_engines)
    assert main(["match", str(root), "--engine", "fake-bm", "--pfm", str(tmp_path)]) == 2
    err = capsys.readouterr().err  # a folder where the PFM goes: said before any matching
    assert f"--pfm {tmp_path} is a folder" in err and len(fake_engines) == calls
    assert main(["match", str(root), "--engine", "fake-bm", "--window", "5x3", "--wt", "3",
                 "--pfm", out]) == 2
    assert "spatial" in capsys.readouterr().err
    assert main(["match", str(root), "--engine", "spacetime-fake", "--window", "5x3", "--wt",
                 "3", "--pfm", out]) == 2  # 3 frames asked, 2 in the dataset
    assert "frames" in capsys.readouterr().err
    assert main(["match", str(tmp_path / "nowhere"), "--engine", "fake-bm", "--pfm", out]) == 2
    assert main(["match", str(root), "--engine", "fake-bm", "--window", "5", "--pfm", out]) == 2
    assert "5x3" in capsys.readouterr().err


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
    assert main(["match", str(root), "--engine", "opencv-bm", "--pfm", str(out)]) == 0
    est = read_pfm(out)
    assert est.shape == (h, w)
    assert main(["eval", str(root), str(out), "--json", str(tmp_path / "r.json")]) == 0
    assert "nonocc: " in capsys.readouterr().out
    r = json.loads((tmp_path / "r.json").read_text())["nonocc"]
    # brute force: share of finite estimates within 1 px of the true shift
    finite = np.isfinite(est) & (mask == 255)
    assert r["n_estimated"] == int(finite.sum()) > 0.3 * h * w
    assert r["bad_1_0"] == pytest.approx(np.mean(np.abs(est[finite] - d) > 1))
    assert r["bad_1_0"] < 0.05


def test_match_names_its_units_and_records_them(tmp_path, fake_engines, capsys):
    left, right = textured_pair(12, 20, 2, frames=3)
    root = write_dataset(tmp_path / "ds", np.full((12, 20), 2.0, np.float32),
                         np.full((12, 20), 255, np.uint8), left, right, ndisp=8)
    report = tmp_path / "run.json"
    assert main(["match", str(root), "--engine", "spacetime-fake", "--window", "5x3", "--wt",
                 "3", "--min-disp", "2", "--pfm", str(tmp_path / "d.pfm"), "--json",
                 str(report)]) == 0
    stdout = capsys.readouterr().out
    assert "6 disparities (2..7), 3 frame(s)" in stdout
    assert " ms per run after a warm-up call" in stdout
    assert "hypotheses/s (W*H*disparities*frames / time)" in stdout
    assert "warm-up call on the top 12 rows" in stdout and "numba compile" in stdout
    assert "GD" not in stdout
    run = json.loads(report.read_text())
    assert run["hypotheses"] == 20 * 12 * 6 * 3
    assert run["hypotheses_definition"] == "W*H*disparities*frames"
    assert run["time_s"] > 0 and run["first_call_s"] > 0
    assert run["hypotheses_per_s"] == pytest.approx(run["hypotheses"] / run["time_s"])


def test_match_help_lists_the_registered_engines_and_costs(capsys):
    with pytest.raises(SystemExit):
        main(["match", "--help"])
    text = capsys.readouterr().out
    for name, engine in stereo.ENGINES.items():
        assert name in text and engine.description[:30] in text
    for name in stereo.COSTS:
        assert f"  {name}  " in text or f"  {name} " in text


@pytest.fixture
def ramp_engine(monkeypatch):
    """Engine "ramp": disparity 1, 2, ..., 8 px across the columns (NaN in column 0)."""
    from stereo.engines import Engine

    def ramp(left, right, *, max_disp):
        h, w = left.shape[-2:]
        d = np.tile(1.0 + (np.arange(w) % 8), (h, 1)).astype(np.float32)
        d[:, 0] = np.nan
        return d

    monkeypatch.setitem(stereo.ENGINES, "ramp", Engine("ramp", ramp, ramp, "a ramp"))


def test_match_ply_clips_depth_and_colours_by_the_left_image(tmp_path, ramp_engine, capsys):
    import trimesh

    h, w = 6, 17
    left, right = textured_pair(h, w, 2, seed=5)
    # f B = 100 px * 0.1 m = 10 px m: depth = 10 / d; GT 2 px = 5 m
    root = write_dataset(tmp_path / "ds", np.full((h, w), 2.0, np.float32),
                         np.full((h, w), 255, np.uint8), left, right, ndisp=16)
    d = np.tile(1.0 + (np.arange(w) % 8), (h, 1))
    d[:, 0] = np.nan
    with np.errstate(invalid="ignore"):
        depth = 10.0 / d
    for clip, expect_dropped in (("3", np.sum(depth > 3.0)), (None, np.sum(depth > 5.5))):
        ply = tmp_path / f"cloud_{clip}.ply"
        argv = ["match", str(root), "--engine", "ramp", "--pfm", str(tmp_path / "d.pfm"),
                "--ply", str(ply)] + (["--clip-depth", clip] if clip else [])
        assert main(argv) == 0
        stdout = capsys.readouterr().out
        limit = 3.0 if clip else 5.5  # default: 1.1 x the farthest GT depth (5 m)
        keep = np.isfinite(depth) & (depth <= limit)
        assert expect_dropped > 0 and f"{expect_dropped} beyond {limit:.2f} m dropped" in stdout
        if clip is None:
            assert "disp0GT.pfm" in stdout
        cloud = trimesh.load(ply)
        assert len(cloud.vertices) == keep.sum()
        assert cloud.vertices[:, 2].max() <= limit + 1e-9
        ys, xs = np.nonzero(keep)  # row-major, as written
        np.testing.assert_allclose(cloud.vertices[:, 2], depth[ys, xs])
        grey = left[0][ys, xs]
        np.testing.assert_array_equal(cloud.colors[:, :3], np.stack([grey] * 3, axis=1))
    assert main(["match", str(root), "--engine", "ramp", "--pfm", str(tmp_path / "d.pfm"),
                 "--ply", str(tmp_path / "all.ply"), "--clip-depth", "inf"]) == 0
    assert "no depth clip" in capsys.readouterr().out
    assert len(trimesh.load(tmp_path / "all.ply").vertices) == np.isfinite(depth).sum()
    assert main(["match", str(root), "--engine", "ramp", "--pfm", str(tmp_path / "d.pfm"),
                 "--ply", str(tmp_path / "x.ply"), "--clip-depth", "-1"]) == 2
    assert "--clip-depth" in capsys.readouterr().err


def test_version_prints_the_package_version_without_importing_mitsuba():
    from importlib.metadata import version

    code = ("import sys\nfrom experiments.cli import main\ntry:\n    main(['--version'])\n"
            "except SystemExit as exc:\n    assert exc.code in (0, None)\n"
            "print('mitsuba imported' if 'mitsuba' in sys.modules else 'no mitsuba')\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, check=True)
    first, last = done.stdout.splitlines()[0], done.stdout.splitlines()[-1]
    assert first.startswith(f"activestereo {version('activestereo')} (mitsuba ")
    assert last == "no mitsuba"


def test_match_warns_on_a_dataset_of_an_unrectified_rig(tmp_path, capsys):
    """A dataset rendered through a verged, distorted rig gets a warning from `match` (its rows
    do not correspond); one of the default, rectified rig does not."""
    from sim.geometry import Rig

    Rig.verged_default(0.2).write_opencv_yaml(tmp_path / "verged.yaml")
    for name, rig_args in (("verged", ["--rig", str(tmp_path / "verged.yaml")]),
                           ("plain", ["--scale", "0.2"])):
        ds = tmp_path / name
        assert main(["render", "wall", "--pattern", "snb", "--out", str(ds), "--quiet",
                     *rig_args]) == 0
        capsys.readouterr()
        assert main(["match", str(ds), "--engine", "bm", "--pfm", str(tmp_path / "d.pfm")]) == 0
        err = capsys.readouterr().err
        assert ("unrectified rig" in err) == (name == "verged"), err
