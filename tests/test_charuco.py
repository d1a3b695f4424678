"""The ChArUco calibration target (experiments.calibration.calibrate.CharucoTarget, detect_charuco) and
the pipeline calibrated with it (`activestereo pipeline --target charuco`)."""

import dataclasses

import cv2
import numpy as np
import pytest

from experiments.calibration.calibrate import (
    CharucoTarget,
    calibrate_rig,
    calibration_errors,
    detect_charuco,
)
from experiments.calibration.pipeline import run_pipeline
from experiments.calibration.targets import (
    CALIBRATION_SENSOR,
    board_poses,
    render_board_views,
    true_corners,
)
from experiments.cli import main
from sim.geometry import Camera, Rig

# the small run: half size, 12 board poses (a ChArUco view gives 35 corners, each noisier than
# a checkerboard corner, so 4 more than the checkerboard's test). Over seeds 0..7 its
# calibration (joint mode) was at most 0.28 % off in focal length and 0.34 % in baseline,
# with a reprojection rms of at most 0.08 px and rotations within 0.13 deg (with 8 poses:
# 0.38 % focal); the checks below use the targets (0.5 %, 1 %), 1.8 and 2.9 times
# those worst cases.
SCALE, POSES = 0.5, 12


@pytest.fixture(scope="module")
def small():
    return run_pipeline("slanted", Rig.verged_default(SCALE), n_poses=POSES, seed=0,
                        target="charuco")


@pytest.fixture(scope="module")
def one_view():
    rig = Rig.verged_default(SCALE)
    board = CharucoTarget()
    pose = board_poses(rig, board, 2, seed=4)[1]
    return rig, board, pose


def test_the_texture_is_opencvs_board():
    board = CharucoTarget()
    n = board.texels_per_square
    tex = board.texture()
    x0, x1, y0, y1 = board.extent()
    assert tex.shape == (round((y1 - y0) / board.square * n), round((x1 - x0) / board.square * n))
    # OpenCV finds every corner of its own board in the texture, where the object points say
    found = detect_charuco(tex, board)
    assert found is not None
    ids, px = found
    assert len(ids) == board.cols * board.rows
    obj = board.object_points()[ids, :2]
    expected = (obj - [x0, y0]) / board.square * n - 0.5  # texel centres at integers
    assert np.abs(px - expected).max() < 0.05


def test_charuco_corners_are_found_where_the_distorted_rig_projects_them(one_view):
    rig, board, pose = one_view
    truth = true_corners(rig, board, pose)
    pinhole = Camera(rig.left.K, *rig.left.size, R=rig.left.R, t=rig.left.t).project(
        pose.apply(board.object_points()))
    # the lens moves these corners by more than a pixel, ten times the tolerance below
    assert np.linalg.norm(truth[0] - pinhole, axis=1).max() > 1
    clean = dataclasses.replace(CALIBRATION_SENSOR, noise=False)
    # sharp optics: the detector against the truth; the default lenses' 0.5-px PSF widens the
    # edges, so noise moves the corners more (measured 0.13 px mean with noise)
    for sensor, mean_px, worst_px in ((clean, 0.05, 0.15), (CALIBRATION_SENSOR, 0.1, 0.25)):
        (left, right), = render_board_views(rig, board, [pose], seed=1, sensor=sensor,
                                            optics=None)
        for image, true in zip((left, right), truth, strict=True):
            ids, found = detect_charuco(image, board)
            assert len(ids) >= 0.8 * board.cols * board.rows
            err = np.linalg.norm(found - true[ids], axis=1)  # matched by id
            assert err.mean() < mean_px and np.percentile(err, 90) < worst_px, (
                err.mean(), np.percentile(err, 90))


def test_a_partial_view_keeps_its_ids(one_view):
    rig, board, pose = one_view
    (left, _), = render_board_views(rig, board, [pose], seed=1)
    true = true_corners(rig, board, pose)[0]
    # hide the right part of the board: the corners left of the cut keep their ids
    cut = float(np.median(true[:, 0]))
    hidden = left.copy()
    hidden[:, int(cut):] = 128
    ids, found = detect_charuco(hidden, board)
    assert 4 <= len(ids) < board.cols * board.rows
    assert np.all(true[ids, 0] < cut)
    assert np.linalg.norm(found - true[ids], axis=1).max() < 0.5


