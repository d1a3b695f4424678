"""`activestereo eval` on many maps: folders, globs and --pairs, the frame rule of dynamic
datasets, pooling over frames, the CSV / Markdown summary, one line per map that cannot be
scored, and the foreign layouts (Middlebury 2014, KITTI). Every number is checked against a
brute-force loop over the pixels written from docs/evaluation.md's definitions."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from PIL import Image
from test_dataset import synthetic_capture

from experiments.cli import main
from experiments.evaluation.registry import summary_keys
from sim.dataset import write_dataset, write_kitti_disparity
from sim.io import write_calib_txt, write_pfm, write_png

THRESHOLDS = (0.5, 1.0, 2.0, 4.0)


def reference(ests, gts, selected, thresholds=THRESHOLDS):
    """Brute force, pixel by pixel, over one or more frames: the evaluated pixels are those
    selected with finite GT; an estimate is missing if not finite or |d| > W."""
    n_eval, errors = 0, []
    for est, gt, sel in zip(ests, gts, selected, strict=True):
        width = est.shape[1]
        for e, g, s in zip(est.ravel().tolist(), gt.ravel().tolist(), sel.ravel().tolist(),
                           strict=True):
            if not s or not math.isfinite(g):
                continue
            n_eval += 1
            if math.isfinite(e) and abs(e) <= width:
                errors.append(e - g)
    out = {"n_evaluated": n_eval, "n_estimated": len(errors),
           "coverage": len(errors) / n_eval if n_eval else math.nan}
    for t in thresholds:
        key = f"bad_{float(t)}".replace(".", "_")
        out[key] = sum(abs(e) > t for e in errors) / len(errors) if errors else 1.0
    out["rms"] = math.sqrt(sum(e * e for e in errors) / len(errors)) if errors else math.inf
    out["avgerr"] = sum(abs(e) for e in errors) / len(errors) if errors else math.inf
    return out


def assert_matches(result, ref):
    for key, value in ref.items():
        assert result[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key


def noisy(gt, seed):
    """gt plus errors of 0, +-0.3, 0.7, 1.5 and -3 px, and 5 % holes (NaN), seeded."""
    rng = np.random.default_rng(seed)
    est = gt + rng.choice([0.0, 0.3, -0.3, 0.7, 1.5, -3.0], gt.shape).astype(np.float32)
    est[rng.random(gt.shape) < 0.05] = np.nan
    return np.where(np.isfinite(gt), est, 7.0).astype(np.float32)


@pytest.fixture(scope="module")
def dynamic(tmp_path_factory):
    """A 3-frame dynamic dataset of ours (160 x 120, the GT moves per frame), its capture, and
    maps/0000.pfm .. 0002.pfm, each its frame's GT with seeded errors and holes."""
    root = tmp_path_factory.mktemp("dynamic")
    cap = synthetic_capture(3, dynamic=True)
    ds = write_dataset(cap, root / "datasets" / "dyn")
    ests = [noisy(cap.gt_left[f].disparity, seed=f) for f in range(3)]
    for f, est in enumerate(ests):
        write_pfm(root / "maps" / "dyn" / f"{f:04d}.pfm", est)
    return {"root": root, "ds": ds, "cap": cap, "ests": ests, "maps": root / "maps" / "dyn"}


def frame_truth(cap, f):
    g = cap.gt_left[f]
    return g.disparity, g.evaluated


def run(argv, capsys):
    """(exit status, stdout lines, stderr lines) of ``activestereo ARGV`` in process."""
    capsys.readouterr()
    status = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return status, captured.out.splitlines(), captured.err.splitlines()


# ------------------------------------------------------------------------- the frame rule


