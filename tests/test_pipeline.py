"""The calibration target and the pipeline on an unrectified rig (experiments.calibration.calibrate,
experiments.calibration.pipeline, `activestereo pipeline`)."""

import dataclasses
import json

import cv2
import numpy as np
import pytest

from experiments.calibration.calibrate import calibration_errors, detect_corners
from experiments.calibration.pipeline import (
    rectified_truth,
    rectify_pair,
    run_pipeline,
    score_depth,
    triangulate,
)
from experiments.calibration.report import write_pipeline
from experiments.calibration.targets import (
    CheckerBoard,
    board_poses,
    render_board_views,
    true_corners,
)
from experiments.cli import main
from sim.geometry import Camera, Rig
from sim.sensor import SensorModel

# the small run: half size, 8 board poses. Over seeds 0..7 its calibration errors were at most
# 0.21 % (focal) and 0.34 % (baseline), with corners found to about 0.07 px; the checks below
# use the targets (0.5 %, 1 %), more than twice those.
SCALE, POSES = 0.5, 8


@pytest.fixture(scope="module")
def small():
    # sharp optics: the targets are those of an ideal lens (the default lenses' blur doubles the
    # corner noise, and the calibration error then shows in the depth bands: docs/pipeline.md,
    # "Lenses and views")
    return run_pipeline("slanted", Rig.verged_default(SCALE), n_poses=POSES, seed=0, optics=None)


def _true_correspondences(rig, depths=(1.0, 1.7, 3.0)):
    """World points on a grid of left pixels at each depth, and their raw pixels in both
    cameras (the points both see)."""
    w, h = rig.left.size
    xs, ys = (a.ravel().astype(float) for a in np.meshgrid(np.linspace(10, w - 11, 12),
                                                           np.linspace(10, h - 11, 9)))
    world = np.concatenate([rig.left.backproject(xs, ys, np.full(xs.shape, z)) for z in depths])
    ql, qr = rig.left.project(world), rig.right.project(world)
    seen = (qr[:, 0] > 0) & (qr[:, 0] < w - 1) & (qr[:, 1] > 0) & (qr[:, 1] < h - 1)
    return world[seen], ql[seen], qr[seen]


def test_board_corners_are_found_where_the_distorted_rig_projects_them():
    rig = Rig.verged_default(1.0)
    board = CheckerBoard()
    pose = board_poses(rig, board, 3, seed=0)[2]  # a pose towards the image border
    truth = true_corners(rig, board, pose)
    pinhole = Camera(rig.left.K, *rig.left.size, R=rig.left.R, t=rig.left.t).project(
        pose.apply(board.object_points()))
    # the lens moves these corners by up to 15 px: the check below sees the distortion
    assert np.linalg.norm(truth[0] - pinhole, axis=1).max() > 5
    clean = dataclasses.replace(SensorModel(), ambient=220.0, noise=False)
    for sensor, mean_px, max_px in ((clean, 0.03, 0.06), (None, 0.1, 0.2)):
        kwargs = {} if sensor is None else {"sensor": sensor}
        (left, right), = render_board_views(rig, board, [pose], seed=1, **kwargs)
        for image, true in zip((left, right), truth, strict=True):
            found = detect_corners(image, board)
            assert found is not None
            err = np.linalg.norm(found - true, axis=1)  # same order: corner 0 first
            assert err.mean() < mean_px and err.max() < max_px, (err.mean(), err.max())


def test_corner_order_starts_at_the_dark_outer_square():
    rig = Rig.verged_default(0.5)
    board = CheckerBoard()
    pose = board_poses(rig, board, 1, seed=3)[0]
    (left, _), = render_board_views(rig, board, [pose], seed=0)
    true = true_corners(rig, board, pose)[0]
    found = detect_corners(left, board)
    assert np.linalg.norm(found - true, axis=1).max() < 0.5
    # the same image turned by 180 degrees: corner 0 is still the physical corner 0
    h, w = left.shape
    turned_image = left[::-1, ::-1].copy()
    turned = detect_corners(turned_image, board)
    back = np.c_[w - 1 - turned[:, 0], h - 1 - turned[:, 1]]
    assert np.linalg.norm(back - true, axis=1).max() < 0.5
    # the rule is the colour of the outer square: in the negative image the dark outer
    # square is the one beyond the last corner, so the order is reversed
    negative = detect_corners(255 - left, board)
    assert np.linalg.norm(negative - true[::-1], axis=1).max() < 0.5
    with pytest.raises(ValueError, match="cols \\+ rows must be odd"):
        CheckerBoard(cols=8, rows=6)


