"""Sensor presets (sim.presets, `render --rig preset:NAME`, `activestereo presets`, a point's
``rig``): shipped devices whose numbers each have a source, rendered at their own size, and
what they show: depth error against distance beside the model users know, and the matching
chain beside OpenCV's SGBM on the same images."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

from experiments.cli import main
from sim.geometry import Rig
from sim.presets import PresetError, load_preset, number_paths, preset_names


def _flat(d, prefix=""):
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _flat(v, f"{prefix}.{k}")
    else:
        yield prefix, d


def _same_rig(a: Rig, b: Rig) -> bool:
    fa, fb = dict(_flat(a.to_dict())), dict(_flat(b.to_dict()))
    return fa.keys() == fb.keys() and all(
        (fa[k] is None and fb[k] is None) or np.allclose(np.asarray(fa[k], float),
                                                         np.asarray(fb[k], float), atol=1e-9)
        for k in fa if not isinstance(fa[k], str))


def test_every_shipped_preset_loads_with_a_source_for_every_number():
    assert {"paper", "d415-like", "d435-like"} <= set(preset_names())
    for name in preset_names():
        p = load_preset(name)
        paths = number_paths(p.record)
        assert paths and set(paths) <= set(p.sources), name
        assert all(p.sources[k].strip() for k in paths), name
        assert p.rig.left.width == p.record["rig"]["image_width"]


def test_the_presets_say_what_their_sources_say():
    """Each preset's rig against the datasheet numbers its sources quote: the field of view from
    the focal length, the baseline, the search range's nearest depth f B / (ndisp - 1)."""
    def hfov(rig):
        return math.degrees(2 * math.atan(rig.left.width / 2 / rig.left.f))

    d435, d415 = load_preset("d435-like"), load_preset("d415-like")
    assert hfov(d435.rig) == pytest.approx(87, abs=0.05) and d435.rig.baseline == 0.05
    assert hfov(d415.rig) == pytest.approx(65, abs=0.05) and d415.rig.baseline == 0.055
    assert (d435.rig.left.width, d435.rig.left.height) == (848, 480)
    assert (d415.rig.left.width, d415.rig.left.height) == (1280, 720)
    p = d435.rig.projector  # the 86 x 57 degree field of projection
    assert math.degrees(2 * math.atan(p.width / 2 / p.focal)) == pytest.approx(86, abs=0.05)
    assert math.degrees(2 * math.atan(p.height / 2 / p.focal)) == pytest.approx(57, abs=0.1)
    # the datasheet's minimum depth of the D415 at 1280 x 720: 0.45 m
    assert d415.rig.left.f * d415.rig.baseline / (d415.rig.ndisp - 1) == pytest.approx(0.45,
                                                                                       abs=0.02)
    # the lenses give the quoted focal lengths, 1.93 and 1.88 mm
    for preset, mm in ((d435, 1.93), (d415, 1.88)):
        lens = preset.optics.camera
        assert lens.focal_m(preset.rig.left.f, preset.rig.left.width) * 1e3 == pytest.approx(
            mm, abs=0.01)
    from sim.render.lens import Optics
    from sim.sensor import SensorModel

    paper = load_preset("paper")
    assert _same_rig(paper.rig, Rig.default())
    assert paper.sensor == SensorModel() and paper.optics == Optics()