def test_a_map_named_by_its_frame_scores_against_that_frame(dynamic, tmp_path, capsys):
    cap, est = dynamic["cap"], dynamic["ests"][2]
    status, out, _ = run(["eval", dynamic["ds"], dynamic["maps"] / "0002.pfm",
                          "--json", tmp_path / "r.json"], capsys)
    assert status == 0
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["frame"] == 2 and r["frame_from"] == "file name"
    gt2, sel2 = frame_truth(cap, 2)
    assert_matches(r["nonocc"], reference([est], [gt2], [sel2]))
    assert_matches(r["all"], reference([est], [gt2], [np.ones_like(sel2)]))
    assert out[0].startswith("frame 2 of ") and "0002.pfm" in out[0]
    # the same map scored against frame 0 is far worse: that is what a silent frame 0 gave
    gt0, sel0 = frame_truth(cap, 0)
    wrong = reference([est], [gt0], [sel0])
    assert wrong["bad_1_0"] > r["nonocc"]["bad_1_0"] + 0.3
    status, _, err = run(["eval", dynamic["ds"], dynamic["maps"] / "0002.pfm", "--frame", "0",
                          "--print-json"], capsys)
    assert status == 0 and any("named as frame 2; --frame 0" in line for line in err)


def test_a_map_without_a_frame_number_on_a_dynamic_dataset_is_refused(dynamic, tmp_path,
                                                                      capsys):
    write_pfm(tmp_path / "snb_wt3.pfm", dynamic["ests"][0])
    status, out, err = run(["eval", dynamic["ds"], tmp_path / "snb_wt3.pfm"], capsys)
    assert status == 2 and out == [] and len(err) == 1
    assert err[0].startswith("activestereo eval: error: ")
    assert "snb_wt3.pfm" in err[0] and "--frame N" in err[0] and "0012.pfm" in err[0]
    write_pfm(tmp_path / "0007.pfm", dynamic["ests"][0])
    status, _, err = run(["eval", dynamic["ds"], tmp_path / "0007.pfm"], capsys)
    assert status == 2 and "named as frame 7" in err[0] and "0..2" in err[0]
    # with --frame it is scored against that frame
    status, _, _ = run(["eval", dynamic["ds"], tmp_path / "snb_wt3.pfm", "--frame", "0",
                        "--json", tmp_path / "r.json"], capsys)
    r = json.loads((tmp_path / "r.json").read_text())
    assert status == 0 and r["frame"] == 0 and r["frame_from"] == "--frame"
    gt0, sel0 = frame_truth(dynamic["cap"], 0)
    assert_matches(r["nonocc"], reference([dynamic["ests"][0]], [gt0], [sel0]))


# -------------------------------------------------------- a folder: per frame and pooled


def _check_folder_results(r, dynamic):
    cap, ests = dynamic["cap"], dynamic["ests"]
    assert [m["frame"] for m in r["maps"]] == [0, 1, 2]
    for f, m in enumerate(r["maps"]):
        gt, sel = frame_truth(cap, f)
        assert m["estimate"].endswith(f"{f:04d}.pfm")
        assert_matches(m["nonocc"], reference([ests[f]], [gt], [sel]))
    (pooled,) = r["pooled"]
    assert pooled["frames"] == [0, 1, 2] and len(pooled["maps"]) == 3
    truths = [frame_truth(cap, f) for f in range(3)]
    assert_matches(pooled["nonocc"], reference(ests, [t for t, _ in truths],
                                               [s for _, s in truths]))
    assert_matches(pooled["all"], reference(ests, [t for t, _ in truths],
                                            [np.ones_like(s) for _, s in truths]))
    assert pooled["nonocc"]["n_frames"] == 3 and r["failed"] == []


def test_a_folder_of_per_frame_maps_is_scored_per_frame_and_pooled(dynamic, tmp_path, capsys):
    status, out, err = run(["eval", dynamic["ds"], dynamic["maps"], "--json",
                            tmp_path / "r.json", "--summary", tmp_path / "scores"], capsys)
    assert status == 0 and err == []
    r = json.loads((tmp_path / "r.json").read_text())
    _check_folder_results(r, dynamic)
    # one line per map and mask, then the pooled ones, the legend and what was written
    scored = [line for line in out if " px evaluated" in line]
    assert len(scored) == 8
    assert scored[0].startswith(f"{dynamic['maps'] / '0000.pfm'} [frame 0] nonocc: ")
    assert scored[6].startswith(f"{dynamic['maps']}/ [frames 0..2 pooled] nonocc: ")
    pooled = r["pooled"][0]["nonocc"]
    assert f"coverage {100 * pooled['coverage']:.1f} %" in scored[6]
    assert f"rms {pooled['rms']:.3f} px" in scored[6]
    assert any("scores.csv" in line and "scores.md" in line for line in out)


