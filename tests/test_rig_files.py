"""Rig files (sim.geometry.Rig.from_opencv_yaml, docs/rig.md 'Rig files') and `render --rig`."""

import json
import math

import cv2
import numpy as np
import pytest

from experiments.cli import main
from sim.geometry import Rig, RigFileError, yaw_rotation


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("ACTIVESTEREO_CACHE", str(tmp_path / "cache"))


def _same_rig(a: Rig, b: Rig):
    for ca, cb in ((a.left, b.left), (a.right, b.right)):
        np.testing.assert_allclose(cb.K, ca.K, rtol=0, atol=1e-12)
        np.testing.assert_allclose(cb.R, ca.R, rtol=0, atol=1e-12)
        np.testing.assert_allclose(cb.t, ca.t, rtol=0, atol=1e-12)
        np.testing.assert_allclose(cb.distortion, ca.distortion, rtol=0, atol=1e-15)
        assert cb.size == ca.size
    pa, pb = a.projector, b.projector
    np.testing.assert_allclose(pb.R, pa.R, rtol=0, atol=1e-12)
    np.testing.assert_allclose(pb.t, pa.t, rtol=0, atol=1e-12)
    assert (pb.width, pb.height, pb.focal, pb.brightness) == (pa.width, pa.height, pa.focal,
                                                              pa.brightness)
    assert b.ndisp == a.ndisp and b.working_range == a.working_range


@pytest.mark.parametrize("rig", [
    Rig.default(),
    Rig.default(0.25, projector_offset=(0.01, -0.08, 0.02), projector_roll_deg=3.0),
    Rig.verged_default(0.5),
    Rig.verged_default(0.25, verge_deg=-3.0, baseline=0.15, ndisp=40),
], ids=["default", "offset-roll", "verged", "diverged-wide"])
def test_written_rig_file_reads_back(tmp_path, rig):
    path = rig.write_opencv_yaml(tmp_path / "rig.yaml")
    _same_rig(rig, Rig.from_opencv_yaml(path))


