"""experiments.labs: the window and temporal sweeps on a small synthetic dataset."""

from __future__ import annotations

import csv

import numpy as np

from experiments.labs import main, temporal_sweep, window_sweep
from sim.formats import write_calib_txt, write_pfm, write_png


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
    rows = window_sweep(ds, windows=(3, 5, 9), costs=("sad", "census"))
    by = {(r["cost"], r["window"]): r for r in rows}
    assert ("census", 9) not in by  # 81 bits do not fit a census code: skipped
    assert by[("sad", 5)]["bad_1_0"] == 0.0
    assert by[("sad", 5)]["coverage"] > 0.8
    # bigger windows lose the image border: coverage cannot grow with the window
    assert by[("sad", 9)]["coverage"] <= by[("sad", 5)]["coverage"] <= by[("sad", 3)]["coverage"]


def test_temporal_sweep_and_cli_files(tmp_path, capsys):
    ds = _dataset(tmp_path / "ds")
    rows = temporal_sweep(ds, max_wt=5)
    assert [r["wt"] for r in rows] == [1, 2, 3]  # only 3 frames in the dataset
    assert all(r["bad_1_0"] == 0.0 for r in rows)
    assert main(["window", str(ds), "--out", str(tmp_path / "out"), "--windows", "3,5",
                 "--costs", "sad"]) == 0
    with open(tmp_path / "out" / "window_sweep.csv") as fh:
        table = list(csv.DictReader(fh))
    assert [int(r["window"]) for r in table] == [3, 5]
    assert (tmp_path / "out" / "window_sweep.png").stat().st_size > 0
