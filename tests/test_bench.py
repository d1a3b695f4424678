"""The point runner, external engines, `bench` and `compare`, on tiny renders."""

from __future__ import annotations

import json
import math
import re
import sys
import textwrap

import numpy as np
import pytest

import scenes
import stereo
from experiments.cli import main
from experiments.evaluation.metrics import evaluate_disparity, evaluate_frames
from experiments.harness import bench, compare, parameters
from experiments.harness import point as runner
from sim.geometry import Rig
from sim.render import render_capture

TINY = 0.2  # 128 x 96 cameras


# ---- points ---------------------------------------------------------------------------------

@pytest.mark.parametrize("params, words", [
    ({"stripe": 3}, "unknown parameter 'stripe'"),
    ({"scene": "tabel"}, "scene: unknown scene 'tabel'"),
    ({"scene": "nowhere/room.yaml"}, "scene: no scene file"),
    ({"wt": "x"}, "wt: expected an integer"),
    ({"wt": 2.5}, "wt: expected an integer"),
    ({"scale": 0}, "scale: expected a number > 0"),
    ({"noise": 1}, "noise: expected true or false"),
    ({"projector_offset": [0, 1]}, "projector_offset: expected a list of 3 numbers"),
    ({"pattern": "zebra"}, "pattern: unknown family 'zebra'"),
    ({"cost": "xor"}, "cost: unknown cost 'xor'"),
    ({"engine": "nope"}, "unknown engine 'nope'"),
    ({"engine": "bm", "wt": 3}, "wt: engine 'bm' matches one frame"),
    ({"engine": "bm", "engine_options": {"window": [3, 3]}}, "engine_options"),
    ({"spp": 3}, "spp: expected a perfect square"),
    ({"scene": "table", "wall_slant_deg": 10}, "only for scene 'wall'"),
    ({"frames": 2, "wt": 3}, "frames: 2 frames cannot fill a window of wt = 3"),
    ({"window": [4, 3]}, "window: the x size 4 is even"),
    ({"scale": 0.1, "max_disp": 64}, "max_disp: 64 is not less than the image width 64"),
    ({"frames": 5, "score_from": 5}, "score_from: frame 5 but only 5 frames"),
    ({"optics": "blurry"}, "optics: expected thin-lens or sharp"),
    ({"optics": "sharp", "camera_psf": 0.5}, "camera_psf: applies to optics thin-lens"),
    ({"projector_psf": -1}, "projector_psf: expected a finite number >= 0"),
    ({"focus_m": 0.001}, "focus_m: Optics.camera.focus_m = 0.001 m is inside"),
])
def test_check_point_refuses_with_one_line(params, words):
    with pytest.raises(ValueError) as err:
        parameters.check_point(params)
    assert words in str(err.value)
    assert "\n" not in str(err.value)


def test_point_key_follows_the_scene_file(tmp_path):
    """An edited scene file is a new point (a resumed sweep must not keep its old rows)."""
    import yaml

    from scenes.builtin import builtin_spec

    path = tmp_path / "room.yaml"
    path.write_text(yaml.safe_dump(builtin_spec("wall")))
    before = parameters.point_key({"scene": str(path)})
    spec = builtin_spec("wall")
    spec["objects"][0]["albedo"] = 0.5
    path.write_text(yaml.safe_dump(spec))
    assert parameters.point_key({"scene": str(path)}) != before


def test_check_point_fills_defaults_and_keys_are_stable():
    p = parameters.check_point({"engine": "bm"})
    assert p["wt"] == 1 and p["window"] == [5, 5]
    q = parameters.check_point({})
    assert q["wt"] == parameters.SPACETIME_DEFAULT_WT and q["window"] == [5, 3]
    assert list(p) == list(parameters.PARAMETERS)
    assert parameters.point_key({"engine": "bm"}) == parameters.point_key({"engine": "bm", "wt": 1})
    assert parameters.point_key({"engine": "bm"}) != parameters.point_key({"engine": "sgm"})


