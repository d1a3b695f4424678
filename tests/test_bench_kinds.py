"""`activestereo bench` suites of every kind (stereo, render, path, sweep) run end to end at a
tiny size from a suite file written here: the one result schema, the facts that must hold
between its numbers, and accuracy recomputed by hand; compare on such records; the committed
results in the new schema. No timing is asserted."""

from __future__ import annotations

import json
import statistics
import textwrap
from pathlib import Path

import numpy as np
import pytest

import stereo
from experiments.cli import main
from experiments.harness import bench, compare
from experiments.harness.benchmarks import stereo as stereo_kind

SUITES = {
    "stereo": """
        name: tiny-stereo
        kind: stereo
        repeats: 2
        settings: {width: 64, height: 48, ndisp: 16, frames: 7, memory: false}
    """,
    "render": """
        name: tiny-render
        kind: render
        repeats: 1
        fixed: {scale: 0.1}
        grid: {scene: [wall], pattern: [snb]}
    """,
    "path": """
        name: tiny-path
        kind: path
        repeats: 2
        fixed: {scene: corner, scale: 0.1, max_depth: 3}
        grid: {pattern: [snb, gray]}
        settings: {target_dn: 100.0, pilot_spp: 4, timing_spp: 4, warm_up: false}
    """,
    "sweep": """
        name: tiny-sweep
        kind: sweep
        repeats: 1
        fixed: {scene: wall, pattern: snb, wt: 3, scale: 0.1}
        grid: {seed: [0, 1]}
        settings: {workers: [1]}
    """,
}


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    """{kind: (results record, its file)} of each tiny suite, run through the command."""
    root = tmp_path_factory.mktemp("kinds")
    out = {}
    for kind, text in SUITES.items():
        (root / f"{kind}.yaml").write_text(textwrap.dedent(text))
        path = root / f"{kind}.json"
        assert main(["bench", str(root / f"{kind}.yaml"), "--json", str(path), "--quiet",
                     "--markdown", str(root / f"{kind}.md")]) == 0
        out[kind] = json.loads(path.read_text()), path
    return out


def check_schema(record, kind, repeats):
    """The keys of every record and result, the timing facts of every entry."""
    assert set(bench.RECORD_KEYS) <= set(record)
    assert record["format"] == bench.FORMAT == 2 and record["kind"] == kind
    assert record["repeats"] == repeats == record["config"]["repeats"]
    assert record["config"]["kind"] == kind and record["machine"]["cores"] >= 1
    refs = record["references"]
    assert refs and all(isinstance(r, str) for r in refs)
    by_case = {}
    for r in record["results"]:
        assert {"case", "engine", "params", "timing"} <= set(r)
        by_case.setdefault(r["case"], {})[r["engine"]] = r
    for entries in by_case.values():
        for r in entries.values():
            t = r["timing"]
            assert len(t["ms_all"]) == repeats
            assert t["ms_median"] == pytest.approx(statistics.median(t["ms_all"]), rel=1e-12)
            assert t["ms_min"] == min(t["ms_all"]) <= t["ms_median"]
            assert set(t["ratio_to"]) == set(t["ratio_min_to"]) == set(refs)
            for ref in refs:
                base = entries[ref]["timing"]
                assert t["ratio_to"][ref] == pytest.approx(t["ms_median"] / base["ms_median"],
                                                           rel=1e-9)
                assert t["ratio_min_to"][ref] == pytest.approx(t["ms_min"] / base["ms_min"],
                                                               rel=1e-9)
                if r["engine"] == ref:
                    assert t["ratio_to"][ref] == t["ratio_min_to"][ref] == 1.0
            for region in (r.get("metrics") or {}).values():
                assert all(isinstance(v, (int, float)) for v in region.values())
    return by_case