def test_calibration_recovers_the_rig(small):
    e = small.errors
    assert len(small.calibration.views) >= POSES - 1
    for cam in ("left", "right"):
        assert abs(e[cam]["focal_error_percent"]) < 0.5, e[cam]["focal_error_percent"]
        assert e[cam]["rms_px"] < 0.15
        # the principal points are known to about a pixel at this size
        assert e[cam]["principal_point_error_px"] < 1.5
    assert abs(e["baseline_error_percent"]) < 1.0, e["baseline_error_percent"]
    assert e["rotation_error_deg"] < 0.3
    assert all(t["met"] for t in small.targets.values()), small.targets
    # calibration_errors against an independent computation of the baseline error
    b = np.linalg.norm(small.calibration.T)
    assert e["baseline_error_percent"] == pytest.approx(100 * (b / 0.1 - 1))


def test_rectification_puts_true_correspondences_on_one_row(small):
    rig = small.rig
    world, ql, qr = _true_correspondences(rig)
    # the true geometry rectified exactly: rows agree, and Q gives back the points
    exact = rectify_pair(rig)
    pl, pr = exact.rectify_points(ql, "left"), exact.rectify_points(qr, "right")
    np.testing.assert_allclose(pl[:, 1], pr[:, 1], atol=1e-6)
    xyz = cv2.perspectiveTransform(np.c_[pl, pl[:, 0] - pr[:, 0]].reshape(-1, 1, 3),
                                   exact.Q).reshape(-1, 3)
    np.testing.assert_allclose(xyz @ exact.R1, rig.left.world_to_camera(world), atol=1e-9)
    # the estimate: rows agree to a small fraction of a pixel
    est = small.rectification
    pl, pr = est.rectify_points(ql, "left"), est.rectify_points(qr, "right")
    rows = pl[:, 1] - pr[:, 1]
    assert np.sqrt(np.mean(rows ** 2)) < 0.1 and np.abs(rows).max() < 0.3
    # the rectified images: the raw pixel each rectified pixel samples undistorts back to it
    mx, my = est.maps[0], est.maps[1]
    sample = np.array([[20, 30], [150, 100], [300, 200]])
    raw = np.c_[mx[sample[:, 1], sample[:, 0]], my[sample[:, 1], sample[:, 0]]]
    np.testing.assert_allclose(est.rectify_points(raw, "left"), sample, atol=2e-3)


def test_rectified_truth_of_the_exact_rectification_is_analytic(small):
    rig = small.rig
    exact = rectify_pair(rig)
    truth = rectified_truth(rig, exact, small.ground_truth)
    ok = truth["valid"]
    assert ok.mean() > 0.5
    np.testing.assert_allclose(truth["vertical"][ok], 0, atol=1e-6)
    np.testing.assert_allclose(truth["disparity"][ok], truth["ideal_disparity"][ok], rtol=1e-7)


def test_depth_error_is_what_the_disparity_error_predicts(small):
    d = small.depth
    o = d["overall"]
    assert o["coverage"] > 0.8 and o["outlier_share"] < 0.01
    assert 0.02 < o["disparity_rms_px"] < 0.5
    assert len(d["bands"]) >= 4
    for band in d["bands"]:
        assert 0.9 < band["ratio"] < 1.2, band
    # a calibration 3 % off in baseline: the same disparities give depths the disparity
    # errors no longer explain
    rect = small.rectification
    q = rect.Q.copy()
    q[3, 2] /= 1.03  # -1 / Tx: Z = f B / d with B 3 % longer
    wrong = dataclasses.replace(rect, Q=q)
    bad = score_depth(small.disparity, triangulate(small.disparity, wrong), small.truth, rect)
    assert max(b["ratio"] for b in bad["bands"]) > 1.5