def test_sharp_points_keep_their_keys_and_lens_parameters_reach_the_render():
    """optics sharp is how every point was rendered before thin lenses: its key is the old
    one (the parameters added since left out); thin-lens lens settings render other images."""
    import hashlib

    p = parameters.check_point({"optics": "sharp"})
    legacy = {k: v for k, v in p.items() if k not in parameters.LATER_PARAMETERS}
    text = json.dumps(legacy, sort_keys=True, separators=(",", ":"))
    assert parameters.point_key({"optics": "sharp"}) == hashlib.sha256(text.encode()).hexdigest()[:16]
    assert parameters.point_key({}) != parameters.point_key({"optics": "sharp"})
    assert parameters.point_key({"projector_psf": 0.5}) != parameters.point_key({})
    from sim.render.lens import LENS_SETTINGS, Optics  # thin-lens points: keyed by the lenses

    assert parameters.LENS_PARAMETERS == tuple(LENS_SETTINGS)  # the parameters are the settings

    d = Optics()
    assert parameters.point_key({"camera_psf": d.camera.psf_px,
                             "projector_psf": d.projector.psf_px}) == parameters.point_key({})
    optics = parameters.optics_of(parameters.check_point({"projector_psf": 0.5, "focus_m": 2.0}))
    assert optics.projector.psf_px == 0.5 and optics.camera.focus_m == 2.0 == \
        optics.projector.focus_m
    assert parameters.optics_of(parameters.check_point({"optics": "sharp"})) is None
    base = {"scene": "wall", "scale": TINY, "noise": False}
    images = {}
    for extra in ({"optics": "sharp"}, {}, {"projector_psf": 3.0}):
        _, _, cap = runner.render_point(parameters.check_point({**base, **extra}), cache=False)
        images[json.dumps(extra)] = cap.left.astype(np.int32)
    a, b, c = images.values()
    assert not np.array_equal(a, b) and not np.array_equal(b, c)
    # a wider projector PSF lowers the stripes' contrast
    assert np.std(c) < np.std(b)


def test_run_point_equals_the_hand_pipeline():
    """run_point's scores = render_capture + spacetime_match + evaluate_disparity by hand."""
    row = runner.run_point({"scene": "table", "scale": TINY, "pattern": "snb", "wt": 3})
    rig = Rig.default(TINY)
    pats = runner.patterns_for_rig("snb", rig, seed=0)
    cap = render_capture(scenes.load_scene("table"), rig, pats, n_frames=3, seed=0)
    left, right = (c.astype(np.float32) / 255 for c in (cap.left, cap.right))
    disp = stereo.spacetime_match(left, right, rig.ndisp, window=(5, 3, 3))
    g = cap.gt_left[0]
    gt = np.where(np.isfinite(g.disparity), g.disparity, np.nan).astype(np.float32)
    ref = evaluate_disparity(disp, gt, g.mask(), calib=rig.calib())
    for region in ("nonocc", "all"):
        for key in ("coverage", "bad_1_0", "rms", "n_evaluated"):
            assert row["metrics"][region][key] == pytest.approx(ref[region][key], rel=1e-12)
        assert row["metrics"][region]["correct"] == pytest.approx(
            1 - ref[region]["totbad_1_0"], rel=1e-12)
    assert row["frames"] == [0] and row["status"] == "ok"
    json.dumps(row, allow_nan=True)  # plain data


def test_run_point_dynamic_pools_the_scored_frames():
    """A moving scene: frames score_from.. each matched over its trailing window, pooled."""
    p = {"scene": "table-moving", "scale": TINY, "pattern": "random", "wt": 2, "frames": 5,
         "score_from": 3}
    row = runner.run_point(p)
    assert row["frames"] == [3, 4]
    assert "moving" in row["metrics"]
    rig = Rig.default(TINY)
    cap = render_capture(scenes.load_scene("table-moving", frames=5), rig,
                         runner.patterns_for_rig("random", rig, seed=0), n_frames=5, seed=0)
    left, right = (c.astype(np.float32) / 255 for c in (cap.left, cap.right))
    ests = np.stack([stereo.spacetime_match(left[f - 1:f + 1], right[f - 1:f + 1], rig.ndisp,
                                            window=(5, 3, 2)) for f in (3, 4)])
    gts = np.stack([np.where(np.isfinite(cap.gt_left[f].disparity), cap.gt_left[f].disparity,
                             np.nan) for f in (3, 4)]).astype(np.float32)
    masks = np.stack([cap.gt_left[f].mask() for f in (3, 4)])
    ref = evaluate_frames(ests, gts, masks, calib=rig.calib())["nonocc"]
    assert row["metrics"]["nonocc"]["bad_1_0"] == pytest.approx(ref["bad_1_0"], rel=1e-12)
    assert row["metrics"]["nonocc"]["n_evaluated"] == ref["n_evaluated"]


def test_projector_roll_turns_the_stripes():
    """Rolled 90 degrees, the projector's vertical stripes light the wall in horizontal bands:
    the image varies along y instead of x. The projector stays where it was."""
    rolled = Rig.default(TINY, projector_roll_deg=90)
    plain = Rig.default(TINY)
    centre = lambda p: -p.R.T @ p.t  # noqa: E731
    np.testing.assert_allclose(centre(rolled.projector), centre(plain.projector), atol=1e-12)
    for rig, along, across in ((plain, 1, 0), (rolled, 0, 1)):
        pats = runner.patterns_for_rig("snb", rig)
        cap = render_capture(scenes.load_scene("wall"), rig, pats, n_frames=1)
        img = cap.radiance_left[0][10:-10, 10:-10]
        assert np.abs(np.diff(img, axis=along)).mean() > 5 * np.abs(
            np.diff(img, axis=across)).mean()


