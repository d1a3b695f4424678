"""The reproduction end to end on a tiny rig, and the claims logic on hand-made tables."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from experiments import report
from experiments.cli import main
from experiments.reproduce import ReproduceConfig, reproduce


def _cell(correct: float, coverage: float = 1.0) -> dict:
    """A table cell whose RMS grows with the share of wrong pixels."""
    return {"totbad_1_0": 1.0 - correct, "rms": 0.2 + 5.0 * (1.0 - correct),
            "coverage": coverage, "bad_1_0": 0.0, "stddev": 0.01}


def _table(static: dict, dynamic_moving: dict) -> dict:
    """A Table I dict with the given correct shares: {pattern: {wt: correct}}."""
    pats = ("snb", "random", "gray")
    wts = sorted({w for p in static.values() for w in p})
    table = {"meta": {"patterns": pats, "wt_values": wts}, "static": {}, "dynamic": {}}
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
    claims = _claims_by_name(report.compute_claims(_table(static, moving), fig1, off))
    assert all(c["held"] for c in claims.values()), claims
    assert math.isclose(claims["single_shot_multiplies_coverage"]["numbers"]["gain"], 9.0)

    # Flip each premise and the matching claim must fail.
    static["gray"][3] = 0.8
    moving["snb"] = {w: 0.5 + 0.01 * w for w in wts}
    fig1["single_shot"]["coverage"] = 0.15
    off["off_baseline"]["single_shot"] = _cell(0.88)
    claims = _claims_by_name(report.compute_claims(_table(static, moving), fig1, off))
    for name in ("gray_fails_wt3", "dynamic_error_grows_with_wt", "snb_wins_dynamic",
                 "single_shot_multiplies_coverage", "off_baseline_breaks_single_shot"):
        assert not claims[name]["held"], name
    assert claims["snb_beats_rand_wt3"]["held"]


def test_claims_need_the_compared_windows():
    wts = (1, 2, 3)
    static = {p: {w: 0.9 for w in wts} for p in ("snb", "random", "gray")}
    with pytest.raises(ValueError, match="w_t = 6"):
        report.compute_claims(_table(static, static))


def test_config_rejects_bad_settings():
    with pytest.raises(ValueError, match="trials"):
        ReproduceConfig(trials=1)
    with pytest.raises(ValueError, match="dynamic_frames"):
        ReproduceConfig(dynamic_frames=3)
    with pytest.raises(ValueError, match="patterns"):
        ReproduceConfig(patterns=("snb",))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    config = ReproduceConfig(out=str(out), scale=0.25, trials=2, dynamic_frames=8)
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


def test_table_numbers_recompute_with_eval(tiny_run, capsys):
    out, _, _ = tiny_run
    table = json.loads((out / "table1.json").read_text())
    cell = table["static"]["snb"]["3"]
    assert cell["n_estimated"] > 0
    capsys.readouterr()
    assert main(["eval", str(out / cell["dataset"]), str(out / cell["map"])]) == 0
    scored = json.loads(capsys.readouterr().out)["nonocc"]
    for key in ("rms", "coverage", "bad_1_0"):
        assert np.isclose(scored[key], cell[key], rtol=1e-6, equal_nan=True), key
    frame, fcell = next(iter(table["dynamic"]["gray"]["6"]["frames"].items()))
    ds = out / table["dynamic"]["gray"]["6"]["dataset"]
    assert main(["eval", str(ds), str(out / fcell["map"]), "--frame", frame]) == 0
    scored = json.loads(capsys.readouterr().out)["nonocc"]
    assert np.isclose(scored["rms"], fcell["rms"], rtol=1e-6, equal_nan=True)


def test_rerun_reuses_stages(tiny_run, capsys):
    out, config, first = tiny_run
    second = reproduce(config)
    assert all(t == 0.0 for t in second["timings"].values())
    assert second["table"]["static"] == first["table"]["static"]
