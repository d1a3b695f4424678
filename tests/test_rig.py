"""Rig geometry and calibration exports, checked against OpenCV and closed-form answers."""

import cv2
import numpy as np
import pytest

from sim.geometry import Camera, Projector, Rig, depth_to_disparity, disparity_to_depth
from sim.io import read_calib_txt


def _random_points(n=200, seed=0):
    rng = np.random.default_rng(seed)
    z = rng.uniform(1.0, 3.0, n)
    return np.stack([rng.uniform(-0.4, 0.4, n) * z, rng.uniform(-0.3, 0.3, n) * z, z], 1)


def test_default_rig_matches_contract_and_paper_requirements():
    rig = Rig.default()
    assert rig.left.size == (640, 480) and rig.left.f == 600
    assert (rig.left.cx, rig.left.cy) == (319.5, 239.5)
    np.testing.assert_allclose(rig.right.center, [0.10, 0, 0])
    np.testing.assert_allclose(rig.projector.center, [0.05, 0, 0])
    assert rig.baseline == pytest.approx(0.10) and rig.doffs == 0 and rig.is_rectified
    # d = f B / Z over the working range; 64 disparities cover 1..3 m
    d_near, d_far = rig.depth_to_disparity([1.0, 3.0])
    assert d_near == pytest.approx(60) and d_far == pytest.approx(20) and rig.ndisp == 64
    # 4-px projector stripes are 2.5 camera px; SNB(2,7) period (42 stripes) > search range
    stripe = rig.stripe_width_camera_px(4)
    assert stripe == pytest.approx(2.5)
    assert 42 * stripe > rig.ndisp and 5 >= 2 * stripe


def test_stripe_width_in_camera_matches_projection_at_any_depth():
    rig = Rig.default()
    for z in (1.0, 1.7, 3.0):
        # two projector columns 4 px apart, intersected with a fronto-parallel plane at z
        cols = np.array([100.0, 104.0])
        x = (cols - (rig.projector.width - 1) / 2) * z / rig.projector.focal + 0.05
        u = rig.left.project(np.stack([x, [0, 0], [z, z]], 1))[:, 0]
        assert u[1] - u[0] == pytest.approx(rig.stripe_width_camera_px(4), abs=1e-9)


def test_scaled_rig_keeps_angles_and_stripe_width():
    full, small = Rig.default(), Rig.default(scale=0.25)
    assert small.left.size == (160, 120) and small.projector.width == 256
    assert small.projector.height == 192 and small.ndisp == 16
    assert small.left.f == 150 and small.left.cx == 79.5
    assert small.projector.fov_x == pytest.approx(full.projector.fov_x)
    assert small.stripe_width_camera_px(4) == pytest.approx(2.5)


def test_options_move_projector_and_change_baseline():
    rig = Rig.default(projector_offset=(0, -0.08, 0), baseline=0.2)
    np.testing.assert_allclose(rig.projector.center, [0.10, -0.08, 0])
    assert rig.baseline == pytest.approx(0.2)
    assert rig.depth_to_disparity(2.0) == pytest.approx(600 * 0.2 / 2.0)


def _check_against_opencv(cam, pts, backproject_atol):
    """cam.project equals cv2.projectPoints; backproject through the depth returns pts."""
    rvec, _ = cv2.Rodrigues(cam.R)
    ref, _ = cv2.projectPoints(pts, rvec, cam.t, cam.K, cam.distortion)
    uv = cam.project(pts)
    np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-9)
    z = cam.world_to_camera(pts)[:, 2]
    np.testing.assert_allclose(cam.backproject(uv[:, 0], uv[:, 1], z), pts,
                               atol=backproject_atol)
    return uv


def test_project_and_backproject_agree_with_opencv():
    rig = Rig.default()
    pts = _random_points()
    for cam in (rig.left, rig.right):
        _check_against_opencv(cam, pts, 1e-9)


def test_distorted_camera_round_trip_and_opencv():
    k = np.array([[500.0, 0, 330], [0, 500.0, 235], [0, 0, 1]])
    rot, _ = cv2.Rodrigues(np.array([0.02, -0.05, 0.01]))
    cam = Camera(k, 640, 480, R=rot, t=[0.01, 0.02, 0.0], dist=[-0.2, 0.05, 0.001, -0.002, 0])
    pts = _random_points(seed=1)
    uv = _check_against_opencv(cam, pts, 1e-7)
    # ray directions point at the points
    d = cam.ray_directions(uv[:, 0], uv[:, 1])
    v = pts - cam.center
    np.testing.assert_allclose(d, v / np.linalg.norm(v, axis=1, keepdims=True), atol=1e-8)


def test_projector_pixel_convention():
    p = Projector(1024, 768, 960.0, t=[-0.05, 0, 0])
    pts = _random_points(seed=2)
    ref, _ = cv2.projectPoints(pts, np.zeros(3), p.t, p.K, np.zeros(5))
    np.testing.assert_allclose(p.project(pts), ref.reshape(-1, 2), atol=1e-9)
    # the optical axis goes through the centre of the image: (W-1)/2, (H-1)/2
    np.testing.assert_allclose(p.project([[0.05, 0, 2.0]])[0], [511.5, 383.5])


