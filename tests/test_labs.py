"""experiments.labs.sweeps and `activestereo lab sweep`: the window and temporal sweeps on
small synthetic datasets whose right view is the left shifted by a known disparity."""

from __future__ import annotations

import csv
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from experiments.cli import main
from experiments.labs.sweeps import sweep_title, temporal_sweep, window_sweep
from sim.io import read_png, write_calib_txt, write_pfm, write_png


def _dataset(root, shift=4, h=40, w=64, frames=3, seed=0):
    """A textured pair whose right view is the left shifted by ``shift`` px, with GT."""
    rng = np.random.default_rng(seed)
    root.mkdir()
    for f in range(frames):
        big = rng.integers(0, 256, size=(h, w + shift), dtype=np.uint8)
        write_png(root / "im0" / f"{f:04d}.png", big[:, :w])
        write_png(root / "im1" / f"{f:04d}.png", big[:, shift:])
    k = np.array([[100.0, 0, (w - 1) / 2], [0, 100.0, (h - 1) / 2], [0, 0, 1]])
    write_calib_txt(root / "calib.txt", {"cam0": k, "cam1": k, "doffs": 0, "baseline": 100,
                                         "width": w, "height": h, "ndisp": 16})
    write_pfm(root / "disp0GT.pfm", np.full((h, w), float(shift), np.float32))
    mask = np.full((h, w), 255, np.uint8)
    mask[:, :shift + 2] = 128
    write_png(root / "mask0nocc.png", mask)
    return root


def test_window_sweep_finds_the_shift(tmp_path):
    ds = _dataset(tmp_path / "ds")
    sweep = window_sweep(ds, windows=(3, 5, 9), costs=("sad", "census"))
    by = {(r["cost"], r["window"]): r for r in sweep.rows}
    assert ("census", 9) not in by  # 81 bits do not fit a census code: skipped
    assert by[("sad", 5)]["bad_1_0"] == 0.0
    assert by[("sad", 5)]["coverage"] > 0.8
    # bigger windows lose the image border: coverage cannot grow with the window
    assert by[("sad", 9)]["coverage"] <= by[("sad", 5)]["coverage"] <= by[("sad", 3)]["coverage"]
    # one map per setting: the shift wherever it is estimated in the evaluated part
    d = sweep.maps[("sad", 5)][:, 6:]
    assert sweep.maps[("sad", 5)].shape == (40, 64)
    assert np.allclose(d[np.isfinite(d)], 4.0, atol=0.5)
    assert all(r["dataset"] == "ds" for r in sweep.rows)


def test_timings_leave_the_first_call_out(tmp_path, monkeypatch):
    """A matcher whose first call takes 1000 s (as numba's compile does) must not show in any
    row's time: each setting is timed after a warm-up call on the top rows. The clock is the
    test's: every call of the engine advances it, the first by 1000 s."""
    import experiments.harness.point as point_module
    import stereo

    ds = _dataset(tmp_path / "ds")
    clock, calls = [0.0], []
    real = stereo.ENGINES["bm"].run

    def counted(left, right, *, max_disp, **options):
        calls.append(left.shape)
        clock[0] += 1000.0 if len(calls) == 1 else 0.002
        return real(left, right, max_disp=max_disp, **options)

    monkeypatch.setattr(point_module, "time", SimpleNamespace(perf_counter=lambda: clock[0]))
    monkeypatch.setitem(stereo.ENGINES, "bm", replace(stereo.ENGINES["bm"], run=counted))
    sweep = window_sweep(ds, windows=(3, 5), costs=("sad",))
    assert len(calls) == 4  # a warm-up and a timed call per setting
    assert calls[0][1] == min(40, 48) and calls[1][1] == 40  # the warm-up's top rows
    assert [round(r["ms"], 6) for r in sweep.rows] == [2.0, 2.0]


def test_temporal_sweep_refuses_a_window_beyond_the_frames(tmp_path):
    ds = _dataset(tmp_path / "ds")
    sweep = temporal_sweep(ds, wt=(1, 2, 3))
    assert [r["wt"] for r in sweep.rows] == [1, 2, 3]
    assert all(r["bad_1_0"] == 0.0 for r in sweep.rows)
    with pytest.raises(ValueError, match="up to 5 frames needs 5 frames, but the dataset has 3"):
        temporal_sweep(ds, wt=range(1, 6))


def test_cli_temporal_max_wt_beyond_frames_is_one_line(tmp_path, capsys):
    ds = _dataset(tmp_path / "ds")
    out = tmp_path / "out"
    status = main(["lab", "sweep", "temporal", str(ds), "--out", str(out), "--wt", "1-7"])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert len(err.splitlines()) == 1
    assert "--wt 1-7 needs 7 frames" in err and "has 3" in err and "--wt 1-3" in err
    assert not (out / "temporal_sweep.csv").exists()


def test_cli_window_sweep_overlays_two_datasets(tmp_path, capsys):
    a = _dataset(tmp_path / "shift4", shift=4)
    b = _dataset(tmp_path / "shift6", shift=6, seed=1)
    out = tmp_path / "out"
    assert main(["lab", "sweep", "window", str(a), str(b), "--out", str(out), "--window", "3,5",
                 "--cost", "sad,zncc"]) == 0
    with open(out / "window_sweep.csv") as fh:
        table = list(csv.DictReader(fh))
    assert {(r["dataset"], r["cost"], int(r["window"])) for r in table} == {
        (d, c, w) for d in ("shift4", "shift6") for c in ("sad", "zncc") for w in (3, 5)}
    assert all(float(r["bad_1_0"]) == 0.0 for r in table if r["window"] == "5")
    for name in ("window_sweep.png", "window_sweep_maps.png"):
        image = read_png(out / name)
        assert image.ndim == 3 and min(image.shape[:2]) > 100
    assert "warm-up" in capsys.readouterr().out


def test_sweep_title_names_datasets_and_fixed_settings(tmp_path):
    a = window_sweep(_dataset(tmp_path / "snb-data"), windows=(3,), costs=("sad",))
    b = window_sweep(_dataset(tmp_path / "gray-data"), windows=(3,), costs=("sad",))
    title = sweep_title([a, b])
    assert "snb-data" in title and "gray-data" in title
    assert "L/R check 1 px" in title and "16 disparities" in title and "frame 0" in title
    t = temporal_sweep(_dataset(tmp_path / "st"), wt=(1, 2), window=(5, 3))
    assert "5x3xw_t" in sweep_title([t]) and "st" in sweep_title([t])


def test_cli_sweep_bad_options(tmp_path, capsys):
    ds = _dataset(tmp_path / "ds")
    assert main(["lab", "sweep", "window", str(ds), "--out", str(tmp_path / "o"),
                 "--window", "4"]) == 2
    assert "odd integers" in capsys.readouterr().err
    assert main(["lab", "sweep", "window", str(ds), "--out", str(tmp_path / "o"),
                 "--cost", "ncc"]) == 2
    assert "unknown --cost 'ncc'" in capsys.readouterr().err
    assert main(["lab", "sweep", "temporal", str(tmp_path / "missing"), "--out",
                 str(tmp_path / "o")]) == 2
    assert "no such dataset folder" in capsys.readouterr().err