def test_stereo_kind(records):
    record, _ = records["stereo"]
    by_case = check_schema(record, "stereo", 2)
    assert list(by_case) == ["textured-64x48"]
    entries = by_case["textured-64x48"]
    assert record["references"] == list(stereo_kind.REFERENCES)
    assert list(entries) == stereo_kind.engine_names(frames=7)
    assert "peak_memory_mb" not in record and record["image"]["width"] == 64
    for name, r in entries.items():
        t, p = r["timing"], r["params"]
        # a hypothesis is a (pixel, disparity) pair of one map: W * H * ndisp / median
        assert (p["width"], p["height"], p["ndisp"]) == (64, 48, 16)
        assert t["hypotheses_per_s"] == pytest.approx(64 * 48 * 16 / (t["ms_median"] / 1e3),
                                                      rel=1e-9)
        assert r["hypotheses_per_s_per_thread"] == pytest.approx(
            t["hypotheses_per_s"] / r["threads"], rel=1e-9) and r["threads"] >= 1
        if "target_ratio" in r:
            assert r["target_met"] == (t["ratio_to"][r["baseline"]] <= r["target_ratio"])
        expected_maps = 7 - p["wt"] + 1 if "sequence" in name else 1
        assert r["maps_per_call"] == expected_maps
        m = r["metrics"]["scored"]
        assert 0 <= m["bad_1_0"] <= 1 and 0 < m["coverage"] <= 1
    # accuracy by hand: block_match on the same synthetic pair, scored right of x = 7
    left, right, gt = stereo_kind.make_scene(frames=7, h=48, w=64)
    d = stereo.block_match(left[0], right[0], 16, (5, 5))[:, 7:]
    est = np.isfinite(d)
    m = entries["block_match sad 5x5 lr+sub"]["metrics"]["scored"]
    assert m["coverage"] == pytest.approx(est.mean(), rel=1e-12)
    assert m["bad_1_0"] == pytest.approx(np.mean(np.abs(d[est] - gt[:, 7:][est]) > 1),
                                         rel=1e-12)
    assert m["bad_1_0"] < 0.05  # a textured pair: block matching is nearly always right
    # the synthetic pair: the right view shifted by the disparity (8..58 px at 640 px)
    assert gt.min() == pytest.approx(0.8) and gt.max() == pytest.approx(5.8)


def test_stereo_memory_case_runs_in_process():
    mb = stereo_kind.memory_case("block_match sad 5x5 lr+sub", 160, 64, 33)
    assert mb is None or mb >= 0


def test_render_kind(records):
    record, _ = records["render"]
    by_case = check_schema(record, "render", 1)
    entries = by_case["wall-snb"]
    assert list(entries) == ["lookup", "lookup_optics", "reload", "param_update",
                             "lookup_only", "opencv_stereobm"]
    lk = entries["lookup"]
    assert lk["params"] == {"scene": "wall", "pattern": "snb", "scale": 0.1}
    assert lk["resolution"] == [64, 48] and lk["n_patterns"] == 3
    t = {e: r["timing"] for e, r in entries.items()}
    assert lk["speedup_vs_reload_min"] == pytest.approx(1 / t["lookup"]["ratio_min_to"]["reload"])
    assert lk["speedup_vs_reload_median"] == pytest.approx(1 / t["lookup"]["ratio_to"]["reload"])
    assert lk["speedup_vs_param_update_min"] == pytest.approx(
        t["param_update"]["ms_min"] / t["lookup"]["ms_min"])
    assert entries["lookup_optics"]["optics_cost_ratio_min"] == pytest.approx(
        t["lookup_optics"]["ms_min"] / t["lookup"]["ms_min"])
    assert entries["lookup_only"]["lookup_per_pattern_per_view_s"] == pytest.approx(
        t["lookup_only"]["ms_min"] / 1e3 / (2 * 3))
    assert record["settings"]["method"] == "lookup" and "optics" in record["optics_settings"]


def test_path_kind(records):
    record, _ = records["path"]
    by_case = check_schema(record, "path", 2)
    assert list(by_case) == ["snb", "gray"]
    assert record["timed_path_spp"] == 4 and record["resolution"] == [64, 48]
    search = record["spp_search"]
    assert search[0]["path_spp"] == 4 and record["path_spp_for_target"] % 16 == 0
    assert record["noise_dn_at_target_spp"] == search[-1]["noise_dn"] < 100
    # Monte Carlo noise ~ 1 / sqrt(spp): timed at 4 spp it is about twice that at 16
    assert record["path_spp_for_target"] == 16
    assert 1.5 < record["noise_dn"] / record["noise_dn_at_target_spp"] < 3.0
    for case, entries in by_case.items():
        ours = entries["path"]
        t = ours["timing"]
        assert ours["params"]["path_spp"] == 4 and ours["params"]["pattern"] == case
        assert ours["speedup_min"] == pytest.approx(1 / t["ratio_min_to"]["mitsuba_path"])
        assert ours["speedup_median"] == pytest.approx(1 / t["ratio_to"]["mitsuba_path"])
        assert ours["speedup_equal_noise"] == pytest.approx(
            ours["speedup_min"] * (record["noise_dn_mitsuba_path"] / record["noise_dn"]) ** 2)
        assert ours["target"] == {"snb": 3.0, "gray": 5.0}[case]
        assert ours["met"] == (ours["speedup_min"] >= ours["target"])
    assert by_case["snb"]["path"]["metrics"] == {"views": {"noise_dn": record["noise_dn"]}}
    assert by_case["snb"]["mitsuba_path"]["metrics"]["views"]["noise_dn"] == \
        record["noise_dn_mitsuba_path"]
    assert "metrics" not in by_case["gray"]["path"]  # the noise is the first set's
    assert by_case["gray"]["path"]["n_patterns"] == 6


