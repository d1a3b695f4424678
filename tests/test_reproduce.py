"""The reproduction end to end on a tiny rig, and the claims logic on hand-made tables."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from experiments.cli import main
from experiments.paper import claims as paper_claims
from experiments.paper import reproduce as reproduce_module
from experiments.paper import tables
from experiments.paper.config import ReproduceConfig
from experiments.paper.reproduce import ReproduceIncomplete, reproduce


def _cell(correct: float, coverage: float = 1.0) -> dict:
    """A table cell whose RMS grows with the share of wrong pixels."""
    return {"totbad_1_0": 1.0 - correct, "rms": 0.2 + 5.0 * (1.0 - correct),
            "coverage": coverage, "bad_1_0": 0.0, "stddev": 0.01}


def _table(static: dict, dynamic_moving: dict) -> dict:
    """A Table I dict with the given correct shares: {pattern: {wt: correct}}."""
    pats = ("snb", "random", "gray")
    wts = sorted({w for p in static.values() for w in p})
    table = {"meta": {"patterns": pats, "wt": wts}, "static": {}, "dynamic": {}}
    for p in pats:
        table["static"][p] = {str(w): _cell(static[p][w]) for w in wts}
        table["dynamic"][p] = {str(w): dict(_cell(0.9), moving_region=_cell(dynamic_moving[p][w]))
                               for w in wts}
    return table


def _claims_by_name(claims):
    return {c["name"]: c for c in claims}


def test_claims_follow_the_numbers():
    wts = range(1, 8)
    static = {"snb": {w: 0.97 for w in wts}, "random": {w: 0.9 for w in wts},
              "gray": {w: (0.3 if w < 6 else 0.96) for w in wts}}
    moving = {"snb": {w: 0.95 - 0.02 * w for w in wts},
              "random": {w: 0.8 for w in wts}, "gray": {w: 0.7 for w in wts}}
    fig1 = {"passive": {"coverage": 0.1}, "single_shot": {"coverage": 0.9}}
    off = {"on_baseline": {"single_shot": _cell(0.9), "spacetime": _cell(0.95)},
           "off_baseline": {"single_shot": _cell(0.5), "spacetime": _cell(0.94)}}
    claims = _claims_by_name(paper_claims.compute_claims(_table(static, moving), fig1, off))
    assert all(c["held"] for c in claims.values()), claims
    assert math.isclose(claims["single_shot_multiplies_coverage"]["numbers"]["gain"], 9.0)

    # Flip each premise and the matching claim must fail.
    static["gray"][3] = 0.8
    moving["snb"] = {w: 0.5 + 0.01 * w for w in wts}
    fig1["single_shot"]["coverage"] = 0.15
    off["off_baseline"]["single_shot"] = _cell(0.88)
    claims = _claims_by_name(paper_claims.compute_claims(_table(static, moving), fig1, off))
    for name in ("gray_fails_wt3", "dynamic_error_grows_with_wt", "snb_wins_dynamic",
                 "single_shot_multiplies_coverage", "off_baseline_breaks_single_shot"):
        assert not claims[name]["held"], name
    assert claims["snb_beats_rand_wt3"]["held"]


def test_claims_need_the_compared_windows():
    wts = (1, 2, 3)
    static = {p: {w: 0.9 for w in wts} for p in ("snb", "random", "gray")}
    with pytest.raises(ValueError, match="w_t = 6"):
        paper_claims.compute_claims(_table(static, static))


def test_config_rejects_bad_settings():
    with pytest.raises(ValueError, match="trials"):
        ReproduceConfig(trials=1)
    with pytest.raises(ValueError, match="frames"):
        ReproduceConfig(frames=3)
    with pytest.raises(ValueError, match="patterns"):
        ReproduceConfig(patterns=("snb",))
    with pytest.raises(ValueError, match="wt must include w_t = 5, 6, 7"):
        ReproduceConfig(wt=(1, 2, 3, 4), frames=13)
    with pytest.raises(ValueError, match="seed"):
        ReproduceConfig(seed=-1)


def test_required_windows_come_from_the_claims_and_fig9():
    from experiments.paper.figures import FIG9_ROWS

    needs = paper_claims.required_wt_values()
    assert set(needs["the claims"]) == {paper_claims.SHORT_WT, paper_claims.GRAY_CLEAN_WT}
    assert set(needs["Fig. 9"]) == {wt for _, row in FIG9_ROWS for wt in row.values()}
    assert max(max(ws) for ws in needs.values()) == 7


def test_partial_tables_leave_claims_undecided():
    wts = range(1, 8)
    static = {p: {w: 0.9 for w in wts} for p in ("snb", "random", "gray")}
    table = _table(static, static)
    del table["static"]["gray"]
    claims, undecided = paper_claims.compute_available_claims(table, None, None)
    assert {c["name"] for c in claims} == set(paper_claims.DYNAMIC_CLAIMS)
    names = {n for u in undecided for n in u["names"]}
    assert names == (set(paper_claims.STATIC_CLAIMS) | {paper_claims.FIG1_CLAIM, paper_claims.OFFBASELINE_CLAIM})
    assert any("GRAY" in u["needs"] for u in undecided)
    header, rows = tables.table1_rows(table)
    gray = [i for i, h in enumerate(header) if "static GRAY" in h]
    assert gray and all(r[i] == tables.MISSING_CELL for r in rows for i in gray)
    md = paper_claims.claims_markdown(claims, undecided)
    assert "not decided" in md and "gray_fails_wt3" in md


@pytest.mark.parametrize("wt, missing, names", [("1-4", "5, 6, 7", "the claims and Fig. 9 need"),
                                                ("1-6", "7", "Fig. 9 needs")])
def test_cli_refuses_too_few_temporal_windows_before_any_work(tmp_path, wt, missing, names):
    out, cache = tmp_path / "paper", tmp_path / "cache"
    done = subprocess.run([sys.executable, "-m", "experiments.cli", "reproduce", "--wt", wt,
                           "--scale", "0.25", "--out", str(out)], capture_output=True, text=True,
                          timeout=60, env={**os.environ, "ACTIVESTEREO_CACHE": str(cache)})
    assert done.returncode == 2, done.stderr
    assert len(done.stderr.splitlines()) == 1, done.stderr
    line = done.stderr.strip()
    assert line.startswith(f"activestereo reproduce: error: --wt {wt} lacks w_t = {missing}: "
                           f"{names} w_t = "), line
    assert line.endswith("pass --wt 1-7 or more"), line
    # refused before any work: nothing written, nothing rendered
    assert done.stdout == "" and not out.exists() and not cache.exists()


@pytest.mark.parametrize("argv, expect", [
    (["--trials", "1"], "--trials 1 is too few"),
    (["--frames", "6"], "pass --frames 7 or more"),
    (["--scene", "nope"], "--scene nope: unknown scene 'nope'"),
    (["--dynamic-scene", "wall"], "does not move"),
    (["--scale", "0"], "--scale must be a finite number > 0, got 0"),
    (["--seed", "-2"], "--seed must be an integer >= 0, got -2"),
])
def test_cli_bad_options_are_one_line(tmp_path, capsys, argv, expect):
    out = tmp_path / "paper"
    assert main(["reproduce", "--out", str(out), "--scale", "0.25", *argv]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and expect in err, err
    assert not out.exists()


def test_many_trials_get_a_time_estimate_before_work(capsys):
    """Issue 25: --trials 1000000 says up front how long the trials take (at 640 x 480 about
    a month on the 2-core machine); the default says nothing. The options are checked, and the
    note printed, before any work."""
    import types

    from experiments.cli.reproduce import TRIAL_S, check_options, trials_time_note

    assert trials_time_note(20, 1.0, range(1, 8), twin=True) is None
    note = trials_time_note(1000000, 1.0, range(1, 8), twin=True)
    assert "--trials 1000000" in note and "days" in note
    days = float(note.split("about ")[1].split(" days")[0])
    assert days == pytest.approx(1000000 * 3 * 2 * TRIAL_S / 86400, rel=0.01)
    # a quarter of the pixels, half the disparities, no twin: 1/16 of the time
    hours = trials_time_note(1000000, 0.5, range(1, 8), twin=False)
    assert float(hours.split("about ")[1].split(" h")[0]) == pytest.approx(days * 24 / 16,
                                                                            rel=0.01)
    args = types.SimpleNamespace(scale=1.0, wt=list(range(1, 8)), trials=1000000, frames=13,
                                 no_sharp_comparison=False)
    check_options(args)
    assert capsys.readouterr().err.strip() == note


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    config = ReproduceConfig(out=str(out), scale=0.25, trials=2, frames=8)
    return out, config, reproduce(config)


def test_reproduce_writes_everything(tiny_run):
    out, _, result = tiny_run
    for name in ("table1.json", "table1.md", "claims.md", "report.html", "figures/fig9.png",
                 "figures/table1.png", "figures/penalty.png", "figures/fig1_passive.png",
                 "figures/fig1_single_shot.png", "figures/fig8f_points.ply"):
        assert (out / name).is_file(), name
    table = json.loads((out / "table1.json").read_text())
    assert {c["name"] for c in table["claims"]} >= {"snb_beats_rand_wt3", "gray_fails_wt3"}
    html = (out / "report.html").read_text()
    assert "Table I" in html and "fig9.png" in html
    assert result["table"]["meta"]["resolution"] == "160x120"


def test_a_setup_outside_the_claims_region_is_named_and_warned(tiny_run):
    """At scale 0.25 the default stripes are 1 projector px = 0.625 camera px, below the 2.5
    where the claims sweep found Table I's claims holding at that scale: claims.md, table1.json
    and the report say so, and name the stripe width."""
    out, _, result = tiny_run
    setup = result["setup"]
    assert setup["stripe_px"] == 1 and setup["stripe_camera_px"] == pytest.approx(0.625)
    assert "--stripe-px 4 or more" in setup["warning"]
    assert (out / "claims.md").read_text().startswith("> **Warning**: stripes 0.625 camera px")
    assert json.loads((out / "table1.json").read_text())["setup_warning"] == setup["warning"]
    html = (out / "report.html").read_text()
    assert "<b>Warning:</b>" in html and "Stripes 1 projector px = 0.625 camera px" in html
    # readable: figures at the page's width, labelled comparison columns, no raw Markdown
    assert "max-width: 360px" not in html and "<th>verdict</th>" in html
    notes = html[html.index("<h2>Notes</h2>"):]
    assert "`" not in notes and "<code>activestereo eval DATASET MAP.pfm</code>" in notes


def test_the_claims_region_follows_the_claims_sweep():
    """setup_warning against the claims sweep's table (experiments/sweeps/results/claims.md):
    every claim held at 4-, 6- and 8-px stripes on every scale and at 3 px from scale 0.5; at
    0.25 with 3 px, at 2 px and at 1 px some claim failed; wider than 8 px is untested."""
    from experiments.paper.claims import setup_warning

    def camera(px):
        return px * 0.625

    held = [(s, px) for s in (0.25, 0.5, 0.75, 1) for px in (4, 6, 8)] \
        + [(s, 3) for s in (0.5, 0.75, 1)]
    failed = [(0.25, 3)] + [(s, px) for s in (0.25, 0.5, 0.75, 1) for px in (1, 2)]
    assert all(setup_warning(s, camera(px)) is None for s, px in held)
    assert all(setup_warning(s, camera(px)) for s, px in failed)
    assert "outside the scales" in setup_warning(2.0, camera(8))
    wide = setup_warning(1.0, camera(9))
    assert "wider than the 5 px" in wide and "--stripe-px 8 or less" in wide


def test_sharp_comparison_beside_the_thin_lens_run(tiny_run):
    """The default run renders with thin lenses and repeats itself with sharp optics in
    sharp/; the report names every claim whose verdict differs between the two."""
    out, _, result = tiny_run
    from sim.render.lens import Optics

    main_capture = json.loads((out / "datasets/static-snb/capture.json").read_text())
    sharp_capture = json.loads((out / "sharp/datasets/static-snb/capture.json").read_text())
    assert main_capture["render"]["optics"] == Optics().to_dict()
    assert "optics" not in sharp_capture["render"]
    table = json.loads((out / "table1.json").read_text())
    sharp = json.loads((out / "sharp/table1.json").read_text())
    assert table["comparison"]["claims"] == sharp["claims"]
    verdict = {c["name"]: c["held"] for c in sharp["claims"]}
    changed = [c["name"] for c in table["claims"] if verdict[c["name"]] != c["held"]]
    assert table["comparison"]["changed_claims"] == changed
    assert sharp["static"]["snb"]["3"]["rms"] != table["static"]["snb"]["3"]["rms"]
    claims_md = (out / "claims.md").read_text()
    assert "## Against sharp optics (`sharp/`)" in claims_md
    assert claims_md.count("**changed**") == len(changed)
    assert "## Table I with sharp optics" in (out / "table1.md").read_text()
    html = (out / "report.html").read_text()
    assert "Against sharp optics" in html and "sharp/report.html" in html
    assert "comparison" not in sharp and not (out / "sharp" / "sharp").exists()


def test_the_captures_ground_truth_is_kept_once_on_disk(tiny_run):
    """Every dataset of one scene (each pattern's, the sharp twin's) has the same ground truth:
    one file on disk, each dataset folder still complete."""
    import os

    out = tiny_run[0]
    gt = out / "datasets/dynamic-snb/disp0GT/0001.pfm"
    twins = [out / f"{root}datasets/dynamic-{fam}/disp0GT/0001.pfm"
             for root in ("", "sharp/") for fam in ("gray", "random")]
    assert all(os.path.samefile(gt, twin) for twin in twins)
    assert os.path.samefile(out / "datasets/static-snb/depth0GT.pfm",
                            out / "sharp/datasets/static-snb/depth0GT.pfm")
    assert not os.path.samefile(out / "datasets/static-snb/im0.png",
                                out / "sharp/datasets/static-snb/im0.png")  # other optics


def test_table_numbers_recompute_with_eval(tiny_run, capsys):
    out, _, _ = tiny_run
    table = json.loads((out / "table1.json").read_text())
    cell = table["static"]["snb"]["3"]
    assert cell["n_estimated"] > 0
    capsys.readouterr()
    assert main(["eval", str(out / cell["dataset"]), str(out / cell["map"]), "--print-json"]) == 0
    scored = json.loads(capsys.readouterr().out)["nonocc"]
    for key in ("rms", "coverage", "bad_1_0"):
        assert np.isclose(scored[key], cell[key], rtol=1e-6, equal_nan=True), key
    frame, fcell = next(iter(table["dynamic"]["gray"]["6"]["frames"].items()))
    ds = out / table["dynamic"]["gray"]["6"]["dataset"]
    assert main(["eval", str(ds), str(out / fcell["map"]), "--frame", frame,
                 "--print-json"]) == 0
    scored = json.loads(capsys.readouterr().out)["nonocc"]
    assert np.isclose(scored["rms"], fcell["rms"], rtol=1e-6, equal_nan=True)


def test_pairs_file_rescores_every_table_cell(tiny_run, capsys):
    """`eval --pairs pairs.txt` recomputes each static cell and each pooled dynamic cell."""
    out, _, _ = tiny_run
    table = json.loads((out / "table1.json").read_text())
    capsys.readouterr()
    assert main(["eval", "--pairs", str(out / "pairs.txt"), "--region", "nonocc",
                 "--print-json"]) == 0
    scored = json.loads(capsys.readouterr().out)
    by_map = {m["estimate"]: m["nonocc"] for m in scored["maps"]}
    pooled = {p["estimate"].rstrip("/"): p["nonocc"] for p in scored["pooled"]}
    checked = 0
    for family, cells in table["static"].items():
        for wt, cell in cells.items():
            got = next(v for k, v in by_map.items() if k.endswith(cell["map"]))
            assert np.isclose(got["rms"], cell["rms"], rtol=1e-9), (family, wt)
            checked += 1
    for family, cells in table["dynamic"].items():
        for wt, cell in cells.items():
            folder = f"maps/dynamic/{family}_wt{wt}"
            got = next(v for k, v in pooled.items() if k.endswith(folder))
            assert np.isclose(got["bad_1_0"], cell["bad_1_0"], rtol=1e-9), (family, wt)
            assert got["n_evaluated"] == cell["n_evaluated"]
            checked += 1
    assert checked == sum(len(c) for c in table["static"].values()) * 2


def test_rerun_reuses_stages(tiny_run, capsys):
    out, config, first = tiny_run
    second = reproduce(config)
    assert all(t == 0.0 for t in second["timings"].values())
    assert "fig1 reused (computed in " in (out / "report.html").read_text()
    assert second["table"]["static"] == first["table"]["static"]


def _copy_with_stage_forgotten(tiny_run, tmp_path, stage):
    """A copy of the tiny run's folder with ``stage``'s result deleted, so only it reruns."""
    out, config, _ = tiny_run
    copy = tmp_path / "paper"
    shutil.copytree(out, copy)
    (copy / "stages" / f"{stage}.json").unlink()
    return copy, replace(config, out=str(copy))


def _boom(*args, **kwargs):
    raise RuntimeError("forced failure\nsecond line")


def test_failed_late_stage_leaves_a_partial_report(tiny_run, tmp_path, monkeypatch, capsys):
    copy, config = _copy_with_stage_forgotten(tiny_run, tmp_path, "fig8f")
    (copy / "report.html").unlink()
    monkeypatch.setattr(reproduce_module, "_stage_cloud", _boom)
    capsys.readouterr()
    assert main(["reproduce", "--scale", str(config.scale), "--trials", str(config.trials),
                 "--frames", str(config.frames), "--out", str(copy)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("activestereo reproduce: error: Fig. 8f")
    assert "RuntimeError: forced failure" in err[0] and "report.html" in err[0]
    html = (copy / "report.html").read_text()
    assert "Incomplete run" in html and "Fig. 8f" in html and "forced failure" in html
    assert "fig9.png" in html and "fig8f_points.png" not in html
    md = (copy / "table1.md").read_text()
    assert md.startswith("**Incomplete run**") and "Fig. 8f" in md and "fig8f.error.txt" in md
    assert "Traceback" in (copy / "stages" / "fig8f.error.txt").read_text()
    table = json.loads((copy / "table1.json").read_text())
    assert table["fig8f"] is None and table["missing"][0]["what"].startswith("Fig. 8f")
    assert {c["name"] for c in table["claims"]} >= {"snb_beats_rand_wt3", "snb_wins_dynamic"}


def test_failed_table_stage_marks_its_cells_and_claims(tiny_run, tmp_path, monkeypatch):
    copy, config = _copy_with_stage_forgotten(tiny_run, tmp_path, "static-gray")
    real = reproduce_module._stage_static

    def static_without_gray(out, rig, config, family):
        if family == "gray":
            raise RuntimeError("forced failure")
        return real(out, rig, config, family)

    monkeypatch.setattr(reproduce_module, "_stage_static", static_without_gray)
    with pytest.raises(ReproduceIncomplete) as exc:
        reproduce(config)
    assert "Table I static GRAY columns" in str(exc.value)
    assert {m["what"] for m in exc.value.missing} == {"Table I static GRAY columns",
                                                      "Fig. 9"}
    md = (copy / "table1.md").read_text()
    assert tables.MISSING_CELL in md and "Fig. 9: not drawn" in md
    claims = (copy / "claims.md").read_text()
    assert "not decided" in claims and "gray_fails_wt3" in claims
    assert "snb_wins_dynamic" in json.dumps(exc.value.result["claims"])


def _stage_lines(err: str) -> dict:
    """{stage: its progress line} of the "[reproduce] stage ..." lines that end a stage's
    check: "up to date (reused)" or the start of its computation (the main run's, not its
    sharp comparison's)."""
    lines = {}
    for line in err.splitlines():
        if line.startswith("[reproduce] the same run with sharp optics"):
            break  # the sharp comparison's stages follow: not this run's
        if line.startswith("[reproduce] ") and (" ..." in line or "(reused)" in line):
            name = line.split()[1].rstrip(":")
            lines[name] = line
    return lines


def test_resume_does_not_depend_on_how_out_is_spelled(tiny_run, tmp_path, monkeypatch, capsys):
    out, config, first = tiny_run
    shutil.copytree(out, tmp_path / "rep_c")  # a copied results folder
    monkeypatch.chdir(tmp_path)
    recorded = {p.stem: json.loads(p.read_text())["computed_s"]
                for p in (out / "stages").glob("*.json")}
    assert recorded == first["computed_s"] and all(s > 0 for s in recorded.values())
    for spelling in ("rep_c", "./rep_c", str(tmp_path / "rep_c")):
        capsys.readouterr()
        again = reproduce(replace(config, out=spelling))
        lines = _stage_lines("".join(capsys.readouterr()))
        assert set(lines) == set(recorded), spelling
        assert all(line.endswith("up to date (reused)") for line in lines.values()), lines
        assert all(t == 0.0 for t in again["timings"].values())
        assert again["computed_s"] == recorded
        assert again["table"]["static"] == first["table"]["static"]


def test_a_damaged_stage_file_is_recomputed_and_says_why(tiny_run, tmp_path, capsys):
    out, config, first = tiny_run
    copy = tmp_path / "paper"
    shutil.copytree(out, copy)
    cell = first["table"]["static"]["snb"]["3"]
    pfm = copy / cell["map"]
    good = pfm.read_bytes()
    pfm.write_bytes(good[:100])
    image = copy / first["table"]["dynamic"]["gray"]["3"]["dataset"] / "im0" / "0003.png"
    image_size = image.stat().st_size
    image.write_bytes(image.read_bytes()[:-1])
    (copy / "stages" / "fig1.json").write_text('{"key": "')
    capsys.readouterr()
    again = reproduce(replace(config, out=str(copy)))
    lines = _stage_lines("".join(capsys.readouterr()))
    assert lines.pop("static-snb") == (
        f"[reproduce] static-snb ... (recomputing: {cell['map']} has 100 bytes, {len(good)} "
        "when written)")
    assert lines.pop("dynamic-gray") == (
        f"[reproduce] dynamic-gray ... (recomputing: {image.relative_to(copy)} has "
        f"{image_size - 1} bytes, {image_size} when written)")
    assert lines.pop("fig1") == ("[reproduce] fig1 ... (recomputing: stages/fig1.json is "
                                 "damaged (JSONDecodeError))")
    assert all(line.endswith("up to date (reused)") for line in lines.values()), lines
    assert pfm.read_bytes() == good and image.stat().st_size == image_size
    assert again["table"]["static"] == json.loads(json.dumps(first["table"]["static"]))
    assert again["table"]["dynamic"] == json.loads(json.dumps(first["table"]["dynamic"]))
    assert set(again["timings"]) == set(again["computed_s"])
    assert all(again["timings"][s] > 0 for s in ("static-snb", "dynamic-gray", "fig1"))


def test_a_full_disk_stops_the_later_stages(tmp_path):
    """A stage that cannot write because the disk is full: the later stages are not run (they
    would fail the same way), and each says why."""
    import errno

    from experiments.harness.stages import StageStore

    stages = StageStore(tmp_path, {}, version=1, code="x")
    calls = []

    def full():
        calls.append("full")
        raise OSError(errno.ENOSPC, "No space left on device")

    def later():
        calls.append("later")
        return {}, []

    assert stages.attempt("first", "the first part", full) is None
    assert stages.attempt("second", "the second part", later) is None
    assert calls == ["full"]
    assert [m["stage"] for m in stages.missing] == ["first", "second"]
    assert "could not write: No space left on device" in stages.missing[1]["reason"]