def test_pipeline_command_writes_its_folder(small, tmp_path, capsys):
    out = tmp_path / "run"
    # the same settings as the fixture: its renders come from the cache
    assert main(["pipeline", "slanted", "--scale", str(SCALE), "--poses", str(POSES),
                 "--quiet", "--optics", "sharp", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "slanted: calibrated from" in err and "warning" not in err
    for name in ("calibration.yaml", "rig_true.yaml", "disparity.pfm", "disparity.png",
                 "points.ply", "report.md", "report.json", "rectified/calib.txt",
                 "rectified/im0/0000.png", "rectified/im1/0002.png", "board/im0/0007.png"):
        assert (out / name).is_file(), name
    fs = cv2.FileStorage(str(out / "calibration.yaml"), cv2.FILE_STORAGE_READ)
    np.testing.assert_allclose(fs.getNode("K1").mat(), small.calibration.left.K)
    np.testing.assert_allclose(fs.getNode("Q").mat(), small.rectification.Q)
    fs.release()
    report = json.loads((out / "report.json").read_text(),
                        parse_constant=lambda c: pytest.fail(f"{c} in report.json"))
    assert report["errors"]["baseline_error_percent"] == pytest.approx(
        small.errors["baseline_error_percent"])
    _same = Rig.from_opencv_yaml(out / "rig_true.yaml")
    np.testing.assert_allclose(_same.right.R, small.rig.right.R, atol=1e-12)
    # the rectified folder is a dataset `activestereo match` reads
    from sim.dataset import load_dataset
    from sim.io import read_pfm

    ds = load_dataset(out / "rectified")
    assert ds.left.shape == (3, 240, 320)
    assert ds.calib["cam0"][0, 0] == pytest.approx(small.rectification.focal)
    disp = read_pfm(out / "disparity.pfm")
    np.testing.assert_array_equal(np.isfinite(disp), np.isfinite(small.disparity))
    # its true disparity scores the pipeline's map as the pipeline did: the rms of the matches
    # within 1 px is the report's disparity rms (float32 GT against float64)
    capsys.readouterr()
    assert main(["eval", str(out / "rectified"), str(out / "disparity.pfm"), "--json",
                 str(tmp_path / "eval.json")]) == 0
    scores = json.loads((tmp_path / "eval.json").read_text())["all"]
    overall = small.depth["overall"]
    assert scores["rms_within_1"] == pytest.approx(overall["disparity_rms_px"], rel=1e-4)
    assert scores["n_evaluated"] == overall["n_scored"]
    import trimesh

    cloud = trimesh.load(out / "points.ply")
    assert len(cloud.vertices) == int(np.isfinite(small.points).all(-1).sum())
    # a second write of a shorter run leaves no stale frames
    write_pipeline(dataclasses.replace(small, board_views=small.board_views[:2]), out)
    assert not (out / "board" / "im0" / "0002.png").exists()


@pytest.mark.parametrize("args, says", [
    (["--rig", "RIG", "--scale", "0.5"], "--scale cannot change it"),
    (["--alpha", "2"], "--alpha must be a finite number 0..1"),
    (["--engine", "nope"], "--engine"),
    (["--rig", "missing.yaml"], "no such rig YAML file"),
])
def test_pipeline_command_bad_input_is_one_line(tmp_path, capsys, args, says):
    rig = Rig.verged_default(0.25).write_opencv_yaml(tmp_path / "rig.yaml")
    args = [str(rig) if a == "RIG" else str(tmp_path / a) if a.endswith(".yaml") else a
            for a in args]
    assert main(["pipeline", "--out", str(tmp_path / "o"), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and says in err, err


@pytest.mark.parametrize("n_coefficients", [5, 4])
def test_calibration_errors_of_the_truth_are_zero(n_coefficients):
    """A perfect calibration has no error, also for a rig file's 4-coefficient distortion
    (k1 k2 p1 p2: k3 is 0, not k1 repeated)."""
    from dataclasses import replace

    from experiments.calibration.calibrate import CameraCalibration, StereoCalibration

    rig = Rig.verged_default(0.5)
    if n_coefficients == 4:
        rig = replace(rig, left=replace(rig.left, dist=rig.left.distortion[:4]),
                      right=replace(rig.right, dist=rig.right.distortion[:4]))

    def cal(cam):  # OpenCV's calibrateCamera returns 5 coefficients
        d = np.concatenate([cam.distortion, np.zeros(5 - cam.distortion.size)])
        return CameraCalibration(cam.K, d, 0.0, np.zeros(3), (), ())

    truth = StereoCalibration(cal(rig.left), cal(rig.right), rig.R, rig.T, 0.0, rig.left.size,
                              (0, 1, 2), "joint")
    e = calibration_errors(truth, rig)
    assert e["left"]["focal_error_percent"] == 0 and e["right"]["principal_point_error_px"] == 0
    assert e["left"]["distortion_shift_px"] < 1e-9 and abs(e["baseline_error_percent"]) < 1e-9
    assert e["rotation_error_deg"] < 1e-6 and e["translation_direction_error_deg"] < 1e-6