@pytest.mark.parametrize("edit,message", [
    (lambda t: t.replace("engine: depth-camera", "engine: depth-camera\nflavour: mint"),
     "flavour is not a preset key"),
    (lambda t: t.replace("  rig.baseline_m:", "  rig.unsourced_baseline:"),
     "sources has no entry for rig.baseline_m"),
    (lambda t: t.replace("K1: [[446.8, 0, 423.5], [0, 446.8,", "K1: [[446.8, 0, 423.5], [0, 440,"),
     "K1 has fx = 446.8, fy = 440"),
    (lambda t: t.replace("  bits: 8", "  bits: 40"), "bits must be an integer 1..16"),
    (lambda t: t.replace("  n_dots: 13000", "  n_dots: -3"), "pattern_options"),
    (lambda t: t.replace("pattern: dots", "pattern: plaid"), "pattern is 'plaid'"),
    (lambda t: "rig: [1, 2", "not a YAML mapping"),
    (lambda t: t.replace("  baseline_m: 0.050", "  baseline_m: 0.050\n  D1: [-0.1, 0.01, 0, 0, 0]"),
     "rig is not rectified"),
    (lambda t: t.replace("  bits: 8", "  bits: 8\n  bits: 10"), "duplicate key"),
    (lambda t: t.replace('  rig.baseline_m: "datasheet: D435 baseline 50 mm"',
                         "  rig.baseline_m:"), "sources has no entry for rig.baseline_m"),
    (lambda t: t.replace("engine: depth-camera", "engine: bogus"),
     "engine 'bogus' is not a registered engine"),
])
def test_a_bad_preset_is_one_line(tmp_path, capsys, edit, message):
    src = load_preset("d435-like").path.read_text()
    bad = tmp_path / "mine.yaml"
    bad.write_text(edit(src))
    from experiments.harness.point_devices import load_checked_preset

    with pytest.raises(PresetError, match=message.replace("(", r"\(")):
        load_checked_preset(f"preset:{bad}")
    assert main(["render", "wall", "--rig", f"preset:{bad}", "--out", str(tmp_path / "o"),
                 "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message.split(" (")[0] in err[0], err
    assert not (tmp_path / "o").exists()


def test_an_unknown_preset_names_the_shipped_ones(tmp_path, capsys):
    assert main(["render", "wall", "--rig", "preset:d999", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "unknown preset 'd999'" in err and "d435-like" in err
    assert main(["render", "wall", "--rig", "preset:d435-like", "--scale", "0.5", "--out",
                 str(tmp_path / "o")]) == 2
    assert "fixes the rig" in capsys.readouterr().err


def test_render_through_a_preset_at_its_size(tmp_path):
    """The preset's rig, pattern, sensor and lenses reach the dataset; options override them;
    capture.json names the preset and the sha256 of its file."""
    out = tmp_path / "d435"
    assert main(["render", "wall", "--rig", "preset:d435-like", "--out", str(out),
                 "--quiet"]) == 0
    meta = json.loads((out / "capture.json").read_text())
    preset = load_preset("d435-like")
    assert meta["preset"] == {"name": "d435-like", "file": "d435-like.yaml",
                              "sha256": preset.sha256}
    assert meta["image_size"] == [848, 480]
    assert meta["patterns"]["family"] == "dots"
    assert meta["patterns"]["params"]["n_dots"] == preset.pattern_options["n_dots"]
    assert meta["sensor"]["exposure"] == preset.sensor.exposure
    assert meta["sensor"]["read_noise"] == preset.sensor.read_noise
    assert meta["render"]["optics"]["camera"]["f_number"] == 2.0
    assert _same_rig(Rig.from_dict(meta["rig"]), preset.rig)
    same = tmp_path / "same"  # naming the preset's own family keeps the preset's dots
    assert main(["render", "wall", "--rig", "preset:d435-like", "--pattern", "dots",
                 "--planes", "2", "--out", str(same), "--quiet"]) == 0
    params = json.loads((same / "capture.json").read_text())["patterns"]["params"]
    assert (params["n_dots"], params["speckle_looks"], params["n_planes"]) == (13000, 4, 2)
    other = tmp_path / "other"
    assert main(["render", "wall", "--rig", "preset:d435-like", "--pattern", "single-shot",
                 "--exposure", "100", "--camera-f-number", "8", "--out", str(other),
                 "--quiet"]) == 0
    meta = json.loads((other / "capture.json").read_text())
    assert meta["patterns"]["family"] == "snb-single-shot"
    assert meta["sensor"]["exposure"] == 100 and meta["sensor"]["ambient"] == 4
    assert meta["render"]["optics"]["camera"]["f_number"] == 8.0
    assert meta["patterns"]["stripe_px"] == 5  # 4 per 1024 projector px, as a point's
    from experiments.harness.parameters import check_point
    from experiments.harness.point import patterns_for_rig

    point = check_point({"scene": "wall", "rig": "preset:d435-like", "pattern": "single-shot"})
    assert patterns_for_rig("single-shot", preset.rig, stripe_px=point["stripe_px"]).stripe_px == 5


def test_the_presets_command_lists_and_writes_a_rig_file(tmp_path, capsys):
    assert main(["presets"]) == 0
    text = capsys.readouterr().out
    assert all(name in text for name in preset_names())
    rig_file = tmp_path / "d415.yaml"
    assert main(["presets", "d415-like", "--rig-file", str(rig_file)]) == 0
    text = capsys.readouterr().out
    assert "rig.baseline_m" in text and "datasheet: D415 baseline 55 mm" in text
    assert _same_rig(Rig.from_opencv_yaml(rig_file), load_preset("d415-like").rig)
    assert main(["presets", "d435-like", "--print-json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["numbers"]["optics.projector.f_number"]["value"] == "inf"
    assert main(["presets", "nope"]) == 2


def test_points_take_a_preset_keyed_by_its_bytes(tmp_path):
    from experiments.harness.parameters import check_point, point_key

    p = check_point({"scene": "wall", "rig": "preset:d435-like"})
    assert (p["pattern"], p["engine"], p["cost"], p["window"]) == ("dots", "depth-camera",
                                                                  "census", [7, 7])
    assert p["pattern_options"]["n_dots"] == 13000
    copy = tmp_path / "d435-like.yaml"
    shutil.copy(load_preset("d435-like").path, copy)
    key = point_key({"scene": "wall", "rig": "preset:d435-like"})
    assert point_key({"scene": "wall", "rig": f"preset:{copy}"}) == key  # same name and bytes
    copy.write_text(copy.read_text().replace("exposure: 400", "exposure: 300"))
    assert point_key({"scene": "wall", "rig": f"preset:{copy}"}) != key
    for bad, message in (({"scale": 0.5}, "scale: rig preset:d435-like fixes the rig"),
                         ({"rig": "preset:nope"}, "rig: unknown preset"),
                         ({"max_disp": 900}, "max_disp: 900 is not less than the image width "
                                             "848"),
                         ({"engine": "depth-camera", "cost": "sad"}, "cost: engine "
                                                                     "depth-camera's chain")):
        point = {"scene": "wall", "rig": "preset:d435-like", **bad}
        with pytest.raises(ValueError, match=message):
            check_point(point)
    merged = check_point({"scene": "wall", "rig": "preset:d435-like", "pattern": "dots",
                          "pattern_options": {"n_planes": 3}})["pattern_options"]
    assert merged["n_planes"] == 3 and merged["n_dots"] == 13000
    sharp = tmp_path / "sharp.yaml"
    text = load_preset("d435-like").path.read_text()
    head, _, tail = text.partition("optics:\n")
    sharp.write_text(head + "optics: sharp\n" + tail[tail.index("engine:"):])
    assert check_point({"scene": "wall", "rig": f"preset:{sharp}"})["optics"] == "sharp"
    # a point without a rig keeps its defaults (and its key: tests/test_sweep.py)
    plain = check_point({"scene": "wall"})
    assert (plain["pattern"], plain["engine"], plain["optics"]) == ("snb", "spacetime",
                                                                   "thin-lens")


def test_a_wall_at_a_distance_has_its_depth():
    """wall_distance_m: the ground truth of every lit pixel is the plane's depth (analytic)."""
    from experiments.harness.parameters import check_point
    from experiments.harness.point import render_point

    for z in (0.3, 2.5):
        p = check_point({"scene": "wall", "rig": "preset:d435-like", "wall_distance_m": z,
                         "noise": False})
        _, _, cap = render_point(p, cache=False)
        depth = cap.gt_left[0].depth
        assert np.isfinite(depth).mean() > 0.99
        np.testing.assert_allclose(depth[np.isfinite(depth)], z, rtol=1e-6)


def test_depth_error_follows_the_model_at_the_preset_size():
    """D435-like at 848 x 480 on a wall at 0.5, 1 and 2 m, exposure grown as z^2: the depth RMS
    of the right matches is z^2 s / (f B) within 15 % at every distance, with s fitted; and s is
    the disparity RMS measured directly (the model's premise)."""
    from experiments.harness.point import run_point

    preset = load_preset("d435-like")
    f_b = preset.rig.left.f * preset.rig.baseline
    rows = [run_point({"scene": "wall", "rig": "preset:d435-like", "wall_distance_m": z,
                       "exposure": 400 * (z / 1.5) ** 2})["metrics"]["nonocc"]
            for z in (0.5, 1.0, 2.0)]
    zs = np.array([0.5, 1.0, 2.0])
    rms = np.array([r["depth_rms_within_1_m"] for r in rows])
    s = np.mean(rms * f_b / zs ** 2)
    np.testing.assert_allclose(rms, zs ** 2 * s / f_b, rtol=0.15)
    direct = np.array([r["rms_within_1"] for r in rows])
    np.testing.assert_allclose(s, direct.mean(), rtol=0.05)
    assert all(r["coverage"] > 0.9 and r["bad_1_0"] < 0.02 for r in rows)


def test_the_matching_chain_beside_opencv_sgbm_on_a_preset_render(tmp_path):
    """depth-camera and cv2.StereoSGBM (7x7 blocks) on the same D435-like render of `table`:
    both estimate most pixels within a pixel (measured: ours 92.3 % correct at 93.7 %
    coverage, SGBM 92.6 %)."""
    out = tmp_path / "table"
    assert main(["render", "table", "--rig", "preset:d435-like", "--out", str(out),
                 "--quiet"]) == 0
    scores = {}
    for engine, extra in (("depth-camera", []), ("opencv-sgbm", ["--window", "7x7"])):
        pfm, js = tmp_path / f"{engine}.pfm", tmp_path / f"{engine}.json"
        assert main(["match", str(out), "--engine", engine, "--pfm", str(pfm), *extra]) == 0
        assert main(["eval", str(out), str(pfm), "--json", str(js)]) == 0
        record = json.loads(js.read_text())
        scores[engine] = record.get("nonocc") or record["results"][0]["nonocc"]
    for s in scores.values():
        assert s["coverage"] > 0.9 and s["bad_1_0"] < 0.03
    assert abs(scores["depth-camera"]["correct"] - scores["opencv-sgbm"]["correct"]) < 0.03


def _wall_row(z, rms_m, exposure=None, rig="preset:d435-like"):
    from experiments.harness.parameters import check_point

    params = check_point({"scene": "wall", "rig": rig, "wall_distance_m": z,
                          "exposure": exposure})
    return {"status": "ok", "params": params,
            "metrics": {"nonocc": {"coverage": 0.95, "bad_1_0": 0.01, "rms_within_1": 0.2,
                                   "depth_rms_within_1_m": rms_m}}}


def test_the_depth_error_analysis_fits_the_model():
    """Rows that follow z^2 s / (f B) exactly give back s and "holds"; rows that grow as z^3
    do not hold; an auto-exposure series is named by its rule."""
    from experiments.paper.analyses.depth_cameras import (
        depth_error_markdown,
        depth_error_table,
    )

    preset = load_preset("d435-like")
    f_b = preset.rig.left.f * preset.rig.baseline
    zs = (0.3, 1.0, 3.0)
    exact = [_wall_row(z, z * z * 0.13 / f_b) for z in zs]
    cubic = [_wall_row(z, z ** 3 * 0.13 / f_b, exposure=50 * z * z) for z in zs]
    table = depth_error_table(exact + cubic)
    by_rule = {s["exposure"].split(" (")[0]: s for s in table["series"]}
    fixed = by_rule["fixed exposure"]
    assert fixed["subpixel_px"] == pytest.approx(0.13) and fixed["holds"]
    assert fixed["worst"] == pytest.approx(0.0, abs=1e-12)
    grown = by_rule["exposure = 50 z^2"]
    assert not grown["holds"] and grown["worst"] > 0.5
    apart = depth_error_table(exact + [{**r, "params": {**r["params"], "engine": "sgm"}}
                                       for r in exact])
    assert len(apart["series"]) == 2 and {"engine" in s["rig"] for s in apart["series"]} == {
        True}
    text = depth_error_markdown(table)
    assert "0.130 px" in text and "the model holds" in text and "does not hold" in text


def test_a_preset_casts_one_pattern_whatever_the_noise_seed(tmp_path):
    """The presets pin their dots (pattern_options seed): --seed draws the noise alone; a
    point's pattern_options seed does the same, and a family without random bits refuses
    one."""
    from experiments.harness.parameters import check_point

    metas = []
    for seed in (0, 5):
        out = tmp_path / f"s{seed}"
        assert main(["render", "wall", "--rig", "preset:d435-like", "--seed", str(seed),
                     "--out", str(out), "--quiet"]) == 0
        metas.append(json.loads((out / "capture.json").read_text()))
    assert metas[0]["patterns"]["sha256"] == metas[1]["patterns"]["sha256"]
    assert metas[0]["files"]["im0.png"] != metas[1]["files"]["im0.png"]  # other noise
    p = check_point({"scene": "wall", "pattern": "dots", "pattern_options": {"seed": 3},
                     "seed": 9, "scale": 0.25})
    assert p["pattern_options"] == {"seed": 3} and p["seed"] == 9
    with pytest.raises(ValueError, match="snb has no random bits"):
        check_point({"scene": "wall", "pattern": "snb", "pattern_options": {"seed": 3}})
