"""Point files with bundle axes (experiments.harness.pointfile), the bench-only keys, and the
old suite format read by experiments.harness.bench; no rendering."""

from __future__ import annotations

import itertools
import textwrap

import pytest

from experiments.harness import bench, parameters, plan, pointfile


def write(tmp_path, text: str, name: str = "p.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


CASES = [{"name": "wall-snb", "scene": "wall", "pattern": "snb"},
         {"name": "table-gray", "scene": "table", "pattern": "gray", "wt": 5}]
ENGINES = [{"name": "st-5x3", "engine": "spacetime", "window": [5, 3]},
           {"name": "bm-census", "engine": "bm", "cost": "census", "window": [7, 7],
            "engine_options": {}}]

BUNDLES = """
    name: bundles
    fixed: {scale: 0.2}
    grid:
      case:
        - {name: wall-snb, scene: wall, pattern: snb}
        - {name: table-gray, scene: table, pattern: gray, wt: 5}
      seed: [0, 1]
      engine:
        - {name: st-5x3, engine: spacetime, window: [5, 3]}
        - {name: bm-census, engine: bm, cost: census, window: [7, 7], engine_options: {}}
"""


def test_bundle_axes_merge_into_the_points_and_label_them(tmp_path):
    config = pointfile.load_sweep(write(tmp_path, BUNDLES))
    expected = []
    for case, seed, engine in itertools.product(CASES, (0, 1), ENGINES):  # last key fastest
        params = {"scale": 0.2, **{k: v for k, v in case.items() if k != "name"},
                  "seed": seed, **{k: v for k, v in engine.items() if k != "name"}}
        expected.append((params, {"case": case["name"], "engine": engine["name"]}))
    assert plan.expand_labelled(config) == expected
    assert plan.expand(config) == [p for p, _ in expected]
    # the raw bm point asks for wt 5 from its case: a sweep checks it as written
    with pytest.raises(pointfile.SweepConfigError) as err:
        plan.plan_points(config, plan.runner_api())
    assert "point 6 of 8 (case=table-gray, engine=bm-census, seed=0)" in str(err.value)
    assert "wt: engine 'bm' matches one frame" in str(err.value)


def test_planned_bundle_points_carry_labels_and_plain_keys(tmp_path):
    config = pointfile.load_sweep(write(tmp_path, """
        fixed: {scale: 0.2, engine: bm}
        grid:
          case: [{name: w, scene: wall}, {name: t, scene: table}]
          window: [[5, 5], [7, 7]]
    """))
    points = plan.plan_points(config, plan.runner_api())
    assert [p.labels for p in points] == [{"case": c} for c in "wwtt"]
    assert [p.params["scene"] for p in points] == ["wall", "wall", "table", "table"]
    for p in points:  # keys: of the parameters alone, as without bundles
        assert p.key == parameters.point_key({"scale": 0.2, "engine": "bm",
                                              "scene": p.params["scene"],
                                              "window": p.params["window"]})
    assert plan.describe_point(config, points[1]) == "case=w, window=[7, 7]"
    grid = config.to_dict()["grid"]
    assert grid["case"] == [{"name": "w", "scene": "wall"}, {"name": "t", "scene": "table"}]


def test_a_label_may_be_a_parameter_name(tmp_path):
    """The axis engine is a label; its bundles set the parameter engine themselves, and one
    that does not leaves it at its default."""
    config = pointfile.load_sweep(write(tmp_path, """
        grid:
          engine: [{name: block, engine: bm}, {name: default}]
    """))
    points = plan.plan_points(config, plan.runner_api())
    assert [p.params["engine"] for p in points] == ["bm", "spacetime"]
    assert [p.labels for p in points] == [{"engine": "block"}, {"engine": "default"}]


#: point keys of this sweep, computed with the point files of before bundle axes
KEYS_BEFORE_BUNDLES = ["dac74903688fe085", "01da1715a965e91f", "c596270ecc45f07f",
                       "de1f3d6eeb61e5b8", "3705a19536995499", "2167e162869ade83",
                       "a4f30bcde80c67f6", "c534984b44b4e6a9", "974080042111578b",
                       "722c037f43dff072", "001643678b58fa6e", "e320a3168a21aaf9"]


def test_sweeps_without_bundles_keep_their_points_keys_and_record():
    data = {"name": "keys", "fixed": {"scale": 0.2, "scene": "table"},
            "grid": [{"pattern": ["snb", "gray"], "wt": [3, 5]},
                     {"engine": ["bm"], "window": [[5, 5], [7, 7]]}],
            "points": [{"seed": 0}, {"seed": 1, "noise": False}]}
    config = pointfile.parse_sweep(data, "s")
    points = plan.plan_points(config, plan.runner_api())
    assert [p.key for p in points] == KEYS_BEFORE_BUNDLES
    assert all(p.labels == {} for p in points)
    assert config.to_dict() == {"name": "keys", "description": "", "fixed": data["fixed"],
                                "grid": data["grid"], "points": data["points"],
                                "source": "s", "sha256": ""}
    assert plan.describe_point(config, points[0]) == (
        "seed=0, noise=true, pattern=snb, wt=3, engine=spacetime, window=[5, 3]")


@pytest.mark.parametrize("text, words", [
    ("grid:\n  case: [{name: a, wt: 3}]\n  engine: [{name: b, wt: 1}]\n",
     "wt is set in both grid case[0] ('a') and grid engine[0] ('b'), which make one point"),
    ("fixed: {scene: wall}\ngrid:\n  case: [{name: a}, {name: b, scene: table}]\n",
     "scene is set in both fixed and grid case[1] ('b'); set it in one"),
    ("grid:\n  seed: [0, 1]\n  case: [{name: a, seed: 2}]\n",
     "seed is set in both grid (axis seed) and grid case[0] ('a')"),
    ("grid:\n  case: [{name: a, seed: 2}]\npoints: [{seed: 1}]\n",
     "seed is set in both points[0] and grid case[0] ('a'); set it in one"),
    ("grid:\n- {seed: [0]}\n- case: [{name: a}]\n  engine: [{name: b, cost: sad}, {name: c}]\n"
     "  cost: [ssd]\n", "cost is set in both grid[1] (axis cost) and grid[1] engine[0] ('b')"),
    ("grid:\n  case: [{scene: wall}]\n", "grid: case[0]: a bundle (a mapping on a grid axis) "
                                         "needs a name"),
    ("grid:\n  case: [{name: a}, {name: a, scene: wall}]\n",
     "grid: case[1]: the name 'a' is used twice on this axis (also grid: case[0])"),
    ("grid:\n  case: [{name: a}, wall]\n", "grid: case[0]: expected a number"),
    ("grid:\n  case: [{name: a, stripe: 3}]\n",
     "grid: case[0] ('a'): unknown parameter 'stripe'"),
    ("kind: engines\ngrid: {seed: [1]}\n", "kind is a key of a benchmark suite (activestereo "
                                          "bench), not of a sweep file"),
    ("repeats: 3\ngrid: {seed: [1]}\n", "repeats is a key of a benchmark suite"),
    ("settings: {}\ngrid: {seed: [1]}\n", "settings is a key of a benchmark suite"),
])
def test_bundle_refusals_are_one_line_naming_the_file_and_both_places(tmp_path, text, words):
    path = write(tmp_path, text, "bad.yaml")
    with pytest.raises(pointfile.SweepConfigError) as err:
        plan.plan_points(pointfile.load_sweep(path), plan.runner_api())
    message = str(err.value)
    assert words in message and "\n" not in message and str(path) in message


def test_bundles_of_one_axis_may_set_the_same_parameter(tmp_path):
    """Bundles of one axis never meet in a point: each may set what the others set."""
    config = pointfile.load_sweep(write(tmp_path, """
        grid:
          case: [{name: a, scene: wall, wt: 2}, {name: b, scene: table, wt: 3}]
          engine: [{name: st, engine: spacetime}]
    """))
    assert [p["wt"] for p in plan.expand(config)] == [2, 3]


def test_suites_take_kind_repeats_and_settings(tmp_path):
    config = pointfile.parse_suite({"kind": "stereo", "repeats": 2,
                                    "settings": {"width": 64, "targets": {"snb": 3}}}, "s")
    assert (config.kind, config.repeats, config.settings) == (
        "stereo", 2, {"width": 64, "targets": {"snb": 3}})
    assert pointfile.parse_suite({"grid": {"seed": [1]}}, "s").kind == "engines"
    assert plan.expand(pointfile.parse_suite({}, "s")) == [{}]  # no points: one, empty
    for data, words in (({"repeats": 0}, "repeats: expected an integer >= 1"),
                        ({"settings": [1]}, "settings: expected a mapping"),
                        ({"kind": 3}, "kind: expected a name")):
        with pytest.raises(pointfile.SweepConfigError, match=words):
            pointfile.parse_suite(data, "s")


OLD_SUITE = """
    name: old
    repeats: 2
    defaults: {scale: 0.2, wt: 3, cost: sad}
    cases:
      - {name: wall, scene: wall, cost: ssd}
      - {name: gray6, scene: table, pattern: gray, wt: 6}
    engines:
      - {name: st, engine: spacetime, cost: zncc}
      - {name: bm, engine: bm}
      - {name: opencv-bm, engine: opencv-bm, window: [5, 5]}
      - {name: opencv-sgbm, engine: opencv-sgbm, window: [5, 5]}
"""

NEW_SUITE = """
    name: new
    repeats: 2
    fixed: {scale: 0.2}
    grid:
      case:
        - {name: wall, scene: wall}
        - {name: gray6, scene: table, pattern: gray, wt: 6}
      engine:
        - {name: st, engine: spacetime}
        - {name: bm, engine: bm}
        - {name: opencv-bm, engine: opencv-bm, window: [5, 5]}
        - {name: opencv-sgbm, engine: opencv-sgbm, window: [5, 5]}
"""


def test_old_suite_format_is_read_with_its_note_and_its_precedence(tmp_path, capsys):
    path = write(tmp_path, OLD_SUITE, "old.yaml")
    suite = bench.load_suite(str(path))
    err = capsys.readouterr().err
    assert err == (f"note: {path}: defaults/cases/engines is the old suite format; write fixed "
                   "and grid: {case: [...], engine: [...]} (read until 0.3.0)\n")
    assert suite["kind"] == "engines" and suite["repeats"] == 2
    p = suite["points"]
    # defaults, then the case, then the engine, later ones winning; a spatial engine: wt 1
    assert p["wall", "st"]["cost"] == "zncc" and p["wall", "bm"]["cost"] == "ssd"
    assert p["gray6", "bm"]["cost"] == "sad"
    assert (p["wall", "st"]["wt"], p["gray6", "st"]["wt"], p["gray6", "bm"]["wt"]) == (3, 6, 1)
    assert suite["config"]["fixed"] == {"scale": 0.2, "wt": 3, "cost": "sad"}
    assert [c["name"] for c in suite["config"]["grid"]["case"]] == ["wall", "gray6"]


def test_new_suite_format_gives_the_points_of_the_rules(tmp_path, capsys):
    suite = bench.load_suite(str(write(tmp_path, NEW_SUITE, "new.yaml")))
    assert capsys.readouterr().err == ""  # no note
    p = suite["points"]
    assert list(p) == [(c, e) for c in ("wall", "gray6")
                       for e in ("st", "bm", "opencv-bm", "opencv-sgbm")]
    for (case, engine), point in p.items():
        raw = {"scale": 0.2, **{k: v for c in suite["cases"] if c["name"] == case
                                for k, v in c.items() if k != "name"},
               **{k: v for e in suite["engines"] if e["name"] == engine
                  for k, v in e.items() if k != "name"}}
        if engine != "st":  # spatial engines match one frame, even on the wt-6 case
            raw["wt"] = 1
        assert point == parameters.check_point(raw)
    assert p["gray6", "st"]["wt"] == 6 and p["gray6", "bm"]["wt"] == 1
