"""`activestereo render` writes a dataset folder others can read."""

import cv2
import numpy as np
import pytest
import trimesh

from experiments.cli import main
from sim.dataset import load_dataset
from sim.io import read_calib_txt, read_pfm, read_png


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("ACTIVESTEREO_CACHE", str(tmp_path / "cache"))


def test_render_wall_dataset(tmp_path, capsys):
    out = tmp_path / "wall"
    assert main(["render", "wall", "--pattern", "snb", "--scale", "0.25", "--seed", "2",
                 "--out", str(out)]) == 0
    for name in ("calib.txt", "rig.yaml", "im0.png", "im1.png", "im0/0000.png", "im0/0002.png",
                 "im1/0002.png", "disp0GT.pfm", "disp1GT.pfm", "depth0GT.pfm", "mask0nocc.png",
                 "gt_points.ply", "capture.json"):
        assert (out / name).is_file(), name
    ds = load_dataset(out)
    assert ds.left.shape == (3, 120, 160) and ds.n_frames == 3
    calib = read_calib_txt(out / "calib.txt")
    depth = read_pfm(out / "depth0GT.pfm")
    np.testing.assert_allclose(depth, 1.5, rtol=1e-5)
    f, b = calib["cam0"][0, 0], calib["baseline"] / 1000
    np.testing.assert_allclose(read_pfm(out / "disp0GT.pfm"), f * b / depth - calib["doffs"],
                               atol=1e-4)
    mask = read_png(out / "mask0nocc.png")
    assert set(np.unique(mask)) <= {0, 128, 255} and (mask == 255).mean() > 0.8
    fs = cv2.FileStorage(str(out / "rig.yaml"), cv2.FILE_STORAGE_READ)
    assert fs.isOpened()
    np.testing.assert_allclose(fs.getNode("K1").mat(), calib["cam0"])
    assert fs.getNode("Q").mat().shape == (4, 4)
    fs.release()
    cloud = trimesh.load(out / "gt_points.ply")
    assert len(cloud.vertices) == 160 * 120
    np.testing.assert_allclose(cloud.vertices[:, 2], 1.5, rtol=1e-5)
    assert ds.meta["patterns"]["family"] == "snb" and ds.meta["seed"] == 2
    assert ds.meta["pattern_index"] == [0, 1, 2] and ds.meta["variant"]
    im0 = read_png(out / "im0.png")
    np.testing.assert_array_equal(im0, read_png(out / "im0" / "0000.png"))
    assert 100 < im0.max() <= 255  # bright stripes on the 1.5 m wall
    assert "render wall" not in capsys.readouterr().out


def test_render_dynamic_scene_writes_per_frame_gt(tmp_path):
    out = tmp_path / "moving"
    assert main(["render", "table-moving", "--pattern", "snb", "--frames", "4", "--scale",
                 "0.25", "--spp", "1", "--quiet", "--out", str(out)]) == 0
    ds = load_dataset(out)
    assert ds.n_frames == 4 and ds.gt_disparity_frames.shape == (4, 120, 160)
    assert ds.mask_frames.shape == (4, 120, 160)
    assert not np.array_equal(ds.gt_disparity_frames[0], ds.gt_disparity_frames[3],
                              equal_nan=True)
    np.testing.assert_array_equal(ds.gt_disparity_frames[0], ds.gt_disparity, strict=True)


