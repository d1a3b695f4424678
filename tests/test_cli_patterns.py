"""`activestereo patterns` / `uniqueness` run in-process; PNGs decoded back to the JSON."""

import json
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from experiments.cli import main
from experiments.cli import render as render_command
from sim.patterns import FAMILIES, PatternSet

FAMILY_ARGS = {
    "snb": [],
    "gray": [],
    "random": ["--seed", "3", "--planes", "5"],
    "debruijn-separator": ["--k", "3"],
    "xor": [],
}


def render_patterns(family, rig, stripe_px):
    """`render --pattern FAMILY --stripe-px N` (seed 0; --stripe-px left out for a family
    without stripes, which refuses it) for ``rig``."""
    stripes = None if family in ("none", "dots") else stripe_px
    args = SimpleNamespace(pattern=family, stripe_px=stripes, band_px=None, seed=0,
                           resample_pattern=False)
    return render_command._patterns(args, rig, None)[1]


def load(out):
    meta = json.loads((out / "patterns.json").read_text())
    planes = [cv2.imread(str(out / name), cv2.IMREAD_UNCHANGED) for name in meta["planes"]]
    return meta, planes


@pytest.mark.parametrize("family", list(FAMILY_ARGS))
def test_patterns_pngs_decode_to_json(family, tmp_path, capsys):
    out = tmp_path / family
    rc = main(["patterns", family, "--out", str(out), "--width", "150", "--height", "10",
               "--stripe-px", "3", *FAMILY_ARGS[family]])
    assert rc == 0
    assert "patterns.json" in capsys.readouterr().out
    meta, planes = load(out)
    assert meta["family"] == family
    assert sorted(p.name for p in out.glob("plane_*.png")) == meta["planes"]
    assert len(meta["codewords"]) == 50
    for img in planes:
        assert img.dtype == np.uint8 and img.shape == (10, 150)
        assert set(np.unique(img).tolist()) <= {0, 255}
    for j, cw in enumerate(meta["codewords"]):
        for t, img in enumerate(planes):
            stripe = img[:, 3 * j : 3 * j + 3]
            assert np.all(stripe == stripe[0, 0])
            assert int(stripe[0, 0] == 255) == int(cw[t])
    if meta["sequence"] is not None:
        period = len(meta["sequence"])
        for j, cw in enumerate(meta["codewords"]):
            assert int(cw, 2) == meta["sequence"][j % period]