def test_verged_default_geometry():
    rig = Rig.verged_default()
    assert not rig.is_rectified
    # each optical axis turned 2 degrees inwards; they cross on the midline at B/2 / tan 2deg
    axis_l = rig.left.R[2]
    axis_r = rig.right.R[2]
    assert math.degrees(math.atan2(axis_l[0], axis_l[2])) == pytest.approx(2.0)
    assert math.degrees(math.atan2(axis_r[0], axis_r[2])) == pytest.approx(-2.0)
    np.testing.assert_allclose(rig.left.center, [0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(rig.right.center, [0.1, 0, 0], atol=1e-15)
    s = (0.05 / math.tan(math.radians(2.0))) / axis_l[2]
    np.testing.assert_allclose(axis_l * s, rig.right.center + axis_r * s, atol=1e-12)
    # the relative rotation is 4 degrees about y
    angle = np.linalg.norm(cv2.Rodrigues(rig.R)[0])
    assert math.degrees(angle) == pytest.approx(4.0)
    assert (rig.left.f, rig.right.f) == (600.0, 603.0)
    assert (rig.left.cx, rig.left.cy, rig.right.cx, rig.right.cy) == (317.5, 241.0, 322.0,
                                                                      237.5)
    assert rig.left.dist[0] == -0.15 and rig.right.dist[0] == -0.12
    half = Rig.verged_default(0.5)
    assert half.left.f == 300.0 and half.left.cx == (320 - 1) / 2 - 1.0
    np.testing.assert_array_equal(half.left.dist, rig.left.dist)
    assert Rig.verged_default(distortion=False).left.dist is None


HAND_WRITTEN = """%YAML:1.0
---
image_width: 320
image_height: 240
K1: [[300, 0, 160.5], [0, 300, 118.0], [0, 0, 1]]
K2: [[302, 0, 158.0], [0, 302, 121.0], [0, 0, 1]]
D1: [-0.12, 0.02, 0.0, 0.0, 0.0]
baseline_m: 0.08
verge_deg: 5.0
projector_offset: [0.0, -0.06, 0.0]
ndisp: 40
working_range_m: [0.8, 2.5]
"""


def test_hand_written_rig_file_with_verge_and_projector_offset(tmp_path):
    path = tmp_path / "hand.yaml"
    path.write_text(HAND_WRITTEN)
    rig = Rig.from_opencv_yaml(path)
    np.testing.assert_allclose(rig.left.R, yaw_rotation(2.5), atol=1e-15)
    np.testing.assert_allclose(rig.right.R, yaw_rotation(-2.5), atol=1e-15)
    np.testing.assert_allclose(rig.right.center, [0.08, 0, 0], atol=1e-15)
    assert rig.baseline == pytest.approx(0.08)
    np.testing.assert_allclose(rig.left.dist, [-0.12, 0.02, 0, 0, 0])
    assert rig.right.dist is None
    # projector: 6 cm above the midpoint of the camera centres, the world's axes, default
    # size and focal (1.6 x the left camera's)
    np.testing.assert_allclose(rig.projector.center, [0.04, -0.06, 0], atol=1e-15)
    np.testing.assert_allclose(rig.projector.R, np.eye(3))
    assert (rig.projector.width, rig.projector.height, rig.projector.focal) == (512, 384, 480)
    assert rig.ndisp == 40 and rig.working_range == (0.8, 2.5)
    # a point on the left camera's axis at 1 m projects to its principal point
    p = rig.left.center + rig.left.R[2]
    np.testing.assert_allclose(rig.left.project(p[None])[0], [160.5, 118.0], atol=1e-9)
    # written and read again: the same rig (R and T, left_R / left_T now)
    again = Rig.from_opencv_yaml(rig.write_opencv_yaml(tmp_path / "again.yaml"))
    _same_rig(rig, again)


BASE = """image_width: 160
image_height: 120
K1: [[150, 0, 79.5], [0, 150, 59.5], [0, 0, 1]]
K2: [[150, 0, 79.5], [0, 150, 59.5], [0, 0, 1]]
"""


@pytest.mark.parametrize("extra, key, says", [
    ("baseline_m: 0.1\nverge_degree: 4\n", "verge_degree", "not a rig-file key"),
    ("", "R", "write R and T"),
    ("R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n", "T", "R and T go together"),
    ("R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\nT: [-0.1, 0, 0]\nverge_deg: 3\n", "verge_deg",
     "drop verge_deg"),
    ("R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\nT: [-0.1, 0, 0]\nbaseline_m: 0.12\n", "baseline_m",
     "make them agree"),
    ("R: [[1, 0.1, 0], [0, 1, 0], [0, 0, 1]]\nT: [-0.1, 0, 0]\n", "R", "not a rotation"),
    ("R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\nT: [-0.1, 0]\n", "T", "has 2 numbers"),
    ("baseline_m: 0.1\nleft_R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n", "left_R", "needs R and T"),
    ("baseline_m: -0.1\n", "baseline_m", "> 0"),
    ("baseline_m: 0.1\nverge_deg: 45\n", "verge_deg", "-30..30"),
    ("baseline_m: 0.1\nD1: [-0.1, 0.01, 0]\n", "D1", "4, 5, 8, 12 or 14"),
    ("baseline_m: 0.1\nprojector_K: [[240, 0, 100], [0, 240, 95.5], [0, 0, 1]]\n",
     "projector_K", "image centre"),
    ("baseline_m: 0.1\nprojector_T: [-0.05, 0, 0]\nprojector_offset: [0, -0.08, 0]\n",
     "projector_offset", "drop one"),
    ("baseline_m: 0.1\nworking_range_m: [3, 1]\n", "working_range_m", "0 < near < far"),
    ("baseline_m: 0.1\nndisp: 1.5\n", "ndisp", "an integer 2 .."),
    ("baseline_m: 0.1\nndisp: 100000\n", "ndisp", "less than image_width"),
    ("R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\nT: [0, 0, 0]\n", "T", "a baseline of 0"),
    ("R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\nT: [0.1, 0, 0]\n", "T",
     "to the left of the left one"),
    ("baseline_m: fast\n", "baseline_m", "not a number"),
])
def test_rig_file_mistakes_name_the_file_and_key(tmp_path, extra, key, says):
    path = tmp_path / "bad.yaml"
    path.write_text(BASE + extra)
    with pytest.raises(RigFileError) as info:
        Rig.from_opencv_yaml(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"rig file {path}: {key} "), message
    assert says in message, message


@pytest.mark.parametrize("text, key, says", [
    (BASE.replace("[[150, 0, 79.5], [0, 150, 59.5]", "[[150, 0, 79.5], [0, 151, 59.5]", 1)
     + "baseline_m: 0.1\n", "K1", "fx == fy"),
    (BASE.replace("image_width: 160\n", "") + "baseline_m: 0.1\n", "image_width", "missing"),
    (BASE.replace("image_width: 160", "image_width: 1") + "baseline_m: 0.1\n", "image_width",
     "integer >= 2"),
])
def test_rig_file_intrinsics_mistakes(tmp_path, text, key, says):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(RigFileError, match=f"^rig file .*: {key} .*{says}"):
        Rig.from_opencv_yaml(path)


def test_rig_file_that_is_not_yaml_or_missing(tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("image_width: 160\nK1: [1, 2\n")
    with pytest.raises(RigFileError, match=r"broken.yaml: not an OpenCV FileStorage YAML \("):
        Rig.from_opencv_yaml(bad)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(RigFileError, match="empty.yaml: is empty"):
        Rig.from_opencv_yaml(empty)
    with pytest.raises(FileNotFoundError, match="no such file"):
        Rig.from_opencv_yaml(tmp_path / "none.yaml")


def test_render_with_a_rig_file_uses_that_rig(tmp_path, capsys):
    rig = Rig.verged_default(0.25)
    path = rig.write_opencv_yaml(tmp_path / "verged.yaml")
    out = tmp_path / "ds"
    assert main(["render", "wall", "--rig", str(path), "--pattern", "snb", "--spp", "1",
                 "--quiet", "--out", str(out)]) == 0
    assert "not rectified" in capsys.readouterr().err
    _same_rig(rig, Rig.from_opencv_yaml(out / "rig.yaml"))
    meta = json.loads((out / "capture.json").read_text())
    _same_rig(rig, Rig.from_dict(meta["rig"]))
    # the GT is the raw one: the wall's true depth at every pixel through the verged,
    # distorted left camera (wall plane z = 1.5 m)
    from sim.io import read_pfm

    depth = read_pfm(out / "depth0GT.pfm")
    ys, xs = np.mgrid[0:120, 0:160]
    rays = rig.left.ray_directions(xs.astype(float), ys.astype(float))
    points = rig.left.center + rays * (1.5 / rays[..., 2:3])
    np.testing.assert_allclose(depth, rig.left.world_to_camera(points)[..., 2], rtol=1e-5)


@pytest.mark.parametrize("args, says", [
    (["--scale", "0.5"], "--scale cannot change it; drop it"),
    (["--baseline", "0.2", "--projector-offset", "0,-0.08,0"],
     "--baseline and --projector-offset cannot change it; drop them"),
])
def test_render_rig_file_refuses_the_default_rig_options(tmp_path, capsys, args, says):
    path = Rig.verged_default(0.25).write_opencv_yaml(tmp_path / "r.yaml")
    assert main(["render", "wall", "--rig", str(path), *args, "--pattern", "snb", "--out",
                 str(tmp_path / "ds")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and says in err
    assert not (tmp_path / "ds").exists()


def test_render_bad_rig_file_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(BASE + "verge_deg: 4\n")
    assert main(["render", "wall", "--rig", str(bad), "--pattern", "snb", "--out",
                 str(tmp_path / "ds")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"activestereo render: error: rig file {bad}: R is missing; write R and T "
                   "(left camera -> right camera, T in metres), or baseline_m (and verge_deg)")
    assert main(["render", "wall", "--rig", str(tmp_path / "nope.yaml"), "--pattern", "snb",
                 "--out", str(tmp_path / "ds")]) == 2
    assert "no such rig YAML file" in capsys.readouterr().err