def test_stereo_rectify_matches_opencv():
    rig = Rig.default()
    mine = rig.stereo_rectify()
    for alpha in (-1, 0):
        r1, r2, p1, p2, q, _, _ = cv2.stereoRectify(
            rig.left.K, np.zeros((1, 5)), rig.right.K, np.zeros((1, 5)), rig.left.size,
            rig.R, rig.T.reshape(3, 1), flags=cv2.CALIB_ZERO_DISPARITY, alpha=alpha)
        for key, ref in (("R1", r1), ("R2", r2), ("P1", p1), ("P2", p2), ("Q", q)):
            np.testing.assert_allclose(mine[key], ref, atol=1e-9, err_msg=key)


def test_rectification_of_a_general_rig_aligns_rows():
    k = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
    rot, _ = cv2.Rodrigues(np.array([0.01, 0.03, -0.02]))
    left = Camera(k, 640, 480, name="left")
    right = Camera(k, 640, 480, R=rot, t=-rot @ [0.1, 0.005, 0.002], name="right")
    rig = Rig(left, right, Projector())
    assert not rig.is_rectified
    r = rig.stereo_rectify()
    pts = _random_points(seed=3)
    a = cv2.undistortPoints(left.project(pts).reshape(-1, 1, 2), k, None, R=r["R1"], P=r["P1"])
    b = cv2.undistortPoints(right.project(pts).reshape(-1, 1, 2), k, None, R=r["R2"], P=r["P2"])
    np.testing.assert_allclose(a[:, 0, 1], b[:, 0, 1], atol=1e-6)


def test_opencv_yaml_round_trip_and_q_reprojection(tmp_path):
    rig = Rig.default()
    path = rig.write_opencv_yaml(tmp_path / "rig.yaml")
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.isOpened()
    read = {k: fs.getNode(k).mat() for k in ("K1", "D1", "K2", "D2", "R", "T", "P1", "P2", "Q",
                                             "projector_K", "projector_T")}
    assert int(fs.getNode("image_width").real()) == 640
    fs.release()
    np.testing.assert_allclose(read["K1"], rig.left.K)
    np.testing.assert_allclose(read["T"].ravel(), [-0.1, 0, 0])
    np.testing.assert_allclose(read["projector_T"].ravel(), [-0.05, 0, 0])
    # Q maps (x, y, d) to the 3D point that produced them
    pts = _random_points(seed=4)
    uv = rig.left.project(pts)
    d = uv[:, 0] - rig.right.project(pts)[:, 0]
    xyz = cv2.perspectiveTransform(np.c_[uv, d].reshape(-1, 1, 3), read["Q"]).reshape(-1, 3)
    np.testing.assert_allclose(xyz, pts, atol=1e-9)


def test_calib_txt_round_trip(tmp_path):
    rig = Rig.default(scale=0.5, baseline=0.12)
    calib = read_calib_txt(rig.write_calib_txt(tmp_path / "calib.txt"))
    np.testing.assert_allclose(calib["cam0"], rig.left.K)
    assert calib["baseline"] == pytest.approx(120.0) and calib["doffs"] == 0
    assert (calib["width"], calib["height"], calib["ndisp"]) == (320, 240, 32)
    z = np.array([1.0, 2.0, np.inf, -1.0])
    d = depth_to_disparity(z, calib["cam0"][0, 0], calib["baseline"] / 1000, calib["doffs"])
    np.testing.assert_allclose(d[:2], 300 * 0.12 / z[:2])
    assert np.all(np.isinf(d[2:]))
    np.testing.assert_allclose(disparity_to_depth(d, 300, 0.12)[:2], z[:2])


def test_rig_dict_round_trip_and_fingerprint():
    rig = Rig.default(projector_offset=(0.01, -0.02, 0.0))
    again = Rig.from_dict(rig.to_dict())
    assert again.fingerprint() == rig.fingerprint()
    assert Rig.default().fingerprint() != rig.fingerprint()


@pytest.mark.parametrize("make", [
    lambda: Camera(np.array([[600.0, 0, 320], [0, 610.0, 240], [0, 0, 1]]), 640, 480),
    lambda: Camera(np.eye(3) * 600, 640, 480),
    lambda: Camera(np.array([[600.0, 0, 320], [0, 600, 240], [0, 0, 1]]), 640, 480,
                   R=np.ones((3, 3))),
    lambda: Projector(focal=-1),
    lambda: Rig.default(scale=0),
    lambda: Rig.default(baseline=-0.1),
    lambda: Rig.default(projector_offset=(0, 0)),
])
def test_bad_input_raises_value_error(make):
    with pytest.raises(ValueError):
        make()


def test_verged_distorted_rig_rectifies_and_q_reprojects_into_the_left_camera():
    rig = Rig.verged_default()
    assert not rig.is_rectified
    r = rig.stereo_rectify()
    pts = _random_points(seed=5)
    ql, qr = rig.left.project(pts), rig.right.project(pts)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    a = cv2.undistortPoints(ql.reshape(-1, 1, 2), rig.left.K, rig.left.dist, R=r["R1"],
                            P=r["P1"], criteria=crit).reshape(-1, 2)
    b = cv2.undistortPoints(qr.reshape(-1, 1, 2), rig.right.K, rig.right.dist, R=r["R2"],
                            P=r["P2"], criteria=crit).reshape(-1, 2)
    np.testing.assert_allclose(a[:, 1], b[:, 1], atol=1e-6)
    xyz = cv2.perspectiveTransform(np.c_[a, a[:, 0] - b[:, 0]].reshape(-1, 1, 3),
                                   r["Q"]).reshape(-1, 3)
    # Q gives the rectified left frame; R1^T turns it back into the (verged) left camera's
    np.testing.assert_allclose(xyz @ r["R1"], rig.left.world_to_camera(pts), atol=1e-9)
