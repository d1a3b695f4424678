"""Pattern images from files (sim.patterns.files; `render --pattern file:PATH`, the pattern of
points): the images a file holds reach the projector, are recorded by hash and source, and a
file that cannot be a projector's patterns gets one line."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from experiments.cli import main
from sim.geometry import Rig
from sim.patterns import PatternSet, array_sha256
from sim.patterns.files import pattern_file_set, pattern_file_sha256

SCALE = 0.25  # a 256 x 192 projector


@pytest.fixture()
def dots(tmp_path):
    rng = np.random.default_rng(0)  # random blocks of 4 x 4 projector px, on or off
    img = np.kron(rng.integers(0, 2, (48, 64)), np.ones((4, 4))).astype(np.uint8) * 255
    path = tmp_path / "dots.png"
    cv2.imwrite(str(path), img)
    return path, img


def test_a_png_we_draw_reaches_the_projector(dots, tmp_path):
    import scenes
    from sim.render import RenderSettings, render_capture
    from sim.sensor import SensorModel

    path, img = dots
    rig = Rig.default(SCALE)
    ps = pattern_file_set(f"file:{path}", width=256, height=192)
    np.testing.assert_array_equal(ps.images[0], img / np.float32(255))
    cap = render_capture(scenes.load_scene("wall"), rig, ps, sensor=SensorModel(noise=False),
                         settings=RenderSettings(optics=None), cache=False)  # sharp lenses
    gt = cap.gt_left[0]
    lit = gt.evaluated
    col = np.floor(gt.proj_col[lit] + 0.5).astype(int)
    row = np.floor(gt.proj_row[lit] + 0.5).astype(int)
    # the projector pixel each camera pixel sees, and its neighbours: all on, or all off
    pad = np.pad(img, 1)
    around = np.stack([pad[row + 1 + dy, col + 1 + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
    on, off = (around == 255).all(0), (around == 0).all(0)
    radiance = cap.radiance_left[0][lit]
    assert on.sum() > 1000 and off.sum() > 1000
    assert radiance[on].min() > 0.1 and radiance[off].max() == 0.0
    out = tmp_path / "wall"
    assert main(["render", "wall", "--pattern", f"file:{path}", "--scale", str(SCALE),
                 "--out", str(out), "--quiet"]) == 0
    record = json.loads((out / "capture.json").read_text())["patterns"]
    assert record["family"] == "file" and record["sha256"] == array_sha256(ps.images)
    assert record["params"]["file_sha256"] == pattern_file_sha256(path)
    assert record["params"]["source"] == str(path.resolve())
    assert PatternSet.from_dict(record).sha256 == ps.sha256


def test_png_16_bit_npy_and_folders_read_alike(dots, tmp_path):
    path, img = dots
    want = pattern_file_set(str(path), width=256, height=192).images
    cv2.imwrite(str(tmp_path / "dots16.png"), img.astype(np.uint16) * 257)
    np.save(tmp_path / "dots.npy", img / 255.0)
    np.save(tmp_path / "stack.npy", np.stack([img, 255 - img]))
    for name in ("dots16.png", "dots.npy"):
        got = pattern_file_set(str(tmp_path / name), width=256, height=192).images
        np.testing.assert_allclose(got, want, atol=1e-6)
    folder = tmp_path / "frames"
    folder.mkdir()
    cv2.imwrite(str(folder / "b.png"), 255 - img)
    cv2.imwrite(str(folder / "a.png"), img)
    stack = pattern_file_set(f"file:{folder}", width=256, height=192)
    assert stack.n_frames == 2 and stack.params["files"] == ["a.png", "b.png"]
    np.testing.assert_array_equal(
        stack.images, pattern_file_set(str(tmp_path / "stack.npy"), width=256,
                                       height=192).images)


def test_a_changed_file_is_refused_by_its_record(dots):
    path, img = dots
    record = pattern_file_set(str(path), width=256, height=192).to_dict()
    cv2.imwrite(str(path), 255 - img)
    with pytest.raises(ValueError, match="now holds other images"):
        PatternSet.from_dict(record)


@pytest.mark.parametrize("make,message", [
    (lambda p, img: cv2.imwrite(str(p), np.dstack([img] * 3)), "has 3 channels"),
    (lambda p, img: cv2.imwrite(str(p), img[:100, :100]), "images are 100x100 px but the "
                                                          "projector is 256x192"),
    (lambda p, img: p.write_text("not an image"), "not a readable image"),
    (lambda p, img: np.save(str(p) + ".npy", np.full((192, 256), np.nan)), "holds NaN or inf"),
    (lambda p, img: np.save(str(p) + ".npy", np.full((192, 256), 2.0)), "values 2..2"),
    (lambda p, img: None, "no such file or folder"),
])
def test_a_bad_pattern_file_is_one_line(dots, tmp_path, capsys, make, message):
    _, img = dots
    target = tmp_path / "bad.png"
    make(target, img)
    name = str(target) + ".npy" if (tmp_path / "bad.png.npy").exists() else str(target)
    assert main(["render", "wall", "--pattern", f"file:{name}", "--scale", str(SCALE),
                 "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "out").exists()


def test_a_wrong_size_file_is_resampled_when_asked(dots, tmp_path, capsys):
    """--resample-pattern: a binary image nearest-neighbour (still binary, each block where
    cv2.resize puts it), a grey one by area (as cv2.resize INTER_AREA); recorded in
    capture.json, announced in one notice line."""
    path, img = dots  # 256 x 192, the projector at scale 0.25; at scale 0.5 it is 512 x 384
    ps = pattern_file_set(str(path), width=512, height=384, resample=True)
    want = cv2.resize(img, (512, 384), interpolation=cv2.INTER_NEAREST) / np.float32(255)
    np.testing.assert_array_equal(ps.images[0], want)
    assert ps.params["resampled_from"] == [256, 192] and ps.params["resample"] == "nearest"
    grey = (np.arange(256 * 192).reshape(192, 256) % 251).astype(np.uint8)
    cv2.imwrite(str(tmp_path / "grey.png"), grey)
    small = pattern_file_set(str(tmp_path / "grey.png"), width=128, height=96, resample=True)
    np.testing.assert_allclose(small.images[0], cv2.resize(grey.astype(np.float32) / 255,
                                                           (128, 96),
                                                           interpolation=cv2.INTER_AREA),
                               atol=1e-6)
    assert small.params["resample"] == "area"
    out = tmp_path / "out"
    assert main(["render", "wall", "--pattern", f"file:{path}", "--scale", "0.5",
                 "--resample-pattern", "--out", str(out), "--quiet"]) == 0
    notes = [line for line in capsys.readouterr().err.splitlines() if "resampled" in line]
    assert len(notes) == 1 and "256x192" in notes[0] and "512x384" in notes[0]
    meta = json.loads((out / "capture.json").read_text())["patterns"]
    assert meta["params"]["resampled_from"] == [256, 192]
    assert meta["params"]["file_sha256"] == pattern_file_sha256(path)
    assert main(["render", "wall", "--pattern", "snb", "--resample-pattern", "--out",
                 str(tmp_path / "o2"), "--quiet"]) == 2
    assert "resamples pattern files" in capsys.readouterr().err


def test_pattern_files_are_points(dots, tmp_path):
    import shutil

    from experiments.harness.parameters import point_key
    from experiments.harness.point import run_point

    path, img = dots
    point = {"scene": "wall", "pattern": f"file:{path}", "scale": SCALE, "engine": "bm",
             "window": [9, 9]}
    row = run_point(point, cache=False)
    assert row["metrics"]["nonocc"]["coverage"] > 0.3
    elsewhere = tmp_path / "copy"
    elsewhere.mkdir()
    shutil.copy(path, elsewhere / "dots.png")
    same = point_key({**point, "pattern": f"file:{elsewhere / 'dots.png'}"})
    assert same == point_key(point)  # keyed by the file's name and bytes, not its place
    cv2.imwrite(str(elsewhere / "dots.png"), 255 - img)
    assert point_key({**point, "pattern": f"file:{elsewhere / 'dots.png'}"}) != same
    with pytest.raises(ValueError, match="pattern: pattern file .* no such file"):
        run_point({**point, "pattern": "file:missing.png"})
    with pytest.raises(ValueError, match="a pattern file has one option, resample"):
        run_point({**point, "pattern_options": {"k": 5}})
    resampled = run_point({**point, "scale": 0.5, "window": [9, 9],
                           "pattern_options": {"resample": True}}, cache=False)
    assert resampled["metrics"]["nonocc"]["coverage"] > 0.3