def test_single_shot_png_bands(tmp_path):
    out = tmp_path / "ss"
    assert main(["patterns", "single-shot", "--band-px", "3", "--out", str(out),
                 "--width", "84", "--height", "20", "--stripe-px", "2"]) == 0
    meta, planes = load(out)
    assert len(planes) == 1
    img = planes[0]
    assert set(np.unique(img).tolist()) <= {0, 255}
    for j, cw in enumerate(meta["codewords"]):
        for y in range(20):
            assert int(img[y, 2 * j] == 255) == int(cw[(y // 3) % 3])


def test_stale_planes_removed(tmp_path):
    out = tmp_path / "p"
    assert main(["patterns", "gray", "--out", str(out), "--width", "32", "--height", "2"]) == 0
    assert len(list(out.glob("plane_*.png"))) == 6
    assert main(["patterns", "snb", "--out", str(out), "--width", "32", "--height", "2"]) == 0
    assert len(list(out.glob("plane_*.png"))) == 3


@pytest.mark.parametrize("argv,needle", [
    (["patterns", "snb", "--k", "9"], "7 or 11"),
    (["patterns", "snb", "--k", "2"], "k >= 3"),
    (["patterns", "gray", "--stripe-px", "0"], "--stripe-px must be an integer >= 1"),
    (["patterns", "snb", "--width", "300000", "--height", "300000"], "GiB"),
    (["patterns", "single-shot", "--planes", "3"], "--planes"),
    (["patterns", "random", "--k", "3"], "--k does not apply to random"),
    (["patterns", "snb", "--seed", "3"], "--seed does not apply to snb (only to random"),
    (["patterns", "xor", "--n-stripes", "3"], "gray, random"),
    (["patterns", "gray", "--planes", "40"], "n_planes (--planes) of gray must be <= 22, got 40"),
    (["patterns", "gray", "--n-stripes", "100000000000"], "(--n-stripes) of gray must be <= "),
    (["patterns", "random", "--n-stripes", "100000000000"], "(--n-stripes) of random must be"),
    (["patterns", "random", "--planes", "100000"], "needs 292.97 GiB, more than the "),
])
def test_patterns_errors(argv, needle, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("ACTIVESTEREO_MEMORY_LIMIT_GB", raising=False)
    assert main([*argv, "--out", str(tmp_path / "e")]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


@pytest.mark.parametrize("argv,needle", [
    (["--window-y", "100000"], "window_y=100000 rows (--window-y) is taller than the pattern "
                               "(768 rows); pass window_y <= 768"),
    (["--wt", "1000000"], "x 1000000 frame(s) at 1020 positions needs 41.81 GiB, more than the "),
    (["--window-stripes", "3", "--wt", "100000000"], "pass w_t (--wt) <= "),
])
def test_uniqueness_errors(argv, needle, capsys, monkeypatch):
    monkeypatch.delenv("ACTIVESTEREO_MEMORY_LIMIT_GB", raising=False)
    assert main(["uniqueness", "snb", *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err, err


def test_uniqueness_cli(capsys):
    assert main(["uniqueness", "snb", "--width", "256", "--height", "4"]) == 0
    text = capsys.readouterr().out
    assert "unique: 0 position" in text
    assert main(["uniqueness", "gray", "--width", "256", "--height", "4", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["n_repeating"] > 0 and not rep["unique"] and rep["w_t"] == 3
    assert main(["uniqueness", "gray", "--width", "256", "--height", "4", "--wt", "6",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["unique"]
    assert main(["uniqueness", "snb", "--width", "256", "--height", "4", "--window-stripes",
                 "2", "--range-stripes", "42", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["unit"] == "stripe" and rep["n_repeating"] == 64 - 1 - 42
    assert main(["uniqueness", "single-shot", "--width", "256", "--height", "12",
                 "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["unique"] and rep["window_y"] == 6 and rep["w_t"] == 1
    assert main(["uniqueness", "snb", "--window-px", "5", "--range-stripes", "3"]) == 2


@pytest.mark.parametrize("command", ["patterns", "uniqueness", "render"])
def test_help_lists_every_family(command, capsys):
    with pytest.raises(SystemExit) as e:
        main([command, "--help"])
    assert e.value.code == 0
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps lines
    for name in FAMILIES:
        assert name in text
    if command != "render":  # every family with images
        assert "{" + ",".join(n for n, f in FAMILIES.items() if f.kind != "off") + "}" in text
        for family in FAMILIES.values():
            for p in family.parameters:
                assert p.cli_flag in text


@pytest.mark.parametrize("family", list(FAMILY_ARGS))
def test_patterns_json_rebuilds_the_set(family, tmp_path):
    out = tmp_path / family
    assert main(["patterns", family, "--out", str(out), "--width", "150", "--height", "10",
                 "--stripe-px", "3", *FAMILY_ARGS[family]]) == 0
    meta = json.loads((out / "patterns.json").read_text())
    ps = PatternSet.from_dict(meta)
    assert ps.sha256 == meta["sha256"] and list(ps.images.shape) == meta["shape"]
    planes = [cv2.imread(str(out / name), cv2.IMREAD_UNCHANGED) for name in meta["planes"]]
    assert np.array_equal(np.stack(planes), (ps.images * 255).astype(np.uint8))


def test_registered_family_works_in_the_cli(toy_family, tmp_path, capsys):
    out = tmp_path / "toy"
    assert main(["patterns", "toy-bars", "--phase", "1", "--out", str(out), "--width", "8",
                 "--height", "2", "--stripe-px", "2"]) == 0
    meta, planes = load(out)
    assert meta["family"] == "toy-bars" and meta["parameters"]["phase"] == 1
    assert len(planes) == 1 and planes[0][0].tolist() == [255, 255, 0, 0] * 2
    assert "toy-bars" in capsys.readouterr().out
    assert main(["uniqueness", "toy-bars", "--width", "64", "--height", "2",
                 "--print-json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["family"] == "toy-bars" and not rep["unique"]
    assert main(["patterns", "snb", "--phase", "1", "--out", str(tmp_path / "e")]) == 2
    assert "--phase does not apply to snb" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["render", "--help"])
    assert "toy-bars" in " ".join(capsys.readouterr().out.split())
    rig = type("Rig", (), {"projector": type("P", (), {"width": 16, "height": 4})})
    ps = render_patterns("toy-bars", rig, 2)
    assert ps.family == "toy-bars" and ps.images.shape == (1, 4, 16)
    assert "toy-bars" in render_command.pattern_help()


def test_render_patterns_are_the_registered_families():
    assert list(FAMILIES)[5:] == ["single-shot", "none", "gray-complementary", "xor-02",
                                  "xor-04", "snb-complementary", "phase-shift", "dots"]
    rig = type("Rig", (), {"projector": type("P", (), {"width": 32, "height": 4})})
    assert render_patterns("none", rig, 4) is None
    assert render_patterns("single-shot", rig, 4).family == "snb-single-shot"
    with pytest.raises(ValueError, match="single-shot, none, gray-complementary"):
        render_patterns("nope", rig, 4)
