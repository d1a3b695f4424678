"""A real pair that a package ships (real:motorcycle, from scikit-image): the Middlebury folder
it becomes, read back by the commands; the default cost on foreign datasets."""

import json

import numpy as np
import pytest

from experiments.cli import main
from experiments.harness import parameters, point_datasets, real_pairs
from sim.dataset import load_dataset
from sim.dataset.foreign import load_ground_truth

skimage_data = pytest.importorskip("skimage.data")


@pytest.fixture(scope="module")
def motorcycle(tmp_path_factory):
    return real_pairs.real_pair_folder("motorcycle", tmp_path_factory.mktemp("cache"))


def test_the_folder_holds_what_scikit_image_ships(motorcycle):
    left, right, disp = skimage_data.stereo_motorcycle()
    gt = load_ground_truth(motorcycle)
    assert gt.disparity.shape == disp.shape == (500, 741)
    known = np.isfinite(disp)
    assert np.array_equal(np.isfinite(gt.disparity), known)
    assert np.array_equal(gt.disparity[known], disp[known].astype(np.float32))
    ds = load_dataset(motorcycle)
    grey = (0.299 * left[..., 0] + 0.587 * left[..., 1] + 0.114 * left[..., 2]) / 255
    assert np.abs(ds.left[0] - grey).max() < 1.5 / 255  # OpenCV's rounded grey of the colours
    # the calibration skimage's docstring gives for the down-sampled images
    assert ds.calib["cam0"][0, 0] == pytest.approx(994.978)
    assert ds.calib["cam1"][0, 2] - ds.calib["cam0"][0, 2] == pytest.approx(31.086)
    assert ds.calib["baseline"] == pytest.approx(193.001) and ds.ndisp == 64
    assert disp[known].max() < ds.ndisp
    # written once: a second call finds it and leaves no temporary folder beside it
    assert real_pairs.real_pair_folder("motorcycle", motorcycle.parent.parent) == motorcycle
    assert [p.name for p in motorcycle.parent.iterdir()] == [motorcycle.name]


def test_unknown_pair_is_one_line():
    with pytest.raises(ValueError, match="unknown real pair 'nope'; the shipped ones are "
                                         "real:motorcycle"):
        real_pairs.real_pair_folder("nope")


def test_foreign_datasets_default_to_zncc_and_renders_to_sad(motorcycle, tmp_path):
    assert point_datasets.default_cost(None) == "sad"
    assert point_datasets.default_cost(motorcycle) == "zncc"
    (tmp_path / "capture.json").write_text("{}")
    assert point_datasets.default_cost(tmp_path) == "sad"
    p = parameters.check_point({"dataset": str(motorcycle), "engine": "sgm"})
    assert p["cost"] == "zncc"
    # engines that fix their cost keep it; a cost given is kept
    assert parameters.check_point({"dataset": str(motorcycle), "engine": "opencv-sgbm"}
                                  )["cost"] == "sad"
    assert parameters.check_point({"dataset": str(motorcycle), "engine": "bm", "cost": "sad"}
                                  )["cost"] == "sad"
    assert parameters.check_point({"scene": "wall", "engine": "bm"})["cost"] == "sad"


def test_match_on_a_real_pair_says_its_default_cost_and_beats_sad(motorcycle, tmp_path, capsys,
                                                                  monkeypatch):
    """On Motorcycle the default (zncc) block matcher gets fewer pixels wrong than SAD (real
    views differ in exposure), and eval reads the result against the folder's GT."""
    monkeypatch.setattr(real_pairs, "real_pair_folder", lambda name, cache_dir=None: motorcycle)
    scores = {}
    for cost in (None, "sad"):
        out = tmp_path / f"{cost}.pfm"
        extra = [] if cost is None else ["--cost", cost]
        assert main(["match", "real:motorcycle", "--engine", "bm", "--pfm", str(out), *extra]
                    ) == 0
        err = capsys.readouterr().err
        assert ("cost zncc, the default on a dataset activestereo did not render" in err) == (
            cost is None)
        report = tmp_path / f"{cost}.json"
        assert main(["eval", "real:motorcycle", str(out), "--json", str(report)]) == 0
        scores[cost] = json.loads(report.read_text())
    bad = {c: s["all"]["bad_1_0"] for c, s in scores.items()}
    assert bad[None] < bad["sad"]


def test_a_benchmark_case_can_be_a_real_pair(tmp_path):
    """A dataset case is loaded, not rendered; each entry scores as the point runner does,
    and the one-thread and busy settings time and record what they say."""
    from experiments.harness import point as runner

    suite = tmp_path / "real-tiny.yaml"
    suite.write_text(
        "name: real-tiny\nrepeats: 2\nsettings: {busy: 1, one_thread: true}\n"
        "grid:\n  case: [{name: motorcycle, dataset: 'real:motorcycle'}]\n"
        "  engine:\n    - {name: bm, engine: bm, window: [5, 5]}\n"
        "    - {name: cv-bm, engine: opencv-bm, window: [5, 5]}\n"
        "    - {name: sgbm, engine: opencv-sgbm, window: [5, 5]}\n")
    out = tmp_path / "r.json"
    assert main(["bench", str(suite), "--json", str(out), "--quiet"]) == 0
    record = json.loads(out.read_text())
    bm = next(r for r in record["results"] if r["engine"] == "bm")
    assert bm["params"]["cost"] == "zncc"
    row = runner.run_point(bm["params"])
    assert bm["metrics"]["all"] == json.loads(json.dumps(row["metrics"]["all"])
                                              .replace("NaN", "null"))
    t = bm["timing"]
    assert t["ratio_to"]["one-thread"] > 0 and len(t["ms_all"]) == 2 and t["free_cores"] >= 1
    assert "one-thread" not in next(r for r in record["results"]
                                    if r["engine"] == "sgbm")["timing"]["ratio_to"]
