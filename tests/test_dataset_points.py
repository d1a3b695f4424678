"""Dataset points: a point that names a dataset folder is matched and scored on the folder's
frames and ground truth, and scores what the render it came from scores."""

from __future__ import annotations

import json

import pytest

from experiments.cli import main
from experiments.harness.parameters import check_point, point_key
from experiments.harness.point import run_point

DEPTH_KEYS = ("depth_rms_m", "depth_rms_within_1_m")


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """(render point, its dataset folder) of a static and a dynamic scene, written by
    `activestereo render` from the same capture the point renders."""
    root = tmp_path_factory.mktemp("points")
    # render's --stripe-px and a point's stripe_px have one default (scaled with the projector)
    static = {"scene": "table", "scale": 0.25, "pattern": "snb", "wt": 3, "frames": 3}
    dynamic = {"scene": "table-moving", "scale": 0.25, "pattern": "snb", "wt": 3, "frames": 5}
    for name, p in (("static", static), ("dynamic", dynamic)):
        assert main(["render", p["scene"], "--pattern", "snb", "--scale", "0.25", "--frames",
                     str(p["frames"]), "--out", str(root / name), "--quiet"]) == 0
    return {"static": (static, root / "static"), "dynamic": (dynamic, root / "dynamic")}


def _same_scores(a: dict, b: dict) -> None:
    for key, value in a.items():
        if key in DEPTH_KEYS:  # calib.txt holds 10 significant digits of the rig
            assert b[key] == pytest.approx(value, rel=1e-6), key
        else:
            assert b[key] == value, key


@pytest.mark.parametrize("kind", ["static", "dynamic"])
def test_a_dataset_point_scores_what_its_render_scores(rendered, kind):
    params, folder = rendered[kind]
    from_render = run_point(params)
    from_folder = run_point({"dataset": str(folder), "wt": 3})
    assert from_folder["frames"] == from_render["frames"]
    regions = ["nonocc", "all"] + (["moving"] if kind == "dynamic" else [])
    for region in regions:
        _same_scores(from_render["metrics"][region], from_folder["metrics"][region])
    filled = from_folder["params"]
    assert filled["dataset"] == str(folder) and filled["scene"] is None
    assert filled["pattern"] is None and filled["optics"] is None  # rendered already


def test_start_picks_the_frames_of_a_static_dataset(rendered):
    _, folder = rendered["static"]
    one = run_point({"dataset": str(folder), "engine": "bm", "start": 2})
    assert one["frames"] == [2]
    with pytest.raises(ValueError, match="start: frames 2..4 of a 3-frame window"):
        run_point({"dataset": str(folder), "start": 2, "wt": 3})


def test_a_dataset_point_refuses_render_parameters_and_missing_folders(rendered, tmp_path):
    _, folder = rendered["static"]
    with pytest.raises(ValueError, match="^scene: applies to rendered points"):
        check_point({"dataset": str(folder), "scene": "wall"})
    with pytest.raises(ValueError, match="^dataset: no dataset folder"):
        check_point({"dataset": str(tmp_path / "nowhere")})
    with pytest.raises(ValueError, match="^start: applies to dataset points"):
        check_point({"scene": "wall", "start": 1})


def test_the_key_follows_the_folders_content(rendered, tmp_path):
    import shutil

    _, folder = rendered["static"]
    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    assert point_key({"dataset": str(copy)}) != point_key({"dataset": str(folder)})  # path
    before = point_key({"dataset": str(copy)})
    meta = json.loads((copy / "capture.json").read_text())
    meta["note"] = "edited"
    (copy / "capture.json").write_text(json.dumps(meta))
    assert point_key({"dataset": str(copy)}) != before
    # a render point's key does not change with the new parameters at their defaults
    assert point_key({"scene": "wall"}) == point_key({"scene": "wall", "start": 0})


def test_a_middlebury_2014_folder_scores_like_the_folder_it_was_made_from(rendered, tmp_path):
    """A Middlebury 2014 layout (im0/im1.png, disp0.pfm, calib.txt, no capture.json) made from
    frame 0 of a render scores what the render's own folder scores for that frame."""
    import shutil

    _, folder = rendered["static"]
    mb = tmp_path / "Table-perfect"
    mb.mkdir()
    shutil.copy(folder / "im0" / "0000.png", mb / "im0.png")
    shutil.copy(folder / "im1" / "0000.png", mb / "im1.png")
    shutil.copy(folder / "disp0GT.pfm", mb / "disp0.pfm")
    shutil.copy(folder / "calib.txt", mb / "calib.txt")
    ours = run_point({"dataset": str(folder), "engine": "bm"})
    # a folder without capture.json is foreign: its default cost is zncc, ours sad
    assert run_point({"dataset": str(mb), "engine": "bm"})["params"]["cost"] == "zncc"
    theirs = run_point({"dataset": str(mb), "engine": "bm", "cost": "sad"})
    assert theirs["frames"] == [0]
    _same_scores(ours["metrics"]["all"], theirs["metrics"]["all"])
    (mb / "disp0.pfm").unlink()
    with pytest.raises(FileNotFoundError, match="disp0.pfm in a Middlebury 2014 folder"):
        run_point({"dataset": str(mb), "engine": "bm"})


def test_a_folder_loaded_before_is_read_again_when_a_file_changes(rendered, tmp_path):
    """Points on one folder read it once per process, but an edited file is seen: the folder
    is read and checked again (here: its checksum no longer matches capture.json)."""
    import shutil

    _, folder = rendered["static"]
    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    first = run_point({"dataset": str(copy), "engine": "bm"})
    assert run_point({"dataset": str(copy), "engine": "bm"})["metrics"] == first["metrics"]
    shutil.copy(copy / "im1" / "0000.png", copy / "im0" / "0000.png")
    with pytest.raises(ValueError, match="0000.png"):
        run_point({"dataset": str(copy), "engine": "bm"})