def test_bad_scene_file_gives_one_clear_error_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nobjects:\n  - name: wall\n    plane: {size: [1, 1]}\n"
                   "    colour: red\n")
    assert main(["render", str(bad), "--pattern", "snb", "--scale", "0.25",
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("activestereo render: error:")
    assert "bad.yaml" in err[0] and "Traceback" not in err[0]


@pytest.mark.parametrize("args, text", [
    (["--pattern", "stripes"], "--pattern: unknown pattern 'stripes'; pass one of snb"),
    (["--pattern", "snb", "--projector-offset", "1,2"], "--projector-offset"),
    (["--pattern", "snb", "--spp", "3"], "perfect square"),
    (["--pattern", "snb", "--optics", "sharp", "--camera-psf", "0.5"],
     "--camera-psf sets a thin lens"),
    (["--pattern", "snb", "--focus-m", "0.001"], "focus_m = 0.001 m is inside"),
    (["--pattern", "snb", "--projector-psf", "-1"], "--projector-psf must be"),
])
def test_bad_options(tmp_path, capsys, args, text):
    assert main(["render", "wall", "--scale", "0.25", "--out", str(tmp_path / "o"), *args]) == 2
    assert text in capsys.readouterr().err


def test_rewriting_a_folder_drops_stale_frames(tmp_path):
    out = tmp_path / "ds"
    assert main(["render", "table-moving", "--pattern", "gray", "--frames", "5", "--scale",
                 "0.25", "--spp", "1", "--quiet", "--out", str(out)]) == 0
    assert main(["render", "wall", "--pattern", "snb", "--scale", "0.25", "--spp", "1",
                 "--quiet", "--out", str(out)]) == 0
    ds = load_dataset(out)
    assert ds.n_frames == 3 and ds.gt_disparity_frames is None
    np.testing.assert_allclose(ds.depth, 1.5, rtol=1e-5)


def test_render_refuses_a_folder_of_other_files_before_rendering(tmp_path, monkeypatch, capsys):
    import sim.render
    from experiments.cli import main

    def no_render(*args, **kwargs):
        raise AssertionError("rendered before checking --out")

    monkeypatch.setattr(sim.render, "render_capture", no_render)
    out = tmp_path / "notes"
    out.mkdir()
    (out / "thesis.tex").write_text("mine")
    assert main(["render", "wall", "--pattern", "snb", "--scale", "0.25", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds 1 other entry (thesis.tex)" in err[0]
    assert (out / "thesis.tex").read_text() == "mine"


def test_render_projector_roll(tmp_path, capsys):
    """--projector-roll-deg turns the projector (capture.json's rig), and a rig file refuses it."""
    import json

    from sim.geometry import Rig

    out = tmp_path / "rolled"
    assert main(["render", "wall", "--pattern", "snb", "--scale", "0.2", "--quiet",
                 "--projector-roll-deg", "90", "--out", str(out)]) == 0
    r = np.array(json.loads((out / "capture.json").read_text())["rig"]["projector"]["R"])
    np.testing.assert_allclose(r, [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], atol=1e-12)
    Rig.default(0.2).write_opencv_yaml(tmp_path / "rig.yaml")
    capsys.readouterr()
    assert main(["render", "wall", "--pattern", "snb", "--rig", str(tmp_path / "rig.yaml"),
                 "--projector-roll-deg", "5", "--out", str(tmp_path / "x")]) == 2
    assert "--projector-roll-deg cannot change it" in capsys.readouterr().err


def test_render_records_its_optics(tmp_path):
    """Thin lenses by default, each lens option in capture.json; --optics sharp records none."""
    import json

    base = ["render", "wall", "--pattern", "snb", "--scale", "0.2", "--quiet"]
    assert main([*base, "--out", str(tmp_path / "d")]) == 0
    assert main([*base, "--projector-psf", "0.25", "--camera-f-number", "8", "--out",
                 str(tmp_path / "o")]) == 0
    assert main([*base, "--optics", "sharp", "--out", str(tmp_path / "s")]) == 0
    record = {k: json.loads((tmp_path / k / "capture.json").read_text())["render"]
              for k in "dos"}
    from sim.render.lens import Optics

    assert record["d"]["optics"] == Optics().to_dict()
    assert record["o"]["optics"]["projector"]["psf_px"] == 0.25
    assert record["o"]["optics"]["camera"]["f_number"] == 8.0
    assert "optics" not in record["s"]
    images = [read_png(tmp_path / k / "im0.png").astype(int) for k in "dos"]
    assert not np.array_equal(images[0], images[2]) and not np.array_equal(images[0], images[1])