def test_a_quoted_glob_gives_the_same_maps(dynamic, tmp_path, capsys):
    status, _, _ = run(["eval", dynamic["ds"], f"{dynamic['maps']}/*.pfm", "--json",
                        tmp_path / "r.json"], capsys)
    assert status == 0
    _check_folder_results(json.loads((tmp_path / "r.json").read_text()), dynamic)
    status, _, err = run(["eval", dynamic["ds"], f"{dynamic['maps']}/*.pgm"], capsys)
    assert status == 2 and "no file matches this pattern" in err[0]


def test_the_summary_table(dynamic, tmp_path, capsys):
    status, _, _ = run(["eval", dynamic["ds"], dynamic["maps"], "--json", tmp_path / "r.json",
                        "--summary", tmp_path / "scores.csv", "--thresholds", "1,3"], capsys)
    assert status == 0
    r = json.loads((tmp_path / "r.json").read_text())
    with open(tmp_path / "scores.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    builtin = ["coverage", "bad_1_0", "bad_3_0", "rms", "avgerr", "depth_rms_m"]
    # the registry's summary metrics, the built-in ones first (a metric added to the registry
    # adds its column after them)
    metric_columns = list(summary_keys((1.0, 3.0)))
    assert metric_columns[:len(builtin)] == builtin
    assert list(rows[0]) == ["dataset", "map", "frame", "n_frames", "region", "n_evaluated",
                             "n_estimated", *metric_columns]
    entries = [(m, str(m["frame"]), 1) for m in r["maps"]]
    entries += [(p, "0..2", 3) for p in r["pooled"]]
    expected = [(e, frame, n, mask) for e, frame, n in entries for mask in ("nonocc", "all")]
    assert len(rows) == len(expected) == 8
    for row, (entry, frame, n, mask) in zip(rows, expected, strict=True):
        res = entry[mask]
        assert (row["map"], row["frame"], row["n_frames"], row["region"]) == \
            (entry["estimate"], frame, str(n), mask)
        assert row["dataset"] == str(dynamic["ds"])
        assert int(row["n_evaluated"]) == res["n_evaluated"]
        for key in ("coverage", "bad_1_0", "bad_3_0", "rms", "avgerr", "depth_rms_m"):
            assert float(row[key]) == res[key], key  # full precision
    md = (tmp_path / "scores.md").read_text().splitlines()
    header = md.index(next(line for line in md if line.startswith("| dataset")))
    assert md[header].startswith("| dataset | map | frame | frames | region | evaluated px | "
                                 "estimated px | coverage % | bad-1 % | bad-3 % | rms px | "
                                 "avgerr px | depth rms m |")
    assert md[header].count("|") == 8 + len(metric_columns)
    body = md[header + 2:]
    assert len(body) == 8
    pooled = r["pooled"][0]["nonocc"]
    cells = [c.strip() for c in body[6].strip("|").split("|")]
    assert cells[1:5] == [f"{dynamic['maps']}/", "0..2", "3", "nonocc"]
    assert cells[7:13] == [f"{100 * pooled['coverage']:.1f}",
                           f"{100 * pooled['bad_1_0']:.1f}", f"{100 * pooled['bad_3_0']:.1f}",
                           f"{pooled['rms']:.3f}", f"{pooled['avgerr']:.3f}",
                           f"{pooled['depth_rms_m']:.4f}"]


# ---------------------------------------------- static datasets, failures, several datasets


def middeval3(root, gt, mask=None, *, calib=True):
    """A MiddEval3-style folder: disp0GT.pfm, optional mask0nocc.png and calib.txt."""
    h, w = gt.shape
    write_pfm(root / "disp0GT.pfm", gt)
    if mask is not None:
        write_png(root / "mask0nocc.png", mask)
    if calib:
        k = np.array([[100.0, 0, (w - 1) / 2], [0, 100.0, (h - 1) / 2], [0, 0, 1]])
        write_calib_txt(root / "calib.txt", {"cam0": k, "cam1": k, "doffs": 0.0,
                                             "baseline": 100.0, "width": w, "height": h,
                                             "ndisp": 16})
    return root


@pytest.fixture
def static(tmp_path):
    rng = np.random.default_rng(11)
    gt = rng.uniform(2, 12, (12, 16)).astype(np.float32)
    gt[0] = np.inf
    mask = np.where(rng.random(gt.shape) < 0.8, 255, 128).astype(np.uint8)
    mask[0] = 0
    ds = middeval3(tmp_path / "mev3", gt, mask)
    maps = tmp_path / "maps"
    for i in range(2):
        write_pfm(maps / f"algo{i}.pfm", noisy(gt, seed=20 + i))
    return {"ds": ds, "gt": gt, "mask": mask, "maps": maps}


def test_maps_that_cannot_be_scored_get_one_line_each(static, tmp_path, capsys):
    gt = static["gt"]
    maps = static["maps"]
    write_pfm(maps / "small.pfm", np.zeros((12, 15), np.float32))
    (maps / "garbage.pfm").write_bytes(b"P5 not a pfm" * 10)
    write_pfm(maps / "holes.pfm", np.full(gt.shape, np.nan, np.float32))
    status, out, err = run(["eval", static["ds"], maps, "--summary", tmp_path / "s",
                            "--json", tmp_path / "r.json"], capsys)
    assert status == 2
    skipped = [line for line in err if line.startswith("skipped: ")]
    assert len(skipped) == 2
    assert any("small.pfm" in line and "15x12" in line and "16x12" in line for line in skipped)
    assert any("garbage.pfm" in line and "not a PFM" in line for line in skipped)
    assert any("holes.pfm" in line and "no pixel holds a disparity" in line for line in err)
    assert err[-1] == ("activestereo eval: error: 2 of 5 maps could not be scored (the "
                       "'skipped:' lines above); the others were scored")
    r = json.loads((tmp_path / "r.json").read_text())
    assert sorted(m["estimate"].rsplit("/", 1)[1] for m in r["maps"]) == \
        ["algo0.pfm", "algo1.pfm", "holes.pfm"]
    assert sorted(f["estimate"].rsplit("/", 1)[1] for f in r["failed"]) == \
        ["garbage.pfm", "small.pfm"]
    holes = next(m for m in r["maps"] if m["estimate"].endswith("holes.pfm"))
    assert holes["nonocc"]["coverage"] == 0.0 and holes["nonocc"]["rms"] is None  # inf
    for m in r["maps"]:
        if m["estimate"].endswith("algo0.pfm"):
            from sim.io import read_pfm

            est = read_pfm(maps / "algo0.pfm")
            assert_matches(m["nonocc"], reference([est], [gt], [static["mask"] == 255]))
            assert m["frame"] == 0 and m["frame_from"] == "static"
    assert len((tmp_path / "s.csv").read_text().splitlines()) == 1 + 3 * 2
    assert len([line for line in out if " px evaluated" in line]) == 6


def test_error_map_takes_one_map_only(static, tmp_path, capsys):
    status, _, err = run(["eval", static["ds"], static["maps"], "--error-map",
                          tmp_path / "e.png"], capsys)
    assert status == 2 and len(err) == 1 and "--error-map" in err[0] and "2 maps" in err[0]
    assert not (tmp_path / "e.png").exists()


def test_a_dataset_folder_is_no_folder_of_maps(static, capsys):
    status, _, err = run(["eval", static["ds"], static["ds"]], capsys)
    assert status == 2 and len(err) == 1 and "is a folder with a dataset" in err[0]


def test_summary_prefix_that_is_a_folder(static, tmp_path, capsys):
    status, _, err = run(["eval", static["ds"], static["maps"], "--summary", tmp_path], capsys)
    assert status == 2 and "--summary" in err[0] and "is a folder" in err[0]


def test_pairs_file_scores_several_datasets(static, dynamic, tmp_path, capsys):
    pairs = tmp_path / "pairs.txt"
    rel_ds = static["ds"].relative_to(tmp_path)
    pairs.write_text(f"# dataset, then its maps\n{rel_ds} maps/algo0.pfm 'maps/algo1.pfm'\n\n"
                     f"{dynamic['ds']} {dynamic['maps']}/000[12].pfm  # two frames\n")
    status, out, _ = run(["eval", "--pairs", pairs, "--summary", tmp_path / "s", "--json",
                          tmp_path / "r.json"], capsys)
    assert status == 0
    r = json.loads((tmp_path / "r.json").read_text())
    assert [m["dataset"] for m in r["maps"]] == [str(static["ds"])] * 2 + [str(dynamic["ds"])] * 2
    assert [m["frame"] for m in r["maps"]] == [0, 0, 1, 2]
    assert r["pooled"][0]["frames"] == [1, 2]
    cap, ests = dynamic["cap"], dynamic["ests"]
    truths = [frame_truth(cap, f) for f in (1, 2)]
    assert_matches(r["pooled"][0]["nonocc"],
                   reference(ests[1:], [t for t, _ in truths], [s for _, s in truths]))
    assert any(" vs " in line and str(dynamic["ds"]) in line for line in out)
    rows = list(csv.DictReader(open(tmp_path / "s.csv", newline="")))
    assert {row["dataset"] for row in rows} == {str(static["ds"]), str(dynamic["ds"])}


@pytest.mark.parametrize("text, message", [
    ("just-one-path\n", ":1: a line is DATASET ESTIMATE"),
    ("# nothing\n\n", "lists no dataset"),
    ("mev3 'unclosed\n", ":1: No closing quotation"),
    ("mev3 maps/none.pfm\n", ":1: ", ),
])
def test_malformed_pairs_files(static, tmp_path, capsys, text, message):
    (tmp_path / "pairs.txt").write_text(text)
    status, _, err = run(["eval", "--pairs", tmp_path / "pairs.txt"], capsys)
    assert status == 2 and len(err) == 1 and message in err[0] and "pairs.txt" in err[0]


def test_pairs_and_positional_arguments_are_not_mixed(static, tmp_path, capsys):
    (tmp_path / "pairs.txt").write_text("mev3 maps\n")
    status, _, err = run(["eval", static["ds"], static["maps"], "--pairs",
                          tmp_path / "pairs.txt"], capsys)
    assert status == 2 and "not both" in err[0]


# ---------------------------------------------------------------------- foreign layouts


def test_middlebury_2014_folder_without_mask_is_scored(tmp_path, capsys):
    """The user's report: a folder with disp0.pfm and no mask was refused."""
    gt = np.random.default_rng(4).uniform(5, 40, (10, 64)).astype(np.float32)
    gt[2, 3] = np.inf
    root = tmp_path / "Motorcycle-perfect"
    write_pfm(root / "disp0.pfm", gt)
    write_pfm(root / "disp1.pfm", gt)
    k = np.array([[3979.911, 0, 31.5], [0, 3979.911, 4.5], [0, 0, 1]])
    write_calib_txt(root / "calib.txt", {"cam0": k, "cam1": k, "doffs": 124.343,
                                         "baseline": 193.001, "width": 64, "height": 10,
                                         "ndisp": 280})
    est = noisy(gt, seed=5)
    write_pfm(tmp_path / "est.pfm", est)
    status, _, _ = run(["eval", root, tmp_path / "est.pfm", "--json", tmp_path / "r.json"],
                       capsys)
    assert status == 0
    r = json.loads((tmp_path / "r.json").read_text())
    assert "nonocc" not in r and r["ground_truth"]["layout"] == "middlebury2014"
    assert_matches(r["all"], reference([est], [gt], [np.ones(gt.shape, bool)]))
    # depth through Z = f B / (d + doffs), from calib.txt
    ok = np.isfinite(gt) & np.isfinite(est)
    fb = 3979.911 * 0.193001
    dz = fb / (est[ok].astype(np.float64) + 124.343) - fb / (gt[ok].astype(np.float64) + 124.343)
    assert r["all"]["depth_rms_m"] == pytest.approx(math.sqrt(np.mean(dz * dz)), rel=1e-9)
    status, _, err = run(["eval", root, tmp_path / "est.pfm", "--region", "nonocc"], capsys)
    assert status == 2 and "--region all" in err[0]


def test_kitti_ground_truth_file_with_png_and_pfm_estimates(tmp_path, capsys):
    rng = np.random.default_rng(9)
    h, w = 9, 80
    occ = rng.integers(3 * 256, 60 * 256, (h, w)).astype(np.uint16)
    occ[0] = 0
    noc = occ.copy()
    noc[:, :3] = 0
    for folder, raw in (("disp_occ_0", occ), ("disp_noc_0", noc)):
        (tmp_path / folder).mkdir()
        Image.fromarray(raw).save(tmp_path / folder / "000004_10.png")
    gt = np.where(occ == 0, np.nan, occ / 256.0)
    est = gt + rng.choice([0.0, 1.0 / 256, -2.0, 4.5], gt.shape)
    est[1, 5] = np.nan
    est = np.round(est * 256) / 256  # >= 1 px and on the 1/256 grid: a KITTI PNG stores it
    write_kitti_disparity(tmp_path / "000004_10.png", est)
    write_pfm(tmp_path / "000004_10.pfm", est.astype(np.float32))
    results = []
    for name in ("000004_10.png", "000004_10.pfm"):
        status, _, _ = run(["eval", tmp_path / "disp_occ_0" / "000004_10.png", tmp_path / name,
                            "--json", tmp_path / "r.json"], capsys)
        assert status == 0
        results.append(json.loads((tmp_path / "r.json").read_text()))
    png, pfm = results
    nonocc = noc > 0
    assert_matches(png["nonocc"], reference([est], [gt], [nonocc]))
    assert_matches(png["all"], reference([est], [gt], [np.ones_like(nonocc)]))
    assert "depth_rms_m" not in png["all"]  # KITTI has no calib.txt
    assert png["ground_truth"] == {"layout": "kitti", "nonocc_mask": "disp_noc_0/000004_10.png"}
    for mask in ("nonocc", "all"):
        for key in ("n_estimated", "coverage", "bad_1_0", "rms", "d1", "d1_total"):
            assert png[mask][key] == pfm[mask][key]


def test_a_file_dataset_must_be_a_kitti_png(static, tmp_path, capsys):
    status, _, err = run(["eval", static["maps"] / "algo0.pfm", static["maps"] / "algo1.pfm"],
                         capsys)
    assert status == 2 and "is a file" in err[0] and "KITTI" in err[0]


def test_a_dataset_that_cannot_be_read(static, tmp_path, capsys):
    """Alone it stops the command in one line; in --pairs its maps are skipped, the other
    datasets' maps scored."""
    (tmp_path / "nogt").mkdir()
    status, out, err = run(["eval", tmp_path / "nogt", static["maps"]], capsys)
    assert status == 2 and out == [] and len(err) == 1
    assert "nogt: no ground truth disparity" in err[0]
    nomask = middeval3(tmp_path / "nomask", static["gt"])
    status, out, err = run(["eval", nomask, static["maps"], "--region", "nonocc"], capsys)
    assert status == 2 and len(err) == 1 and "--region all" in err[0]
    (tmp_path / "pairs.txt").write_text("nogt maps\nmev3 maps\n")
    status, out, err = run(["eval", "--pairs", tmp_path / "pairs.txt", "--json",
                            tmp_path / "r.json"], capsys)
    assert status == 2
    assert err[0].startswith("skipped: --pairs ") and "pairs.txt:1: " in err[0]
    assert err[-1].startswith("activestereo eval: error: 2 of 4 maps could not be scored")
    r = json.loads((tmp_path / "r.json").read_text())
    assert [m["dataset"] for m in r["maps"]] == [str(static["ds"])] * 2
    assert len([line for line in out if " px evaluated" in line]) == 4
