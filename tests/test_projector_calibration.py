"""The projector calibrated from Gray-coded board views (experiments.calibration.projector,
`activestereo pipeline --projector`), against the rig's truth: the corners it puts in
projector pixels against the true projector's projection of the board corners, and the
calibration against the true focal length and pose."""

from __future__ import annotations

import json

import numpy as np
import pytest

from experiments.calibration.detection import detect_corners
from experiments.calibration.pipeline import run_pipeline
from experiments.calibration.projector import corners_in_projector
from experiments.calibration.targets import CheckerBoard
from experiments.cli import main
from sim.geometry import Rig

SCALE, POSES = 0.5, 8


@pytest.fixture(scope="module")
def calibrated():
    rig = Rig.verged_default(SCALE)
    return rig, run_pipeline("slanted", rig, n_poses=POSES, seed=0, optics=None,
                             projector=True)


def test_board_corners_land_where_the_true_projector_sees_them():
    from experiments.calibration.projector import render_board_codes
    from experiments.calibration.targets import board_poses

    rig, board = Rig.verged_default(SCALE), CheckerBoard()
    poses = board_poses(rig, board, 2, seed=3)
    errors = []
    for pose, view in zip(poses, render_board_codes(rig, board, poses, seed=3, optics=None),
                          strict=True):
        corners = detect_corners(view["image"], board)
        assert corners is not None
        found = corners_in_projector(corners, view["column"], view["row"])
        truth = rig.projector.project(pose.apply(board.object_points()))
        ok = np.isfinite(found).all(1)
        assert ok.mean() > 0.8
        errors.append(np.abs(found[ok] - truth[ok]))
    errors = np.concatenate(errors)
    assert np.median(errors) < 0.15 and errors.max() < 1.0  # projector px


def test_projector_calibration_recovers_the_projector(calibrated):
    rig, result = calibrated
    e = result.projector["errors"]
    assert e["views"] >= 6
    assert abs(e["focal_rel"]) < 0.01  # 1 %; measured 0.34 %
    assert e["rotation_deg"] < 0.5
    # measured 6.3 mm and 7.1 degrees, along the projector's axis (T_z): at half size from 8
    # poses, T_z trades against the focal length (0.8 mm at full size from 20 poses)
    assert e["translation_mm"] < 10 and e["direction_deg"] < 10
    depth = result.projector["depth"]
    # the true rig's triangulation error is the decoding's alone; the calibrated one adds
    # the calibration's
    assert depth["exact"]["coverage"] > 0.8 and depth["exact"]["median_rel"] < 0.05
    assert depth["calibrated"]["median_rel"] < 0.08
    report = result.report()
    assert report["projector"]["calibration"]["size"] == [rig.projector.width,
                                                          rig.projector.height]


def test_pipeline_command_writes_the_projector_section(calibrated, tmp_path, capsys):
    out = tmp_path / "pipe"
    assert main(["pipeline", "--scale", str(SCALE), "--poses", str(POSES), "--optics", "sharp",
                 "--projector", "--out", str(out), "--quiet"]) == 0
    assert "projector: focal" in capsys.readouterr().err
    assert "## The projector, calibrated from Gray-coded board views" in (
        out / "report.md").read_text()
    assert "projector" in json.loads((out / "report.json").read_text())


def test_projector_calibration_refuses_a_charuco_board(tmp_path, capsys):
    assert main(["pipeline", "--scale", "0.25", "--poses", "4", "--target", "charuco",
                 "--projector", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "projector calibration takes the checkerboard target" in err[0]