def test_sweep_kind(records):
    record, _ = records["sweep"]
    by_case = check_schema(record, "sweep", 1)
    entry = by_case["2 points"]["1 worker"]
    assert record["references"] == ["1 worker"] and record["points"] == 2
    assert record["same_rows"] is True and len(record["load_average_before"]) == 1
    assert entry["params"]["workers"] == 1 and entry["params"]["render_cache"] is False
    assert entry["points_per_minute"] == pytest.approx(
        60 * 2 / (entry["timing"]["ms_median"] / 1e3))
    assert "speedup_2_over_1" not in record  # one pool size only
    assert record["config"]["grid"] == {"seed": [0, 1]}


def test_summaries_are_tables_for_every_kind(records):
    for kind, (record, path) in records.items():
        text = (path.with_suffix(".md")).read_text()
        assert text == bench.summary_markdown(record)
        assert text.startswith(f"Suite `tiny-{kind}` (kind {kind})")
        rows = [line for line in text.splitlines() if line.startswith("|")]
        assert len(rows) >= 2 + len({r["case"] for r in record["results"]})


def test_compare_on_a_stereo_record(records, tmp_path, capsys):
    record, path = records["stereo"]
    assert main(["compare", str(path), str(path)]) == 0
    changes = compare.compare(record, record)
    speed = [c for c in changes if c.kind == "speed"]
    # every entry but the references' against each of the 4 references, and per reference the
    # case's shared shift
    assert len(speed) == 4 * (len(record["results"]) - 4) + 4
    accuracy = {(c.engine, c.region, c.metric) for c in changes if c.kind == "accuracy"}
    assert ("sgm 5 paths sad 5x5", "scored", "bad_1_0") in accuracy
    # a tiny run beside other tests can be noisy enough to hide a 3x change (the gate's noise
    # rule): this entry's rounds are made to agree in both records
    base, worse = json.loads(path.read_text()), json.loads(path.read_text())
    for rec in (base, worse):
        entry = next(r for r in rec["results"] if r["engine"] == "sgm 5 paths sad 5x5")
        entry["timing"]["ratio_noise_to"] = {}
    entry["metrics"]["scored"]["bad_1_0"] += 0.02
    entry["timing"]["ratio_min_to"]["cv2.StereoBM 5x5"] *= 3
    (tmp_path / "worse.json").write_text(json.dumps(worse))
    path = tmp_path / "base.json"
    path.write_text(json.dumps(base))
    capsys.readouterr()
    assert main(["compare", str(tmp_path / "worse.json"), str(path)]) == 1
    out = capsys.readouterr().out
    assert "2 regression(s)" in out and "min time / cv2.StereoBM 5x5" in out
    # the tolerances may name the references: then only those are compared
    (tmp_path / "tol.yaml").write_text("speed: {references: [cv2.StereoSGBM 5x5 (5 dirs)]}\n"
                                       "accuracy: {bad_1_0: 0.05}\n")
    assert main(["compare", str(tmp_path / "worse.json"), str(path), "--tolerances",
                 str(tmp_path / "tol.yaml")]) == 0


def test_compare_refuses_records_of_two_kinds(records):
    with pytest.raises(ValueError, match="kind stereo, the baseline of kind render"):
        compare.compare(records["stereo"][0], records["render"][0])


def test_history_of_a_kind_without_accuracy(records, tmp_path):
    record, _ = records["render"]
    bench.append_history(tmp_path / "h.jsonl", record)
    line = json.loads((tmp_path / "h.jsonl").read_text())
    assert line["kind"] == "render"
    assert line["results"]["wall-snb/lookup"] == {
        "ms_median": record["results"][0]["timing"]["ms_median"]}
    assert bench.plot_history(tmp_path / "h.jsonl", tmp_path / "h.png").stat().st_size > 1000