def test_charuco_calibration_recovers_the_rig(small):
    e = small.errors
    assert small.settings["target"] == "charuco"
    assert len(small.calibration.views) >= POSES - 1
    for cam in ("left", "right"):
        assert abs(e[cam]["focal_error_percent"]) < 0.5, e[cam]["focal_error_percent"]
        assert e[cam]["rms_px"] < 0.15
        assert e[cam]["principal_point_error_px"] < 1.5
    assert abs(e["baseline_error_percent"]) < 1.0, e["baseline_error_percent"]
    assert e["rotation_error_deg"] < 0.3
    # against an independent computation of the baseline error
    assert e["baseline_error_percent"] == pytest.approx(
        100 * (np.linalg.norm(small.calibration.T) / small.rig.baseline - 1))


def test_views_seen_in_part_calibrate_with_the_ids_both_cameras_found(small):
    board = CharucoTarget()
    views = [(a.copy(), b.copy()) for a, b in small.board_views]
    h, w = views[0][0].shape
    views[0][1][:, : w // 2] = 128  # the right camera sees the board's right part only
    views[1][0][:] = 128  # the left camera misses the board
    calib = calibrate_rig(views, board, mode="joint")
    assert 1 not in calib.views and 1 not in calib.too_few
    shared = {}
    for i, (a, b) in enumerate(views):
        if i != 1:
            shared[i] = len(np.intersect1d(detect_charuco(a, board)[0],
                                           detect_charuco(b, board)[0]))
    k = calib.views.index(0)
    assert calib.points[k] == shared[0] < len(detect_charuco(views[0][0], board)[0])
    e = calibration_errors(calib, small.rig)
    assert abs(e["left"]["focal_error_percent"]) < 0.5
    assert abs(e["baseline_error_percent"]) < 1.0
    # views sharing fewer than min_corners corners are dropped, and said so
    full = board.cols * board.rows
    strict = calibrate_rig(views, board, min_corners=full)
    assert list(strict.too_few) == [i for i, n in shared.items() if n < full]
    assert 0 in strict.too_few and len(strict.views) == len(views) - 1 - len(strict.too_few)
    # fewer than 3 usable views: a ValueError that says how many were dropped and why
    for v in views[3:]:
        v[0][:] = 128
    kept = sum(shared[i] >= full for i in (0, 2))
    says = (f"found in both images of only {kept} of {POSES} views \\(at least 3 needed; "
            f"{2 - kept} dropped with fewer than {full} corners in both\\)")
    with pytest.raises(ValueError, match=says):
        calibrate_rig(views, board, min_corners=full)


def test_the_target_is_checked():
    with pytest.raises(ValueError, match="unknown calibration target 'aruco'"):
        run_pipeline("slanted", Rig.verged_default(0.25), target="aruco")
    with pytest.raises(ValueError, match="DICT_4X4_50 has 50"):
        CharucoTarget(cols=11, rows=8, dictionary="DICT_4X4_50")
    with pytest.raises(ValueError, match="dictionary must be one of"):
        CharucoTarget(dictionary="DICT_9X9")


def test_pipeline_command_bad_target_is_one_line(tmp_path, capsys):
    assert main(["pipeline", "--out", str(tmp_path / "o"), "--target", "aruco"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--target" in err and "charuco" in err, err


def test_cv_board_corners_are_the_object_points():
    board = CharucoTarget(cols=4, rows=3, square=0.05)
    obj = board.object_points()
    # an independent layout: corner (i, j) at ((i + 1) s, (j + 1) s), row by row
    j, i = np.mgrid[0:3, 0:4]
    expected = np.stack([(i.ravel() + 1) * 0.05, (j.ravel() + 1) * 0.05, np.zeros(12)], 1)
    np.testing.assert_allclose(obj, expected, atol=1e-7)
    assert cv2.aruco.CharucoBoard is type(board.cv_board())
