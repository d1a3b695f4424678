"""Seeded fuzz of the files a run leaves behind: stage files (experiments.harness.stages) and dataset
folders (sim.dataset).

Each case copies a fixture built once, damages one thing (a truncation, a flipped bit, a wrong
key, a removed or an added file) and reads it back. A damaged stage must be recomputed (one
line saying why) and give the numbers of the first run; a damaged dataset must be refused with
a one-line ValueError. The only other outcome allowed is a damage that reads back as the same
JSON (a flipped ``e`` of an exponent that becomes ``E``): then the numbers must be the same.
Never another exception, never other numbers.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from experiments.harness.stages import StageStore
from sim import dataset as contract
from sim.io import atomic_write_text, write_pfm

SEED = 15
STAGE_CASES = 200
DATASET_CASES = 200


def _flip_bit(path: Path, rng) -> None:
    data = bytearray(path.read_bytes())
    data[rng.integers(len(data))] ^= 1 << int(rng.integers(8))
    path.write_bytes(bytes(data))


def _truncate(path: Path, rng) -> None:
    data = path.read_bytes()
    path.write_bytes(data[:rng.integers(len(data))])


def _json_or_none(path: Path):
    try:
        return json.loads(path.read_bytes())
    except (OSError, ValueError):
        return None


# -------------------------------------------------------------------------------- stages

STAGES = ("alpha", "beta", "gamma")


def _compute(out: Path, name: str, calls: list[str]):
    """A stage that writes two files under ``out`` and returns numbers, the same each time."""
    def compute():
        calls.append(name)
        rng = np.random.default_rng(len(name))
        disp = rng.uniform(0, 60, (6, 8)).astype(np.float32)
        maps = [f"maps/{name}/{i:04d}.pfm" for i in range(2)]
        for i, rel in enumerate(maps):
            write_pfm(out / rel, disp + i)
        atomic_write_text(out / f"figures/{name}.txt", f"{name} {disp.sum():.6f}\n")
        result = {"rms": float(disp.std()), "cells": {str(i): float(disp[i].mean())
                                                      for i in range(6)},
                  "n": int(disp.size), "map": maps[0]}
        return result, [*maps, f"figures/{name}.txt"]
    return compute


def _run_stages(out: Path) -> tuple[dict, list[str]]:
    calls: list[str] = []
    store = StageStore(out, {"scale": 0.25, "trials": 5}, version=1, code="fuzz", label="fuzz")
    results = {name: store.run(name, {}, _compute(out, name, calls)) for name in STAGES}
    return results, calls


@pytest.fixture(scope="module")
def stage_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("stages") / "run"
    results, calls = _run_stages(out)
    assert calls == list(STAGES)
    records = {rel: contract.file_record(out / rel) for rel in _files_of(out)
               if not rel.startswith("stages/")}  # a recomputed stage has another time
    return out, json.loads(json.dumps(results)), records


def _files_of(out: Path) -> list[str]:
    return sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())


_WRONG_KEYS = [("files", "filez"), ("result", "resul"), ("key", "kee"),
               ("computed_s", "computed"), ("record_sha256", "record")]


def _damage_stage(out: Path, rng) -> tuple[str, str]:
    """Damage one thing of one stage; returns (stage, what was done)."""
    stage = STAGES[rng.integers(len(STAGES))]
    path = out / "stages" / f"{stage}.json"
    saved = json.loads(path.read_text())
    kind = rng.choice(["truncate json", "flip json", "wrong key", "wrong type", "edit number",
                       "truncate file", "flip file", "remove file"])
    files = sorted(saved["files"])
    target = out / files[rng.integers(len(files))]
    if kind == "truncate json":
        _truncate(path, rng)
    elif kind == "flip json":
        _flip_bit(path, rng)
    elif kind == "wrong key":
        old, new = _WRONG_KEYS[rng.integers(len(_WRONG_KEYS))]
        saved[new] = saved.pop(old)
        path.write_text(json.dumps(saved))
    elif kind == "wrong type":
        field = ["files", "result", "computed_s"][rng.integers(3)]
        saved[field] = [saved[field]] if field != "files" else sorted(saved["files"])
        path.write_text(json.dumps(saved))
    elif kind == "edit number":
        saved["result"]["cells"]["2"] += 1e-9
        path.write_text(json.dumps(saved))
    elif kind == "truncate file":
        _truncate(target, rng)
    elif kind == "flip file":
        _flip_bit(target, rng)
    else:
        target.unlink()
    return stage, f"{kind} ({target.relative_to(out)})" if "file" in kind else kind


def test_damaged_stage_files_are_recomputed(stage_run, tmp_path, capsys):
    base, results, records = stage_run
    rng = np.random.default_rng(SEED)
    original = {name: _json_or_none(base / "stages" / f"{name}.json") for name in STAGES}
    recomputed = 0
    for case in range(STAGE_CASES):
        out = tmp_path / f"case{case}"
        shutil.copytree(base, out)
        stage, what = _damage_stage(out, rng)
        same_json = _json_or_none(out / "stages" / f"{stage}.json") == original[stage]
        file_intact = "file" not in what or all(
            (out / rel).is_file() and contract.file_record(out / rel) == records[rel]
            for rel in records)
        capsys.readouterr()
        got, calls = _run_stages(out)
        said = capsys.readouterr().out.splitlines()
        label = f"case {case}: {stage}: {what}"
        assert json.loads(json.dumps(got)) == results, label
        if same_json and file_intact:  # the damage reads back as the same stage
            assert calls in ([], [stage]), label
        else:
            assert calls == [stage], (label, said)
            why = [line for line in said if line.startswith(f"[fuzz] {stage} ... (recomputing: ")]
            assert len(why) == 1, (label, said)
            recomputed += 1
        assert {rel: contract.file_record(out / rel) for rel in records} == records, label
        shutil.rmtree(out)
    assert recomputed > 0.9 * STAGE_CASES


# ------------------------------------------------------------------------------ datasets

@pytest.fixture(scope="module")
def dataset_fixture(tmp_path_factory):
    """A dynamic 3-frame capture at scale 0.1 (64 x 48), written once, and its loaded data."""
    import scenes
    from sim.geometry import Rig
    from sim.patterns import pattern_set
    from sim.render import render_capture

    rig = Rig.default(scale=0.1)
    p = rig.projector
    patterns = pattern_set("snb", width=p.width, height=p.height, stripe_px=1)
    capture = render_capture(scenes.load_scene("table-moving", frames=3), rig, patterns,
                             n_frames=3, seed=0)
    root = contract.write_dataset(capture, tmp_path_factory.mktemp("datasets") / "base")
    return root, contract.load_dataset(root)


def _same_data(a: contract.Dataset, b: contract.Dataset) -> bool:
    arrays = ("left", "right", "gt_disparity", "gt_disparity_right", "depth", "mask",
              "gt_disparity_frames", "mask_frames")
    return all(np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True) for k in arrays) \
        and json.dumps(a.calib, default=str) == json.dumps(b.calib, default=str) \
        and json.dumps(a.meta) == json.dumps(b.meta)


def _damage_dataset(root: Path, rng) -> str:
    """Damage one thing of the dataset folder ``root``; returns what was done."""
    listed = sorted(json.loads((root / contract.CAPTURE_JSON).read_text())["files"])
    name = listed[rng.integers(len(listed))]
    kind = rng.choice(["truncate", "flip", "flip", "remove", "truncate capture.json",
                       "flip capture.json", "remove capture.json", "add unlisted"])
    if kind == "truncate":
        _truncate(root / name, rng)
    elif kind == "flip":
        _flip_bit(root / name, rng)
    elif kind == "remove":
        (root / name).unlink()
    elif kind == "truncate capture.json":
        _truncate(root / contract.CAPTURE_JSON, rng)
    elif kind == "flip capture.json":
        _flip_bit(root / contract.CAPTURE_JSON, rng)
    elif kind == "remove capture.json":
        (root / contract.CAPTURE_JSON).unlink()
    else:
        folder, source = [(contract.LEFT_FRAMES, contract.frame_file(contract.LEFT_IMAGE, 0)),
                          (contract.DISP_LEFT_FRAMES, contract.DISP_LEFT),
                          (contract.DEPTH_LEFT_FRAMES, contract.DEPTH_LEFT)][rng.integers(3)]
        name = f"{folder}/{int(rng.integers(3, 10)):04d}{Path(source).suffix}"
        shutil.copyfile(root / source, root / name)
    return f"{kind} {name}" if "capture.json" not in kind else kind


def test_damaged_datasets_are_refused_in_one_line(dataset_fixture, tmp_path):
    base, reference = dataset_fixture
    rng = np.random.default_rng(SEED + 1)
    meta = json.loads((base / contract.CAPTURE_JSON).read_text())
    kinds = {}
    for case in range(DATASET_CASES):
        root = tmp_path / f"case{case}"
        shutil.copytree(base, root)
        what = _damage_dataset(root, rng)
        label = f"case {case}: {what}"
        same_json = _json_or_none(root / contract.CAPTURE_JSON) == meta
        try:
            ds = contract.load_dataset(root)
        except ValueError as exc:
            text = str(exc)
            assert "\n" not in text and str(root) in text and "render it again" in text, label
            kinds[what.split()[0]] = kinds.get(what.split()[0], 0) + 1
        else:
            # read back the same: a capture.json flip that JSON reads the same, or a flip in a
            # file that is not read (gt_points.ply, rig.yaml, the right per-frame GT), which
            # the full check still sees
            assert _same_data(ds, reference), label
            if not ("capture.json" in what and same_json):
                with pytest.raises(ValueError, match="sha256"):
                    contract.verify_dataset(root, checksums=True)
        shutil.rmtree(root)
    assert sum(kinds.values()) > 0.8 * DATASET_CASES, kinds
    assert all(kinds.get(k, 0) >= 10 for k in ("truncate", "flip", "remove", "add")), kinds