def test_slanted_wall_depth_follows_the_slant():
    """wall_slant_deg turns the wall about the vertical through (x, z) = (0.137, 1.5) m: GT
    depth along the centre row lies on z = 1.5 - (x - 0.137) tan(slant)."""
    slant = math.radians(30)
    p = parameters.check_point({"scale": TINY, "wall_slant_deg": 30})
    _, rig, cap = runner.render_point(p)
    row = cap.gt_left[0].depth[cap.shape[0] // 2]
    cx, f = rig.left.K[0, 2], rig.left.K[0, 0]
    a = (np.arange(row.size) - cx) / f  # the ray x = a z
    z = (1.5 + 0.137 * math.tan(slant)) / (1 + a * math.tan(slant))
    ok = np.isfinite(row)
    assert ok.sum() > 0.8 * row.size
    np.testing.assert_allclose(row[ok], z[ok], rtol=1e-4)


# ---- external engines -----------------------------------------------------------------------

ENGINE_MODULE = """
import numpy as np
import stereo

def match(left, right, max_disp, window=(5, 5), lr_check=True):
    return stereo.block_match(left[0], right[0], max_disp, window=tuple(window[:2]),
                              lr_check=lr_check)
"""

ENGINE_SCRIPT = """
import sys
import numpy as np
import cv2
import stereo
from sim.io import write_pfm

left, right, out, ndisp = sys.argv[1:5]
l = cv2.imread(left, cv2.IMREAD_UNCHANGED).astype(np.float32) / 255
r = cv2.imread(right, cv2.IMREAD_UNCHANGED).astype(np.float32) / 255
write_pfm(out, stereo.block_match(l, r, int(ndisp), window=(5, 5)))
"""


@pytest.fixture
def external(tmp_path, monkeypatch):
    (tmp_path / "my_engine.py").write_text(textwrap.dedent(ENGINE_MODULE))
    (tmp_path / "my_engine_cli.py").write_text(textwrap.dedent(ENGINE_SCRIPT))
    monkeypatch.chdir(tmp_path)
    monkeypatch.delitem(sys.modules, "my_engine", raising=False)
    return tmp_path


def test_external_engines_score_like_the_builtin(external):
    """module:function and cmd: engines running block_match give the bm engine's scores."""
    base = {"scene": "slanted", "scale": TINY, "pattern": "single-shot", "window": [5, 5]}
    ref = runner.run_point({**base, "engine": "bm"})
    fn = runner.run_point({**base, "engine": "my_engine:match"})
    cmd = runner.run_point({**base, "engine": f"cmd:{sys.executable} my_engine_cli.py {{left}} "
                                              "{right} {out} {max_disp}"})
    no_lr = runner.run_point({**base, "engine": "my_engine:match", "lr_check": False})
    assert no_lr["metrics"]["nonocc"]["coverage"] > ref["metrics"]["nonocc"]["coverage"]
    for row in (fn, cmd):
        for key in ("coverage", "bad_1_0", "rms", "n_estimated"):
            assert row["metrics"]["nonocc"][key] == ref["metrics"]["nonocc"][key]


def test_match_with_external_engines_then_eval_equals_builtin(external, capsys):
    """`match --engine module:function` and `--engine cmd:...` write the PFM that `match --engine
    bm` writes (same options), so `eval` scores them the same."""
    ds = external / "ds"
    assert main(["render", "slanted", "--pattern", "single-shot", "--scale", str(TINY),
                 "--out", str(ds), "--quiet"]) == 0
    runs = {"bm": ["--engine", "bm", "--window", "5x5"],
            "fn": ["--engine", "my_engine:match"],
            "cmd": ["--engine", f"cmd:{sys.executable} my_engine_cli.py {{left}} {{right}} "
                                    "{out} {max_disp}"]}
    scores = {}
    for name, opts in runs.items():
        out = external / f"{name}.pfm"
        assert main(["match", str(ds), "--pfm", str(out), *opts]) == 0
        capsys.readouterr()
        assert main(["eval", str(ds), str(out), "--print-json"]) == 0
        scores[name] = json.loads(capsys.readouterr().out)["nonocc"]
    assert scores["fn"] == scores["bm"] == scores["cmd"]


@pytest.mark.parametrize("engine, words", [
    ("no_such_module:fn", "cannot import 'no_such_module'"),
    ("my_engine:nothing", "has no 'nothing'"),
    ("cmd:prog {left} {right}", "has no {out}"),
    ("cmd:prog {lft} {out}", "unknown placeholder"),
])
def test_external_engine_errors_are_one_line(external, engine, words):
    with pytest.raises(ValueError) as err:
        parameters.check_point({"engine": engine})
    assert words in str(err.value) and "\n" not in str(err.value)


def test_failing_command_engine_names_the_status(external):
    p = {"scene": "wall", "scale": TINY, "engine": f"cmd:{sys.executable} -c "
         "\"import sys; sys.exit('no luck')\" {out}"}
    with pytest.raises(ValueError, match="exited with status 1: no luck"):
        runner.run_point(p)


# ---- bench and compare ----------------------------------------------------------------------

SUITE = """
name: tiny
description: two cases, four engines
repeats: 2
fixed: {scale: 0.2}
grid:
  case:
    - {name: wall-snb, scene: wall, pattern: snb}
    - {name: slanted-single-shot, scene: slanted, pattern: single-shot}
  engine:
    - {name: st, engine: spacetime, window: [5, 3]}
    - {name: bm, engine: bm, window: [5, 5]}
    - {name: cv-bm, engine: opencv-bm, window: [5, 5]}
    - {name: sgbm, engine: opencv-sgbm, window: [5, 5]}
"""


@pytest.fixture(scope="module")
def tiny_results(tmp_path_factory):
    root = tmp_path_factory.mktemp("bench")
    (root / "tiny.yaml").write_text(SUITE)
    out = root / "results.json"
    assert main(["bench", str(root / "tiny.yaml"), "--out", str(out), "--quiet",
                 "--history", str(root / "history.jsonl")]) == 0
    return root, out


def test_bench_scores_each_engine_like_run_point(tiny_results):
    _, out = tiny_results
    record = json.loads(out.read_text())
    assert {(r["case"], r["engine"]) for r in record["results"]} == {
        (c, e) for c in ("wall-snb", "slanted-single-shot")
        for e in ("st", "bm", "cv-bm", "sgbm")}
    for r in record["results"]:
        row = runner.run_point(r["params"])
        assert r["metrics"] == json.loads(json.dumps(row["metrics"]).replace("NaN", "null"))
        t = r["timing"]
        assert len(t["ms_all"]) == 2 and t["ms_min"] <= t["ms_median"]
        assert t["ratio_to"]["opencv-sgbm"] == pytest.approx(
            t["ms_median"] / next(q["timing"]["ms_median"] for q in record["results"]
                                  if q["case"] == r["case"] and q["engine"] == "sgbm"))
        assert t["ratio_min_to"]["opencv-bm"] == pytest.approx(
            t["ms_min"] / next(q["timing"]["ms_min"] for q in record["results"]
                               if q["case"] == r["case"] and q["engine"] == "cv-bm"))
        if r["engine"] in ("cv-bm", "sgbm"):  # a reference against itself
            ref = {"cv-bm": "opencv-bm", "sgbm": "opencv-sgbm"}[r["engine"]]
            assert t["ratio_to"][ref] == t["ratio_min_to"][ref] == 1.0
        # W x H x disparities x frames per window / median time (s)
        n_disp = r["params"]["max_disp"] or Rig.default(TINY).ndisp
        assert t["hypotheses_per_s"] == pytest.approx(
            128 * 96 * n_disp * r["params"]["wt"] / (t["ms_median"] / 1e3), rel=1e-9)
        assert r["params"]["wt"] == (3 if r["engine"] == "st" else 1)
    # independent of the runner: the bm entry on the wall by hand (render, block_match, score)
    bm = next(r for r in record["results"] if r["case"] == "wall-snb" and r["engine"] == "bm")
    rig = Rig.default(TINY)
    cap = render_capture(scenes.load_scene("wall"), rig, runner.patterns_for_rig("snb", rig),
                         n_frames=1, seed=0)
    disp = stereo.block_match(cap.left[0].astype(np.float32) / 255,
                              cap.right[0].astype(np.float32) / 255, rig.ndisp, window=(5, 5))
    g = cap.gt_left[0]
    ref = evaluate_disparity(disp, np.where(np.isfinite(g.disparity), g.disparity, np.nan)
                             .astype(np.float32), g.mask(), calib=rig.calib())["nonocc"]
    assert bm["metrics"]["nonocc"]["bad_1_0"] == pytest.approx(ref["bad_1_0"], rel=1e-12)
    assert bm["metrics"]["nonocc"]["n_estimated"] == ref["n_estimated"]
    assert record["suite"] == "tiny" and record["mitsuba_variant"]
    assert record["machine"]["cores"] >= 1
    assert record["format"] == 2 and record["kind"] == "engines"
    assert record["references"] == ["opencv-bm", "opencv-sgbm"]
    assert record["config"]["grid"]["engine"][0] == {"name": "st", "engine": "spacetime",
                                                     "window": [5, 3]}


ONE_CASE_SUITE = """
name: one-case
description: a spatial and a space-time engine on one case
repeats: 1
fixed: {scale: 0.2}
grid:
  case:
    - {name: wall-snb, scene: wall, pattern: snb}
  engine:
    - {name: bm, engine: bm, window: [5, 5]}
    - {name: st, engine: spacetime, window: [5, 3]}
    - {name: cv-bm, engine: opencv-bm, window: [5, 5]}
    - {name: sgbm, engine: opencv-sgbm, window: [5, 5]}
"""


def test_bench_renders_one_capture_for_spatial_and_spacetime_engines(tmp_path, capsys):
    """Issue 24: each frame's noise is its own, so the spatial engines match frame 0 of the
    space-time capture (the scores equal those of their own one-frame renders: the tiny
    suite's test compares every entry with run_point)."""
    (tmp_path / "one.yaml").write_text(ONE_CASE_SUITE)
    out = tmp_path / "r.json"
    assert main(["bench", str(tmp_path / "one.yaml"), "--out", str(out), "--history",
                 str(tmp_path / "h.jsonl")]) == 0
    said = capsys.readouterr()
    assert "rendered 1 capture(s)" in said.out + said.err
    record = json.loads(out.read_text())
    bm = next(r for r in record["results"] if r["engine"] == "bm")
    assert bm["metrics"] == json.loads(json.dumps(runner.run_point(bm["params"])["metrics"])
                                       .replace("NaN", "null"))


def test_bench_history_is_appended_and_plotted(tiny_results):
    root, _ = tiny_results
    lines = (root / "history.jsonl").read_text().splitlines()
    assert len(lines) == 1
    assert "wall-snb/st" in json.loads(lines[0])["results"]
    assert (root / "history.png").stat().st_size > 1000


def test_compare_passes_identical_and_fails_worse(tiny_results, tmp_path, capsys):
    _, out = tiny_results
    assert main(["compare", str(out), str(out)]) == 0
    record = json.loads(out.read_text())
    record["results"][1]["metrics"]["nonocc"]["correct"] -= 0.02  # 2 points worse
    worse = tmp_path / "worse.json"
    worse.write_text(json.dumps(record))
    capsys.readouterr()
    assert main(["compare", str(worse), str(out), "--markdown", str(tmp_path / "c.md")]) == 1
    text = capsys.readouterr().out
    assert "REGRESSION" in text and record["results"][1]["engine"] in text
    assert "**1 regression(s)**" in (tmp_path / "c.md").read_text()
    # a looser tolerance lets it pass
    (tmp_path / "tol.yaml").write_text("accuracy: {correct: 0.03}\n")
    assert main(["compare", str(worse), str(out), "--tolerances", str(tmp_path / "tol.yaml")]) == 0


def test_compare_says_when_it_compared_no_speed(tiny_results, tmp_path, capsys):
    """A result without timings compares its accuracy and says that speed was not compared."""
    _, out = tiny_results
    record = json.loads(out.read_text())
    for r in record["results"]:
        r.pop("timing", None)
    untimed = tmp_path / "untimed.json"
    untimed.write_text(json.dumps(record))
    capsys.readouterr()
    assert main(["compare", str(untimed), str(out)]) == 0
    assert f"note: speed not compared: no timings in {untimed}" in capsys.readouterr().out
    assert main(["compare", str(out), str(out)]) == 0
    assert "speed not compared" not in capsys.readouterr().out


def test_compare_lower_is_better_metrics():
    """rms and bad-1 regress when they grow, improve when they shrink, beyond tolerance."""
    def record(rms, bad):
        return {"machine": {"cores": 2}, "results": [
            {"case": "c", "engine": "e", "metrics": {"nonocc": {"rms": rms, "bad_1_0": bad}}}]}

    def verdicts(new, base):
        return {c.metric: c.verdict for c in compare.compare(new, base)}

    assert verdicts(record(0.60, 0.020), record(0.50, 0.010)) == {
        "rms": "regression", "bad_1_0": "regression"}
    assert verdicts(record(0.40, 0.004), record(0.50, 0.010)) == {
        "rms": "improvement", "bad_1_0": "improvement"}
    assert verdicts(record(0.52, 0.012), record(0.50, 0.010)) == {
        "rms": "within tolerance", "bad_1_0": "within tolerance"}


@pytest.mark.parametrize("text, words", [
    ("speed: {references: opencv-sgbm}\n", "speed.references: expected a list"),
    ("speed: [1]\n", "speed: expected a mapping"),
    ("accuracy: [correct]\n", "accuracy: expected a mapping"),
    ("accuracy: {correct: -1}\n", "accuracy.correct: expected a finite number >= 0"),
    ("speed: {ratios: 1}\n", "speed: unknown key 'ratios'"),
])
def test_bad_tolerances_are_one_line(tmp_path, text, words):
    (tmp_path / "t.yaml").write_text(text)
    with pytest.raises(ValueError) as err:
        compare.load_tolerances(tmp_path / "t.yaml")
    assert words in str(err.value) and "\n" not in str(err.value)


def test_compare_speed_rule():
    def record(ratio, cores=2):
        return {"machine": {"cores": cores}, "results": [
            {"case": "c", "engine": "e", "metrics": {"nonocc": {"correct": 0.9}},
             "timing": {"ratio_min_to": {"opencv-sgbm": ratio}}}]}

    def verdict(new, base):
        return [c.verdict for c in compare.compare(new, base) if c.kind == "speed"][0]

    assert verdict(record(1.4), record(1.0)) == "within tolerance"
    assert verdict(record(1.6), record(1.0)) == "regression"
    assert verdict(record(0.6), record(1.0)) == "improvement"
    assert verdict(record(3.0, cores=16), record(1.0)) == "not compared"


def _timed_record(ratios: dict, *, noise: float = 0.0, rounds: int = 5, free: int = 2,
                  case: str = "c"):
    """A record of engines with the given ratios to opencv-sgbm (and the reference itself)."""
    results = [{"case": case, "engine": e, "metrics": {},
                "timing": {"ratio_min_to": {"opencv-sgbm": r}, "rounds": rounds,
                           "ratio_noise_to": {"opencv-sgbm": noise}, "free_cores": free}}
               for e, r in ratios.items()]
    results.append({"case": case, "engine": "opencv-sgbm", "metrics": {},
                    "timing": {"ratio_min_to": {"opencv-sgbm": 1.0}, "free_cores": free}})
    return {"machine": {"cores": 2}, "references": ["opencv-bm", "opencv-sgbm"],
            "results": results}


def _speed(changes, engine):
    return next(c for c in changes if c.kind == "speed" and c.engine == engine)


def test_compare_calls_speed_only_beyond_the_measured_noise():
    """ln(1.8) = 0.59: a change a tolerance of x1.5 calls, unless the rounds' spread makes it
    noise (3 standard errors of the two medians: 3 x 1.2533 x sigma x sqrt(2 / 5))."""
    base = _timed_record({"e": 1.0}, noise=0.05)
    assert _speed(compare.compare(_timed_record({"e": 1.8}, noise=0.05), base),
                  "e").verdict == "regression"
    # sigma 0.3: 3 x 1.2533 x 0.3 x sqrt(0.4) = 0.713 > 0.59: noise
    noisy = _timed_record({"e": 1.8}, noise=0.3)
    assert _speed(compare.compare(noisy, _timed_record({"e": 1.0}, noise=0.3)),
                  "e").verdict == "within tolerance"
    # the bar is max(ln 1.5, 3 x error): ln 1.8 = 0.588 passes it below error 0.196
    assert compare.speed_verdict(1.0, 1.8, 0.5, 0.195) == "regression"
    assert compare.speed_verdict(1.0, 1.8, 0.5, 0.197) == "within tolerance"
    assert compare.speed_verdict(1.0, 1 / 1.8, 0.5) == "improvement"


def test_compare_takes_out_a_case_wide_shift_and_judges_it_apart():
    """OpenCV ran 1.7x slower in the new run: every ratio falls alike and nothing is called;
    one engine twice as slow on top of it is still caught."""
    engines = {"a": 0.5, "b": 1.0, "c": 2.0, "d": 3.0, "e": 4.0}
    base = _timed_record(engines, noise=0.02)
    shifted = _timed_record({k: v / 1.7 for k, v in engines.items()}, noise=0.02)
    changes = compare.compare(shifted, base)
    assert all(_speed(changes, k).verdict in ("within tolerance", "unchanged")
               for k in engines)
    shared = _speed(changes, compare.ALL_ENGINES)
    assert shared.new == pytest.approx(1 / 1.7) and shared.verdict == "within tolerance"
    slowed = dict(engines, c=2 * engines["c"])
    changes = compare.compare(_timed_record({k: v / 1.7 for k, v in slowed.items()},
                                            noise=0.02), base)
    assert _speed(changes, "c").verdict == "regression"
    assert _speed(changes, "c").new == pytest.approx(4.0)  # 2x after the shift is taken out
    assert [k for k in engines if _speed(changes, k).regression] == ["c"]
    # every engine 3x slower: the shared row fails (x2.5 tolerance)
    changes = compare.compare(_timed_record({k: 3 * v for k, v in engines.items()}), base)
    assert _speed(changes, compare.ALL_ENGINES).verdict == "regression"


def test_compare_skips_speed_when_other_cores_were_free():
    base = _timed_record({"e": 1.0, "f": 1.0}, free=2)
    changes = compare.compare(_timed_record({"e": 3.0, "f": 1.0}, free=1), base)
    assert {_speed(changes, k).verdict for k in "ef"} == {"not compared"}
    assert "2 speed numbers not" in compare.changes_text(changes)
    # the references' speed against each other is OpenCV's: not compared at all
    assert not [c for c in changes if c.kind == "speed" and c.engine == "opencv-sgbm"]


def test_timing_spread_of_interleaved_rounds():
    """ratio_noise_to: 1.4826 x MAD of ln(t_i / ref_i); a reference that slows with the
    engine in the same rounds adds no spread."""
    from experiments.harness.benchmarks import timing

    t = timing([1.0, 2.0, 4.0], {"ref": [1.0, 2.0, 4.0], "flat": [1.0, 1.0, 1.0]}, free_cores=2)
    assert t["ratio_noise_to"]["ref"] == 0.0
    assert t["ratio_noise_to"]["flat"] == pytest.approx(1.4826 * math.log(2))
    assert t["ms_mad"] == pytest.approx(1000.0) and t["rounds"] == 3 and t["free_cores"] == 2


SLOWDOWN_SUITE = """
name: slowdown
description: one case at half size, timed in five rounds
repeats: 5
fixed: {scale: 0.5}
grid:
  case: [{name: wall-snb, scene: wall, pattern: snb}]
  engine:
    - {name: st, engine: spacetime, window: [5, 3]}
    - {name: bm, engine: bm, window: [5, 5]}
    - {name: cv-bm, engine: opencv-bm, window: [5, 5]}
    - {name: sgbm, engine: opencv-sgbm, window: [5, 5]}
"""


def _plain_and_slowed_runs(tmp_path, monkeypatch):
    """(suite, plain results, results with bm's timed matching run 8 times) of
    SLOWDOWN_SUITE; the slowdown hook stays set. The other test may take a core in one run
    and not the other, which the gate rightly refuses to compare: here both runs count as
    having both cores. 8x, not the 2x the gate is built to catch on a quiet machine: a test
    running beside this one moved the ratios of engines that were not slowed by up to 4x
    between the two runs (in 2-4 of 9 tries beside the stereo tests)."""
    monkeypatch.setattr("stereo.numba_policy.free_cores", lambda: 2)
    suite = tmp_path / "slowdown.yaml"
    suite.write_text(SLOWDOWN_SUITE)
    plain, slow = tmp_path / "plain.json", tmp_path / "slow.json"
    assert main(["bench", str(suite), "--json", str(plain), "--quiet"]) == 0
    monkeypatch.setenv("ACTIVESTEREO_BENCH_SLOWDOWN", "bm=8")
    assert main(["bench", str(suite), "--json", str(slow), "--quiet"]) == 0
    return suite, plain, slow


def test_a_deliberate_slowdown_is_caught(tmp_path, monkeypatch):
    """The test hook that runs one engine's timed matching 8 times is a speed regression of
    that engine, and its ratio moves more than twice as much as the other engine's. (That no
    other engine is called on a quiet machine is measured, not tested: another test beside
    this one can slow one run: docs/benchmarks.md.)"""
    suite, plain, slow = _plain_and_slowed_runs(tmp_path, monkeypatch)
    changes = {c.engine: c for c in compare.compare(compare.load_results(slow),
                                                    compare.load_results(plain))
               if c.kind == "speed" and c.metric == "min time / opencv-sgbm"}
    assert changes["bm"].verdict == "regression"
    moved = {e: c.new / c.base for e, c in changes.items()}
    assert moved["bm"] > 2 * moved["st"]
    monkeypatch.setenv("ACTIVESTEREO_BENCH_SLOWDOWN", "bm=x")
    assert main(["bench", str(suite), "--json", str(tmp_path / "x.json"), "--quiet"]) == 2
    assert not (tmp_path / "x.json").exists()


def test_recheck_keeps_only_a_slowdown_that_repeats(tmp_path, monkeypatch, capsys):
    """compare --recheck: an 8x slowdown that is still on when the case is re-timed stays a
    regression (exit 1, a real re-timing); one that was a moment's (the re-timing is the
    plain run's record: the timings are the test's, not the machine's, which another test
    beside this one can slow) is "not repeated", exit 0."""
    _, plain, slow = _plain_and_slowed_runs(tmp_path, monkeypatch)
    capsys.readouterr()
    # the slowdown is still on: both re-timings repeat it
    assert main(["compare", str(slow), str(plain), "--recheck", "2"]) == 1
    out = capsys.readouterr()
    assert "re-timing them (2/2)" in out.err
    assert re.search(r"wall-snb\s+bm\s.*REGRESSION", out.out)
    # the slowdown was a moment's: the re-timing runs at full speed, as the plain run did
    from experiments.harness import bench

    retimed = []
    monkeypatch.setattr(bench, "retime", lambda record, cases, **_: retimed.append(cases)
                        or compare.load_results(plain))
    assert main(["compare", str(slow), str(plain), "--recheck", "1"]) == 0
    out = capsys.readouterr().out
    assert retimed == [["wall-snb"]]
    assert re.search(r"wall-snb\s+bm\s.*not repeated", out) and "REGRESSION" not in out
    assert re.search(r"\d speed change\(s\) not repeated when re-timed", out)
    # without re-timing the first run's verdict stands
    assert main(["compare", str(slow), str(plain)]) == 1


def test_recheck_refuses_a_changed_suite(tmp_path, monkeypatch):
    """A re-timing must time the same work: a suite file edited since the run is refused."""
    monkeypatch.setattr("stereo.numba_policy.free_cores", lambda: 2)
    suite = tmp_path / "slowdown.yaml"
    suite.write_text(SLOWDOWN_SUITE)
    run = tmp_path / "run.json"
    assert main(["bench", str(suite), "--json", str(run), "--quiet"]) == 0
    suite.write_text(SLOWDOWN_SUITE.replace("repeats: 5", "repeats: 3"))
    from experiments.harness.bench import retime

    with pytest.raises(ValueError, match="changed since the results were written"):
        retime(compare.load_results(run), ["wall-snb"])


def test_confirm_keeps_what_every_recheck_repeats():
    first = [compare.Change("a", "e", "-", "t", 1.0, 2.0, 0.5, "speed", "regression"),
             compare.Change("b", "e", "-", "t", 1.0, 0.4, 0.5, "speed", "improvement"),
             compare.Change("a", "e", "all", "correct", 0.9, 0.8, 0.005, "accuracy",
                            "regression")]
    again = [compare.Change("a", "e", "-", "t", 1.0, 2.1, 0.5, "speed", "regression"),
             compare.Change("b", "e", "-", "t", 1.0, 0.9, 0.5, "speed", "within tolerance")]
    assert compare.called_cases(first) == ["a", "b"]
    kept = compare.confirm(first, [again, again])
    assert [c.verdict for c in kept] == ["regression", compare.NOT_REPEATED, "regression"]
    # one re-timing of two that measured it otherwise is enough to drop a verdict ...
    calm = [compare.Change("a", "e", "-", "t", 1.0, 1.1, 0.5, "speed", "within tolerance")]
    assert compare.confirm(first, [again, calm])[0].verdict == compare.NOT_REPEATED
    # ... one that could not judge it (the number missing, other cores free) is not
    unjudged = [compare.Change("a", "e", "-", "t", 1.0, 2.0, 0.5, "speed", "not compared")]
    assert compare.confirm(first, [again, again[1:]])[0].verdict == "regression"
    assert compare.confirm(first, [unjudged])[0].verdict == "regression"


def _engines_suite(case: str = "{name: a}", engine: str = "{name: b}") -> str:
    return f"grid:\n  case: [{case}]\n  engine: [{engine}]\n"


@pytest.mark.parametrize("text, words", [
    ("name: x\ngrid: {case: [], engine: [{name: a, engine: bm}]}\n", "grid: case: empty list"),
    (_engines_suite(engine="{name: b, engine: nope}"), "unknown engine 'nope'"),
    (_engines_suite(case="{name: a, stripe: 2}"), "unknown parameter 'stripe'"),
    (_engines_suite(case="{name: a}, {name: a}"), "used twice"),
    ("kases: []\n", "unknown key 'kases'"),
    (_engines_suite(engine="{name: b, engine: bm}"), "no opencv-bm entry"),
    ("kind: nope\n", "kind: unknown kind 'nope'"),
    ("settings: {sizes: 1}\n" + _engines_suite(), "unknown setting 'sizes' of kind engines"),
    ("grid: {scene: [wall]}\n", "a suite of kind engines has fixed and grid: {case:"),
    ("fixed: {wt: 3}\n" + _engines_suite(case="{name: a, wt: 6}"),
     "wt is set in both fixed and grid case[0] ('a')"),
    # the old format: its own checks, then the new rules
    ("cases: []\nengines: [{name: a, engine: bm}]\n", "'cases' must be a non-empty"),
    ("cases: [{name: a}]\nengines: [{name: b, engine: bm}]\n", "no opencv-bm entry"),
    ("defaults: {}\ngrid: {case: [{name: a}]}\n", "mixes the new suite format with the old"),
])
def test_bad_suites_refused_before_any_work(tmp_path, capsys, text, words):
    (tmp_path / "s.yaml").write_text(text)
    assert main(["bench", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
    assert not (tmp_path / "r.json").exists()


def test_shipped_suites_load():
    kinds = {}
    for name in bench.suite_names():
        suite = bench.load_suite(name)
        kinds[name] = suite["kind"]
        assert suite["config"]["kind"] == suite["kind"] and suite["repeats"] >= 1
        if suite["kind"] == "engines":
            assert len(suite["points"]) == len(suite["cases"]) * len(suite["engines"])
            assert {"opencv-bm", "opencv-sgbm"} <= {e["engine"] for e in suite["engines"]}
    assert kinds == {"small": "engines", "full": "engines", "real": "engines",
                     "busy": "engines", "stereo": "stereo",
                     "render": "render", "path": "path", "sweep": "sweep",
                     "decode": "decode"}


def test_run_point_scores_each_material_class():
    """A scene of several materials renders with path transport (chosen for it) and is scored
    per material class; the classes partition the evaluated pixels."""
    row = runner.run_point({"scene": "materials", "scale": TINY, "pattern": "snb",
                            "path_spp": 4})
    classes = {k: v for k, v in row["metrics"].items() if k.startswith("material:")}
    assert {"material:diffuse", "material:dielectric"} <= set(classes)
    assert sum(v["n_evaluated"] for v in classes.values()) == \
        row["metrics"]["nonocc"]["n_evaluated"]
    with pytest.raises(ValueError, match="transport 'direct' cannot render"):
        runner.run_point({"scene": "materials", "scale": TINY, "transport": "direct"})
