"""A real pair that a package ships (real:motorcycle, from scikit-image): the Middlebury folder
it becomes, read back by the commands; the default cost on foreign datasets."""

import json
import sys
import time

import numpy as np
import pytest

from experiments.cli import main
from experiments.harness import bench, parameters, point_datasets, real_pairs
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
    and the one-thread, busy and quiet-rounds settings time and record what they say."""
    from experiments.harness import point as runner

    suite = tmp_path / "real-tiny.yaml"
    suite.write_text(
        "name: real-tiny\nrepeats: 2\nsettings: {busy: 1, one_thread: true, quiet_rounds: true}\n"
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
    quiet = t["quiet"]  # the same rounds with the spinner stopped
    assert len(quiet["ms_all"]) == 2 and quiet["ratio_to"]["opencv-bm"] > 0
    for ref in ("opencv-bm", "opencv-sgbm"):
        assert t["worsening_to"][ref] == pytest.approx(t["ratio_to"][ref]
                                                       / quiet["ratio_to"][ref])
    assert "one-thread" not in next(r for r in record["results"]
                                    if r["engine"] == "sgbm")["timing"]["ratio_to"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads Linux's /proc")
def test_busy_processes_stop_and_start_again():
    """The spinners beside a benchmark stop (state T) when paused, for the quiet rounds, and
    spin again (R) when resumed."""
    from experiments.harness.benchmarks import beside_busy_processes

    def states(spinners):
        out = []
        for p in spinners.processes:
            with open(f"/proc/{p.pid}/stat") as f:
                out.append(f.read().rsplit(")", 1)[1].split()[0])
        return out

    with beside_busy_processes(2) as spinners:
        spinners.pause()
        assert states(spinners) == ["T", "T"]
        spinners.resume()
        time.sleep(0.2)
        assert set(states(spinners)) <= {"R"}
    assert all(p.poll() is not None for p in spinners.processes)  # killed after


def test_quiet_rounds_need_busy_processes(tmp_path):
    suite = tmp_path / "q.yaml"
    suite.write_text(
        "name: q\nsettings: {quiet_rounds: true}\n"
        "grid:\n  case: [{name: motorcycle, dataset: 'real:motorcycle'}]\n"
        "  engine:\n    - {name: cv-bm, engine: opencv-bm, window: [5, 5]}\n"
        "    - {name: sgbm, engine: opencv-sgbm, window: [5, 5]}\n")
    with pytest.raises(Exception, match="set busy: 1"):
        bench.load_suite(str(suite))