def test_bench_list_names_every_shipped_suite_with_its_kind(capsys):
    assert main(["bench", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(" ")[0] for line in lines] == bench.suite_names()
    for line in lines:
        kind = bench.load_suite(line.split(" ")[0])["kind"]
        assert f" (kind {kind}): " in line


def test_bench_list_without_scikit_image_names_what_it_lacks(capsys, monkeypatch, tmp_path):
    """The wheel alone has no scikit-image: --list still lists, and says which suites need it."""
    from experiments.harness import real_pairs

    def missing():
        raise ValueError("dataset real:motorcycle: needs scikit-image (pip install "
                         "scikit-image; ./run.sh test installs it)")

    monkeypatch.setitem(real_pairs._SOURCES, "motorcycle",
                        (missing, real_pairs._SOURCES["motorcycle"][1]))
    monkeypatch.setenv("ACTIVESTEREO_CACHE", str(tmp_path))
    assert main(["bench", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(" ")[0].rstrip(":") for line in lines] == bench.suite_names()
    lacking = {line.split(":")[0] for line in lines if "not available here" in line}
    assert lacking == {"busy", "real"}
    assert all("needs scikit-image" in line for line in lines if "not available" in line)


@pytest.mark.parametrize("text, words", [
    ("kind: stereo\ngrid: {seed: [1]}\n", "grid: a suite of kind stereo names no points"),
    ("kind: stereo\nsettings: {width: 64, ndisp: 64}\n", "ndisp 64 is not less than the width"),
    ("kind: stereo\nsettings: {engines: [nope]}\n", "settings: engines: unknown engine 'nope'"),
    ("kind: stereo\nsettings: {rounds: 3}\n", "unknown setting 'rounds' of kind stereo"),
    ("kind: render\ngrid: {scene: [wall], optics: [sharp]}\n",
     "unknown parameter 'optics'; a render suite's points set scene, pattern and scale"),
    ("kind: render\ngrid: {scene: [nowhere]}\n", "case 'nowhere': scene: unknown scene"),
    ("kind: path\ngrid: {pattern: [snb], scale: [0.1, 0.2]}\n",
     "scene, scale and max_depth are the same for every point"),
    ("kind: path\nsettings: {targets: [3]}\ngrid: {pattern: [snb]}\n",
     "settings: targets: expected a mapping of name: number"),
    ("kind: sweep\n", "a suite of kind sweep needs points"),
    ("kind: sweep\ngrid: {seed: [0, 0]}\n", "has the same parameters as point 1"),
    ("kind: sweep\nsettings: {workers: []}\ngrid: {seed: [0]}\n",
     "settings: workers: expected a list of integers >= 1"),
])
def test_bad_kind_suites_are_refused_before_any_work(tmp_path, capsys, text, words):
    (tmp_path / "s.yaml").write_text(text)
    assert main(["bench", str(tmp_path / "s.yaml"), "--json", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r.json").exists()


COMMITTED = {"stereo.json": "stereo", "render.json": "render", "path.json": "path",
             "path_320x240.json": "path", "path_640x480.json": "path", "sweep.json": "sweep"}


@pytest.mark.parametrize("name", sorted(COMMITTED))
def test_committed_results_are_records_of_the_new_schema(name):
    from experiments import BENCHMARKS

    record = compare.load_results(BENCHMARKS / name)
    assert record["format"] == 2 and record["kind"] == COMMITTED[name]
    assert set(bench.RECORD_KEYS) <= set(record)
    for r in record["results"]:
        t = r["timing"]
        assert set(t["ratio_to"]) == set(record["references"])
        assert t["ms_min"] <= t["ms_median"]
    assert not any(c.regression for c in compare.compare(record, record))
    assert bench.summary_markdown(record).count("\n|") >= 2


def test_format_1_baseline_still_loads_and_compares():
    # the regression baseline as it was committed before the kinds (format 1)
    base = compare.load_results(Path(__file__).parent / "fixtures" / "small-format1.json")
    assert base["format"] == 1 and base["kind"] == "engines"
    changes = compare.compare(base, base)
    assert not any(c.regression for c in changes)
    refs = {c.metric for c in changes if c.kind == "speed"}
    assert refs == {"min time / opencv-bm", "min time / opencv-sgbm"}  # the record's own
    assert "| wall-snb | spacetime-sad-5x3 |" in bench.summary_markdown(base)
