"""sim.dataset: the folder contract's names, write_dataset and load_dataset.

Readers are checked on folders written here with sim.io (our layout and Middlebury 2014's),
the writer on synthetic captures (every array round-trips) and on rendered scenes (calib.txt's
vmin/vmax, the beyond-search-range share, the coloured gt_points.ply).
"""

from __future__ import annotations

import ast
import errno
import hashlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sim import dataset as contract
from sim.capture import Capture, ViewGroundTruth
from sim.dataset import (
    SearchRangeCheck,
    check_search_range,
    file_list,
    frame_file,
    load_dataset,
    to_grey_float,
    write_dataset,
)
from sim.geometry import Rig
from sim.io import read_calib_txt, read_pfm, read_png, write_calib_txt, write_pfm, write_png
from sim.sensor import SensorModel

H, W = 6, 9
REPO = Path(__file__).resolve().parents[1]


def calib(width=W, height=H, ndisp=8):
    k = np.array([[50.0, 0, (width - 1) / 2], [0, 50.0, (height - 1) / 2], [0, 0, 1]])
    return {"cam0": k, "cam1": k, "doffs": 0.0, "baseline": 100.0, "width": width,
            "height": height, "ndisp": ndisp}


def write_capture(root, n_frames=3, *, per_frame=True, seed=0):
    """A dataset in our layout: frame folders, GT with INF, masks, per-frame GT."""
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    write_calib_txt(root / "calib.txt", calib())
    lefts = rng.integers(0, 256, (n_frames, H, W), dtype=np.uint8)
    rights = rng.integers(0, 256, (n_frames, H, W), dtype=np.uint8)
    for i in range(n_frames):
        write_png(root / "im0" / f"{i:04d}.png", lefts[i])
        write_png(root / "im1" / f"{i:04d}.png", rights[i])
    write_png(root / "im0.png", lefts[0])
    write_png(root / "im1.png", rights[0])
    gt = rng.uniform(1, 5, (H, W)).astype(np.float32)
    gt[0, :] = np.inf
    write_pfm(root / "disp0GT.pfm", gt)
    write_pfm(root / "disp1GT.pfm", gt + 0.5)
    write_pfm(root / "depth0GT.pfm", 5.0 / gt)
    mask = np.full((H, W), 255, np.uint8)
    mask[0] = 0
    mask[:, 0] = 128
    write_png(root / "mask0nocc.png", mask)
    gts = []
    if per_frame:
        for i in range(n_frames):
            g = gt + i
            gts.append(g)
            write_pfm(root / "disp0GT" / f"{i:04d}.pfm", g)
            write_png(root / "mask0nocc" / f"{i:04d}.png", np.roll(mask, i, axis=1))
    (root / "capture.json").write_text(json.dumps({"scene": "synthetic", "seed": seed}))
    contract.write_file_list(root)
    return lefts, rights, gt, mask, gts


def reseal(root):
    """List the files now in ``root`` in its capture.json, as if it had been written so."""
    contract.write_file_list(root)


def test_load_our_layout(tmp_path):
    lefts, rights, gt, mask, gts = write_capture(tmp_path / "ds")
    ds = load_dataset(tmp_path / "ds")
    assert ds.left.dtype == np.float32 and ds.left.shape == (3, H, W)
    np.testing.assert_allclose(ds.left, lefts / 255.0, atol=1e-7)
    np.testing.assert_allclose(ds.right, rights / 255.0, atol=1e-7)
    assert ds.n_frames == 3 and ds.shape == (H, W) and ds.ndisp == 8
    assert np.isnan(ds.gt_disparity[0]).all()  # INF -> NaN
    np.testing.assert_array_equal(ds.gt_disparity[1:], gt[1:])
    np.testing.assert_array_equal(ds.gt_disparity_right[1:], gt[1:] + 0.5)
    np.testing.assert_allclose(ds.depth[1:], 5.0 / gt[1:])
    np.testing.assert_array_equal(ds.mask, mask)
    assert ds.gt_disparity_frames.shape == (3, H, W)
    np.testing.assert_array_equal(ds.gt_disparity_frames[2, 1:], gts[2][1:])
    g2, m2 = ds.gt_for_frame(2)
    np.testing.assert_array_equal(m2, np.roll(mask, 2, axis=1))
    assert ds.meta == json.loads((tmp_path / "ds" / "capture.json").read_text())
    assert ds.meta["seed"] == 0 and ds.meta["files"] == file_list(tmp_path / "ds")
    assert ds.focal_px == 50.0 and ds.baseline_m == pytest.approx(0.1)
    assert ds.path == tmp_path / "ds"
    with pytest.raises(ValueError, match="out of range"):
        ds.gt_for_frame(3)


def test_frames_limit_and_static_gt(tmp_path):
    write_capture(tmp_path / "ds", n_frames=4, per_frame=False)
    ds = load_dataset(tmp_path / "ds", frames=2)
    assert ds.left.shape == (2, H, W) and ds.gt_disparity_frames is None
    g, m = ds.gt_for_frame(1)  # static scene: frame 0's GT for every frame
    assert g is ds.gt_disparity and m is ds.mask


def test_middlebury_folder_colour_to_grey(tmp_path):
    import cv2

    rng = np.random.default_rng(1)
    root = tmp_path / "mb"
    root.mkdir()
    rgb0 = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    rgb1 = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    write_png(root / "im0.png", rgb0)
    write_png(root / "im1.png", rgb1)
    write_calib_txt(root / "calib.txt", calib())
    gt = rng.uniform(0, 4, (H, W)).astype(np.float32)
    gt[2, 3] = np.inf
    write_pfm(root / "disp0GT.pfm", gt)
    ds = load_dataset(root)
    assert ds.left.shape == (1, H, W)
    # OpenCV's grey conversion (same Rec. 601 weights, rounded to uint8)
    ref = cv2.cvtColor(rgb0, cv2.COLOR_RGB2GRAY) / 255.0
    np.testing.assert_allclose(ds.left[0], ref, atol=0.51 / 255)
    assert np.isnan(ds.gt_disparity[2, 3])
    assert ds.mask is None and ds.depth is None and ds.meta == {}


def test_to_grey_float_uint16():
    a = np.array([[0, 65535]], np.uint16)
    np.testing.assert_array_equal(to_grey_float(a), [[0.0, 1.0]])
    with pytest.raises(ValueError, match="uint8 or uint16"):
        to_grey_float(np.zeros((2, 2), np.float32))


def test_missing_files_named(tmp_path):
    write_capture(tmp_path / "ds", per_frame=False)
    (tmp_path / "ds" / "calib.txt").unlink()
    with pytest.raises(ValueError, match="calib.txt, listed in capture.json, is missing"):
        load_dataset(tmp_path / "ds")
    reseal(tmp_path / "ds")
    with pytest.raises(FileNotFoundError, match="calib.txt"):
        load_dataset(tmp_path / "ds")
    with pytest.raises(FileNotFoundError, match="no such dataset"):
        load_dataset(tmp_path / "nowhere")

    root = tmp_path / "mb"
    root.mkdir()
    write_calib_txt(root / "calib.txt", calib())
    write_png(root / "im0.png", np.zeros((H, W), np.uint8))
    with pytest.raises(FileNotFoundError, match="im1"):
        load_dataset(root)
    write_png(root / "im1.png", np.zeros((H, W), np.uint8))
    assert load_dataset(root).gt_disparity is None
    with pytest.raises(FileNotFoundError, match="disp0GT.pfm"):
        load_dataset(root, require_gt=True)


def test_mismatched_shapes(tmp_path):
    root = tmp_path / "mb"
    root.mkdir()
    write_calib_txt(root / "calib.txt", calib())
    write_png(root / "im0.png", np.zeros((H, W), np.uint8))
    write_png(root / "im1.png", np.zeros((H, W + 1), np.uint8))
    with pytest.raises(ValueError, match="right images"):
        load_dataset(root)
    write_png(root / "im1.png", np.zeros((H, W), np.uint8))
    write_pfm(root / "disp0GT.pfm", np.zeros((H - 1, W), np.float32))
    with pytest.raises(ValueError, match="disp0GT.pfm"):
        load_dataset(root)
    (root / "disp0GT.pfm").unlink()
    write_png(root / "mask0nocc.png", np.zeros((H, W - 2), np.uint8))
    with pytest.raises(ValueError, match="mask0nocc.png"):
        load_dataset(root)
    (root / "mask0nocc.png").unlink()
    write_calib_txt(root / "calib.txt", calib(width=W + 3))
    with pytest.raises(ValueError, match="calib.txt"):
        load_dataset(root)


def test_per_frame_gt_count_must_match(tmp_path):
    write_capture(tmp_path / "ds", n_frames=3)
    (tmp_path / "ds" / "disp0GT" / "0002.pfm").unlink()
    reseal(tmp_path / "ds")
    with pytest.raises(ValueError, match="disp0GT"):
        load_dataset(tmp_path / "ds")
    assert load_dataset(tmp_path / "ds", frames=2).gt_disparity_frames.shape == (2, H, W)


def test_frame_count_mismatch(tmp_path):
    write_capture(tmp_path / "ds", n_frames=3, per_frame=False)
    (tmp_path / "ds" / "im1" / "0002.png").unlink()
    reseal(tmp_path / "ds")
    with pytest.raises(ValueError, match="3 left frames but 2 right"):
        load_dataset(tmp_path / "ds")


# --------------------------------------------------------------------------- the names


NAMES = {k: getattr(contract, k) for k in contract.__all__
         if k.isupper() and isinstance(getattr(contract, k), str)}


def test_frame_file_names():
    assert frame_file(contract.DISP_LEFT, 3) == "disp0GT/0003.pfm"
    assert frame_file(contract.MASK_LEFT, None) == contract.MASK_LEFT
    assert frame_file(contract.LEFT_IMAGE, 12) == "im0/0012.png"
    # each per-frame folder is its frame-0 file's name without the suffix
    for folder, single in [(contract.LEFT_FRAMES, contract.LEFT_IMAGE),
                           (contract.RIGHT_FRAMES, contract.RIGHT_IMAGE),
                           (contract.DISP_LEFT_FRAMES, contract.DISP_LEFT),
                           (contract.DISP_RIGHT_FRAMES, contract.DISP_RIGHT),
                           (contract.DEPTH_LEFT_FRAMES, contract.DEPTH_LEFT),
                           (contract.MASK_LEFT_FRAMES, contract.MASK_LEFT)]:
        assert frame_file(single, 0).split("/")[0] == folder
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="frame must be"):
            frame_file(contract.DISP_LEFT, bad)


def _code_strings(path: Path):
    """(line, text) of every string constant in ``path`` that is not a docstring."""
    tree = ast.parse(path.read_text())
    docs = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docs.add(id(body[0].value))
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            yield node.lineno, node.value


def _names_a_file(text: str) -> bool:
    """A string used as a path (no white space) with a dataset name as one of its parts; prose
    (help texts, messages) that mentions a file is not a path."""
    return not re.search(r"\s", text) and any(
        part in NAMES.values() for part in re.split(r"[/\\]", text))


def test_names_are_spelled_only_in_the_contract_module():
    found = [f"{path.relative_to(REPO)}:{line}: {text!r}"
             for package in ("sim", "stereo", "scenes", "experiments")
             for path in sorted((REPO / package).rglob("*.py"))
             if path != REPO / "sim" / "dataset" / "names.py"
             for line, text in _code_strings(path) if _names_a_file(text)]
    assert not found, "dataset file names spelled outside sim/dataset/names.py (use its " \
        "constants):\n" \
        + "\n".join(found)
    spelled = [text for _, text in _code_strings(REPO / "sim" / "dataset" / "names.py")]
    for key, name in NAMES.items():
        assert spelled.count(name) == 1, f"{key} = {name!r} is spelled {spelled.count(name)} times"
    assert len(set(NAMES.values())) == len(NAMES)


def test_the_scan_finds_a_spelled_name():
    assert _names_a_file("disp0GT.pfm") and _names_a_file("disp0GT") and _names_a_file("/im0")
    assert not _names_a_file("dataset folder with disp0GT.pfm") and not _names_a_file("im00")


# ----------------------------------------------------------------- writer, synthetic captures


def _view(rig, rng, z0, *, empty_rows=2, no_surface=False) -> ViewGroundTruth:
    h, w = rig.left.height, rig.left.width
    depth = (z0 + 0.002 * np.arange(w))[None, :].repeat(h, 0).astype(np.float32)
    depth[:empty_rows] = np.inf
    if no_surface:
        depth[:] = np.inf
    valid = np.isfinite(depth)
    disp = rig.depth_to_disparity(depth).astype(np.float32)
    proj = np.where(valid, rng.uniform(0, 200, (h, w)), np.nan).astype(np.float32)
    return ViewGroundTruth(depth=depth, disparity=disp, nonoccluded=rng.random((h, w)) < 0.8,
                           lit=rng.random((h, w)) < 0.9, proj_col=proj, proj_row=proj + 1,
                           normals=np.zeros((h, w, 3), np.float32),
                           object_id=np.where(valid, 0, -1).astype(np.int16))


def synthetic_capture(n=3, *, dynamic=False, bits=8, seed=0, no_surface=False) -> Capture:
    """A Capture built by hand on the scale-0.25 rig (160 x 120, f = 150 px, B = 0.1 m)."""
    rig = Rig.default(scale=0.25)
    rng = np.random.default_rng(seed)
    sensor = SensorModel(bits=bits)
    h, w = rig.left.height, rig.left.width
    left = rng.integers(0, sensor.max_dn + 1, (n, h, w)).astype(sensor.dtype)
    right = rng.integers(0, sensor.max_dn + 1, (n, h, w)).astype(sensor.dtype)
    rad = np.zeros((n, h, w), np.float32)
    if dynamic:
        gl = tuple(_view(rig, rng, 1.0 + 0.1 * f, no_surface=no_surface) for f in range(n))
        gr = tuple(_view(rig, rng, 1.05 + 0.1 * f, no_surface=no_surface) for f in range(n))
    else:
        gl = (_view(rig, rng, 1.0, no_surface=no_surface),) * n
        gr = (_view(rig, rng, 1.05, no_surface=no_surface),) * n
    return Capture(left=left, right=right, radiance_left=rad, radiance_right=rad,
                   ambient_left=rad, ambient_right=rad, gt_left=gl, gt_right=gr,
                   pattern_index=np.arange(n) % 3, rig=rig, sensor=sensor, seed=seed,
                   meta={"scene": "synthetic"})


def _with_nan(a):
    return np.where(np.isfinite(a), a, np.nan)


@pytest.mark.parametrize("dynamic", [False, True])
def test_written_then_read_round_trip(tmp_path, dynamic):
    import cv2
    import trimesh

    cap = synthetic_capture(4, dynamic=dynamic)
    out = write_dataset(cap, tmp_path / "ds")
    assert out == tmp_path / "ds"
    ds = load_dataset(out)
    np.testing.assert_array_equal(ds.left, cap.left / np.float32(255))
    np.testing.assert_array_equal(ds.right, cap.right / np.float32(255))
    np.testing.assert_array_equal(read_png(out / contract.LEFT_IMAGE), cap.left[0])
    np.testing.assert_array_equal(read_png(out / contract.RIGHT_IMAGE), cap.right[0])
    gl, gr = cap.gt_left[0], cap.gt_right[0]
    np.testing.assert_array_equal(ds.gt_disparity, _with_nan(gl.disparity))
    np.testing.assert_array_equal(ds.gt_disparity_right, _with_nan(gr.disparity))
    np.testing.assert_array_equal(ds.depth, _with_nan(gl.depth))
    np.testing.assert_array_equal(ds.mask, gl.mask())
    np.testing.assert_array_equal(read_png(out / contract.MASK_RIGHT), gr.mask())
    for f in range(cap.n_frames):
        np.testing.assert_array_equal(read_png(out / frame_file(contract.LEFT_IMAGE, f)),
                                      cap.left[f])
        np.testing.assert_array_equal(read_png(out / frame_file(contract.RIGHT_IMAGE, f)),
                                      cap.right[f])
    if dynamic:
        assert ds.gt_disparity_frames.shape == (4, *cap.shape)
        for f in range(cap.n_frames):
            g, m = ds.gt_for_frame(f)
            np.testing.assert_array_equal(g, _with_nan(cap.gt_left[f].disparity))
            np.testing.assert_array_equal(m, cap.gt_left[f].mask())
            np.testing.assert_array_equal(read_pfm(out / frame_file(contract.DISP_RIGHT, f)),
                                          cap.gt_right[f].disparity)
            np.testing.assert_array_equal(read_pfm(out / frame_file(contract.DEPTH_LEFT, f)),
                                          cap.gt_left[f].depth)
    else:
        assert ds.gt_disparity_frames is None and ds.mask_frames is None
        assert not (out / contract.DISP_LEFT_FRAMES).exists()
    calib = read_calib_txt(out / contract.CALIB)
    np.testing.assert_array_equal(calib["cam0"], cap.rig.left.K)
    assert calib["ndisp"] == cap.rig.ndisp and calib["baseline"] == pytest.approx(100.0)
    fs = cv2.FileStorage(str(out / contract.RIG_YAML), cv2.FILE_STORAGE_READ)
    np.testing.assert_array_equal(fs.getNode("K2").mat(), cap.rig.right.K)
    fs.release()
    cloud = trimesh.load(out / contract.GT_POINTS)
    np.testing.assert_array_equal(cloud.vertices,
                                  gl.points(cap.rig.left).astype(np.float32))
    assert ds.meta["scene"] == "synthetic" and ds.meta["n_frames"] == 4
    assert ds.meta["dynamic"] is dynamic and ds.meta["pattern_index"] == [0, 1, 2, 0]
    assert ds.meta["image_size"] == [160, 120]
    assert ds.meta["beyond_search_range"] == check_search_range(cap).to_dict()


@pytest.mark.parametrize("dynamic", [False, True])
def test_a_dataset_without_projector_ground_truth(tmp_path, dynamic):
    """``projector_gt=False`` (what ``reproduce`` writes) leaves out the four projector
    coordinate maps of every frame and nothing else; the reader gives None for them and the
    same arrays for the rest."""
    cap = synthetic_capture(4, dynamic=dynamic)
    full = write_dataset(cap, tmp_path / "full")
    lean = write_dataset(cap, tmp_path / "lean", projector_gt=False)
    names = {p.relative_to(full).as_posix() for p in full.rglob("*") if p.is_file()}
    kept = {p.relative_to(lean).as_posix() for p in lean.rglob("*") if p.is_file()}
    gone = names - kept
    per_frame = 4 * (cap.n_frames if dynamic else 0)
    assert kept <= names and len(gone) == 4 + per_frame
    from sim.dataset.names import PROJ_GT_FRAMES

    assert all(name.split("/")[0].removesuffix(".pfm") in PROJ_GT_FRAMES
               for name in gone)
    a, b = load_dataset(full), load_dataset(lean)
    assert a.proj_col is not None and b.proj_col is None and b.proj_row_right is None
    np.testing.assert_array_equal(a.gt_disparity, b.gt_disparity)
    np.testing.assert_array_equal(a.left, b.left)


def test_uint16_images_and_their_point_colours(tmp_path):
    import trimesh

    cap = synthetic_capture(3, bits=12)
    out = write_dataset(cap, tmp_path / "ds")
    np.testing.assert_array_equal(read_png(out / contract.LEFT_IMAGE), cap.left[0])
    grey = cap.left[0][cap.gt_left[0].valid]
    expected = np.rint(grey * (255.0 / 4095)).astype(np.uint8)
    colours = trimesh.load(out / contract.GT_POINTS).colors
    np.testing.assert_array_equal(colours[:, :3], np.repeat(expected[:, None], 3, axis=1))


def test_no_ground_truth_falls_back_to_the_working_range(tmp_path):
    cap = synthetic_capture(3, no_surface=True)
    calib = read_calib_txt(write_dataset(cap, tmp_path / "ds") / contract.CALIB)
    vmin, vmax = cap.rig.disparity_range()
    assert calib["vmin"] == pytest.approx(vmin) and calib["vmax"] == pytest.approx(vmax)
    check = check_search_range(cap)
    assert check == SearchRangeCheck(0.0, None, None, cap.rig.ndisp, 0, in_view=False,
                                     working_range=cap.rig.working_range)
    assert check.notice().startswith("warning: no pixel of the left camera sees a surface")
    assert check.to_dict() == {"share": 0.0, "min_disparity": None, "max_disparity": None,
                               "ndisp": cap.rig.ndisp, "min_disp": 0}
    meta = json.loads((tmp_path / "ds" / contract.CAPTURE_JSON).read_text())
    assert meta["beyond_search_range"]["share"] == 0.0


def test_rig_calib_keeps_the_working_range_by_default(tmp_path):
    rig = Rig.default(scale=0.25)
    default = read_calib_txt(rig.write_calib_txt(tmp_path / "a.txt"))
    assert (default["vmin"], default["vmax"]) == pytest.approx(rig.disparity_range())
    given = read_calib_txt(rig.write_calib_txt(tmp_path / "b.txt", vmin=3, vmax=17))
    assert (given["vmin"], given["vmax"]) == (3, 17) and given["ndisp"] == rig.ndisp


def test_search_range_notice_text():
    check = SearchRangeCheck(share=0.065, min_disparity=20.3, max_disparity=71.2, ndisp=64)
    text = check.notice()
    assert "\n" not in text and text.startswith("note: 6.5 % of the evaluated pixels")
    assert "> 63 px (max 71.2)" in text and "ndisp = 64" in text and "--max-disp 73" in text
    assert "count as errors" in text
    assert SearchRangeCheck(0.0, 20.0, 60.0, 64).notice() is None


# ------------------------------------------------------------------ writer, rendered scenes


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """{name: (capture, folder)} of `slanted` with a 0.15 m baseline (static; the near end of
    its side wall is beyond the search range) and `table-moving` (3 frames), scale 0.25,
    written by write_dataset."""
    import scenes
    from sim.patterns import pattern_set
    from sim.render import render_capture

    root = tmp_path_factory.mktemp("rendered")
    out = {}
    for name, frames, baseline in (("slanted", None, 0.15), ("table-moving", 3, 0.10)):
        rig = Rig.default(scale=0.25, baseline=baseline)
        pats = pattern_set("snb", width=rig.projector.width, height=rig.projector.height)
        cap = render_capture(scenes.load_scene(name, frames=frames), rig, pats, seed=0,
                             n_frames=frames, cache=False)
        out[name] = cap, write_dataset(cap, root / name)
    return out


def _gt_frames(folder: Path, meta: dict):
    """(disparity, mask) pairs of every frame, as read back from the files."""
    if not meta["dynamic"]:
        return [(read_pfm(folder / contract.DISP_LEFT), read_png(folder / contract.MASK_LEFT))]
    return [(read_pfm(folder / frame_file(contract.DISP_LEFT, f)),
             read_png(folder / frame_file(contract.MASK_LEFT, f))) for f in range(meta["n_frames"])]


@pytest.mark.parametrize("name", ["slanted", "table-moving"])
def test_calib_vmin_vmax_bound_the_ground_truth(rendered, name):
    _, folder = rendered[name]
    meta = json.loads((folder / contract.CAPTURE_JSON).read_text())
    gt = np.concatenate([d[np.isfinite(d)] for d, _ in _gt_frames(folder, meta)])
    calib = read_calib_txt(folder / contract.CALIB)
    assert calib["vmin"] == math.floor(gt.min()) and calib["vmax"] == math.ceil(gt.max())
    assert calib["ndisp"] == Rig.default(scale=0.25).ndisp
    if name == "table-moving":  # the moving box's frames widen the range of frame 0 alone
        d0 = read_pfm(folder / contract.DISP_LEFT)
        assert gt.max() >= d0[np.isfinite(d0)].max()


@pytest.mark.parametrize("name", ["slanted", "table-moving"])
def test_beyond_search_range_share_counts_the_ground_truth(rendered, name):
    cap, folder = rendered[name]
    meta = json.loads((folder / contract.CAPTURE_JSON).read_text())
    ndisp = read_calib_txt(folder / contract.CALIB)["ndisp"]
    evaluated = np.concatenate([d[m == 255] for d, m in _gt_frames(folder, meta)])
    beyond = np.count_nonzero((evaluated < 0) | (evaluated > ndisp - 1))
    record = meta["beyond_search_range"]
    assert record["share"] == pytest.approx(beyond / evaluated.size, abs=1e-12)
    assert record["max_disparity"] == pytest.approx(float(evaluated.max()))
    assert record["ndisp"] == ndisp and record["min_disp"] == 0
    if name == "slanted":  # the side wall's near end is at d = 17.9 px, beyond d = 15
        assert 0.01 < record["share"] < 0.2 and check_search_range(cap).notice()
    else:
        assert record["share"] == 0 and check_search_range(cap).notice() is None


@pytest.mark.parametrize("name", ["slanted", "table-moving"])
def test_gt_points_coloured_by_the_left_image(rendered, name):
    import trimesh

    cap, folder = rendered[name]
    cloud = trimesh.load(folder / contract.GT_POINTS)
    depth = read_pfm(folder / contract.DEPTH_LEFT)
    ys, xs = np.nonzero(np.isfinite(depth))
    assert len(cloud.vertices) == len(ys)
    # each point projects back to its pixel, whose im0.png grey is its colour
    uv = cap.rig.left.K @ cloud.vertices.T
    np.testing.assert_allclose(uv[0] / uv[2], xs, atol=1e-3)
    np.testing.assert_allclose(uv[1] / uv[2], ys, atol=1e-3)
    np.testing.assert_allclose(cloud.vertices[:, 2], depth[ys, xs], rtol=1e-6)
    grey = read_png(folder / contract.LEFT_IMAGE)[ys, xs]
    np.testing.assert_array_equal(cloud.colors[:, :3], np.repeat(grey[:, None], 3, axis=1))
    assert len(np.unique(grey)) > 10  # the pattern shows in the colours


def test_render_command_prints_the_search_range_notice(tmp_path, capsys):
    from experiments.cli import main

    base = ["render", "slanted", "--pattern", "snb", "--scale", "0.25", "--spp", "1", "--quiet"]
    assert main([*base, "--baseline", "0.15", "--out", str(tmp_path / "near")]) == 0
    notes = [line for line in capsys.readouterr().err.splitlines() if line.startswith("note:")]
    meta = json.loads((tmp_path / "near" / contract.CAPTURE_JSON).read_text())
    share = meta["beyond_search_range"]["share"]
    assert notes == [f"note: {100 * share:.1f} % of the evaluated pixels have GT disparity > 15 px "
                     "(max 17.9), beyond the search range ndisp = 16; they count as errors. "
                     "Match with --max-disp 19 or move the scene back"]
    assert main([*base, "--out", str(tmp_path / "far")]) == 0  # 0.10 m: all within d <= 15
    assert "note:" not in capsys.readouterr().err


# ------------------------------------------------------ the folder as one unit, its file list

def _siblings(folder: Path) -> list[str]:
    """The temporary siblings (.NAME.tmp... / .NAME.old...) of ``folder``."""
    return sorted(p.name for p in folder.parent.iterdir() if p.name.startswith(f".{folder.name}."))


def test_capture_json_lists_every_file_with_size_and_sha256(tmp_path):
    out = write_dataset(synthetic_capture(3, dynamic=True), tmp_path / "ds")
    listed = json.loads((out / contract.CAPTURE_JSON).read_text())["files"]
    on_disk = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert sorted(listed) == [n for n in on_disk if n != contract.CAPTURE_JSON]
    assert contract.dataset_files(out) == on_disk
    for name, record in listed.items():
        data = (out / name).read_bytes()
        assert record == {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    assert contract.verify_dataset(out, checksums=True)["files"] == listed
    assert _siblings(out) == []


def test_rewrite_replaces_the_folder_whole_and_keeps_other_files(tmp_path):
    out = write_dataset(synthetic_capture(4, dynamic=True, seed=1), tmp_path / "ds")
    (out / "notes.txt").write_text("mine")
    write_dataset(synthetic_capture(2, seed=2), out)
    assert sorted(p.name for p in (out / contract.LEFT_FRAMES).iterdir()) == ["0000.png",
                                                                           "0001.png"]
    assert not (out / contract.DISP_LEFT_FRAMES).exists()  # static now: no per-frame GT
    assert (out / "notes.txt").read_text() == "mine"
    assert load_dataset(out, checksums=True).n_frames == 2
    assert _siblings(out) == []


def test_writer_refuses_folders_it_would_clobber(tmp_path, monkeypatch):
    cap = synthetic_capture(1)
    other = tmp_path / "stuff"
    other.mkdir()
    (other / "thesis.tex").write_text("x")
    with pytest.raises(ValueError, match=r"stuff: holds 1 other entry \(thesis.tex\) and no "
                                         "dataset.*pass a new or empty folder"):
        write_dataset(cap, other)
    assert [p.name for p in other.iterdir()] == ["thesis.tex"]
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="exists and is not a folder"):
        write_dataset(cap, tmp_path / "file")
    ds = write_dataset(cap, tmp_path / "ds")
    monkeypatch.chdir(ds)
    with pytest.raises(ValueError, match="is the current folder"):
        write_dataset(cap, ".")
    (tmp_path / "empty").mkdir()
    assert load_dataset(write_dataset(cap, tmp_path / "empty")).n_frames == 1


def test_a_failed_write_leaves_the_old_dataset_and_no_sibling(tmp_path, monkeypatch):
    out = write_dataset(synthetic_capture(2, seed=1), tmp_path / "ds")
    before = contract.file_list(out)
    calls = []

    def disk_full(path, image):
        calls.append(path)
        if len(calls) > 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return write_png(path, image)

    monkeypatch.setattr(contract.writer, "write_png", disk_full)
    with pytest.raises(OSError, match="No space left"):
        write_dataset(synthetic_capture(3, seed=2), out)
    assert contract.file_list(out) == before and _siblings(out) == []
    with pytest.raises(OSError, match="No space left"):
        write_dataset(synthetic_capture(3, seed=2), tmp_path / "new")
    assert not (tmp_path / "new").exists() and _siblings(tmp_path / "new") == []


def test_ctrl_c_between_the_renames_puts_the_old_folder_back(tmp_path, monkeypatch):
    out = write_dataset(synthetic_capture(2, seed=1), tmp_path / "ds")
    (out / "notes.txt").write_text("mine")
    before = contract.file_list(out)
    rename = os.rename

    def interrupted(src, dst):
        if ".tmp." in Path(src).name and Path(dst) == out and not out.exists():
            raise KeyboardInterrupt  # after the old folder went aside, before the new one in
        return rename(src, dst)

    monkeypatch.setattr(contract.writer.os, "rename", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_dataset(synthetic_capture(3, seed=2), out)
    monkeypatch.setattr(contract.writer.os, "rename", rename)
    assert contract.file_list(out) == before and (out / "notes.txt").read_text() == "mine"
    assert _siblings(out) == []


_WRITER = """
import sys, time
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from test_dataset import synthetic_capture
from sim.dataset import write_dataset
out, seed, rounds, go = Path(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), Path(sys.argv[5])
cap = synthetic_capture(3, dynamic=True, seed=seed)
while not go.exists():
    time.sleep(0.001)
for _ in range(rounds):
    write_dataset(cap, out)
print("done", flush=True)
"""


def _writer(out: Path, seed: int, rounds: int, go: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", _WRITER, str(REPO / "tests"), str(out),
                             str(seed), str(rounds), str(go)], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_two_writers_at_once_leave_one_whole_dataset(tmp_path):
    expected = {seed: contract.file_list(write_dataset(synthetic_capture(3, dynamic=True,
                                                                        seed=seed),
                                                      tmp_path / f"ref{seed}"))
                for seed in (1, 2)}
    assert expected[1] != expected[2]
    out, go = tmp_path / "ds", tmp_path / "go"
    writers = [_writer(out, seed, 8, go) for seed in (1, 2)]
    time.sleep(0.5)  # both started and waiting
    go.touch()
    reads = 0
    while any(w.poll() is None for w in writers):
        try:
            ds = load_dataset(out, checksums=True)
        except FileNotFoundError:  # between the two renames of a swap, or not yet written
            continue
        except ValueError as exc:  # rewritten under the reader again and again: refused, fine
            assert "was replaced again and again while it was read" in str(exc), exc
            continue
        assert ds.meta["files"] in expected.values()
        reads += 1
    for w in writers:
        stdout, stderr = w.communicate()
        assert w.returncode == 0 and stdout == "done\n", stderr
    assert contract.verify_dataset(out, checksums=True)["files"] in expected.values()
    assert contract.file_list(out) in expected.values()
    assert _siblings(out) == [] and reads > 0


def test_kill_9_while_writing_leaves_a_whole_dataset_and_stale_siblings_are_removed(tmp_path):
    out, go = tmp_path / "ds", tmp_path / "go"
    go.touch()
    expected = contract.file_list(write_dataset(synthetic_capture(3, dynamic=True, seed=1),
                                                tmp_path / "ref"))
    first = contract.file_list(write_dataset(synthetic_capture(3, dynamic=True, seed=2), out))
    rng = np.random.default_rng(0)
    for _ in range(4):
        writer = _writer(out, 1, 1000, go)
        time.sleep(0.6 + 0.3 * rng.random())  # start-up, then some rewrites
        writer.send_signal(signal.SIGKILL)
        writer.communicate()
        if out.exists():  # absent only if killed between the two renames of a swap
            meta = contract.verify_dataset(out, checksums=True)
            assert meta["files"] in (expected, first)
    write_dataset(synthetic_capture(3, dynamic=True, seed=1), out)
    assert _siblings(out) == [] and contract.file_list(out) == expected


def test_reader_refuses_a_folder_that_is_not_whole(tmp_path):
    def fresh(name):
        root = tmp_path / name
        write_dataset(synthetic_capture(3, dynamic=True), root)
        return root

    root = fresh("no-capture")
    (root / contract.CAPTURE_JSON).unlink()
    with pytest.raises(ValueError, match=r"no-capture: has rig.yaml, depth0GT.pfm, "
                                         r"gt_points.ply, disp1GT, depth0GT, "
                                         r"projcol0GT.pfm, .* of an activestereo "
                                         r"dataset but no capture.json, so it was not written "
                                         r"completely .*render it again"):
        load_dataset(root)
    root = fresh("unlisted")
    write_png(root / frame_file(contract.LEFT_IMAGE, 7), np.zeros((120, 160), np.uint8))
    with pytest.raises(ValueError, match=r"unlisted: im0/0007.png is not in capture.json's file "
                                         "list"):
        load_dataset(root)
    root = fresh("missing")
    (root / frame_file(contract.DISP_RIGHT, 1)).unlink()
    with pytest.raises(ValueError, match=r"missing: disp1GT/0001.pfm, listed in capture.json, "
                                         "is missing"):
        load_dataset(root)
    root = fresh("short")
    data = (root / contract.DISP_LEFT).read_bytes()
    (root / contract.DISP_LEFT).write_bytes(data[:-7])
    with pytest.raises(ValueError, match=rf"short: disp0GT.pfm has {len(data) - 7} bytes but "
                                         rf"capture.json lists {len(data)}"):
        load_dataset(root)
    root = fresh("flipped")
    data = bytearray((root / contract.DISP_LEFT).read_bytes())
    data[-20] ^= 0x10  # a GT disparity changes; a PFM has no checksum of its own
    (root / contract.DISP_LEFT).write_bytes(bytes(data))
    load_dataset(root, checksums=False)  # same size: only the checksums see it
    with pytest.raises(ValueError, match=r"flipped: disp0GT.pfm differs from the file "
                                         r"capture.json lists \(sha256\)"):
        load_dataset(root)
    root = fresh("legacy")
    meta = json.loads((root / contract.CAPTURE_JSON).read_text())
    del meta["files"]
    (root / contract.CAPTURE_JSON).write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="capture.json: lists no files"):
        load_dataset(root)
    root = fresh("edited")
    meta = json.loads((root / contract.CAPTURE_JSON).read_text())
    meta["seed"] = 7
    (root / contract.CAPTURE_JSON).write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"edited/capture.json: changed after it was written "
                                         r"\(its record_sha256 does not match\)"):
        load_dataset(root)
    for err in ("unlisted", "missing", "short", "flipped", "legacy", "edited"):
        with pytest.raises(ValueError) as exc:
            load_dataset(tmp_path / err, checksums=True)
        assert len(str(exc.value).splitlines()) == 1


def test_plain_middlebury_folders_need_no_capture_json(tmp_path):
    root = tmp_path / "mb"
    root.mkdir()
    write_calib_txt(root / "calib.txt", calib())
    for name in ("im0.png", "im1.png", "mask0nocc.png", "mask1nocc.png", "im1E.png"):
        write_png(root / name, np.full((H, W), 200, np.uint8))
    for name in ("disp0GT.pfm", "disp1GT.pfm", "disp0.pfm"):
        write_pfm(root / name, np.full((H, W), 2.0, np.float32))
    ds = load_dataset(root, checksums=True)
    assert ds.meta == {} and ds.gt_disparity is not None
    # our frame folders alone (a hand-made sequence) load too
    for i in range(2):
        write_png(root / "im0" / f"{i:04d}.png", np.zeros((H, W), np.uint8))
        write_png(root / "im1" / f"{i:04d}.png", np.zeros((H, W), np.uint8))
    assert load_dataset(root).n_frames == 2


_EMPTY_SCENES = {
    "box-far": "objects:\n  - name: box\n    box: {size: [0.3, 0.3, 0.3]}\n"
               "    pose: {translation: [50.0, 0.0, 2.0]}\n",
    "wall-behind": "objects:\n  - name: wall\n    plane: {size: [4.0, 3.0]}\n"
                   "    pose: {translation: [0.0, 0.0, -2.0]}\n",
}


@pytest.mark.parametrize("name", sorted(_EMPTY_SCENES))
def test_a_scene_with_nothing_in_view_renders_an_empty_dataset_with_a_warning(tmp_path, capsys,
                                                                               name):
    from experiments.cli import main

    scene = tmp_path / f"{name}.yaml"
    scene.write_text(f"name: {name}\n" + _EMPTY_SCENES[name])
    out = tmp_path / "ds"
    capsys.readouterr()
    assert main(["render", str(scene), "--pattern", "snb", "--scale", "0.25", "--spp", "1",
                 "--quiet", "--out", str(out)]) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert warnings == ["warning: no pixel of the left camera sees a surface in any frame, so "
                        "the dataset is empty (GT all INF, mask all 0, no GT points); move the "
                        "objects in front of the cameras, z = 1 to 3 m"]
    ds = load_dataset(out, checksums=True)
    assert np.isnan(ds.gt_disparity).all() and np.isnan(ds.depth).all()
    assert not ds.mask.any() and np.isinf(read_pfm(out / contract.DISP_LEFT)).all()
    ply = (out / contract.GT_POINTS).read_bytes()  # a header with no vertices after it
    assert b"\nelement vertex 0\n" in ply and ply.endswith(b"end_header\n")


def test_eval_of_an_empty_dataset_warns_that_its_scores_are_undefined(tmp_path, capsys):
    from experiments.cli import main

    scene = tmp_path / "far.yaml"
    scene.write_text("name: far\n" + _EMPTY_SCENES["box-far"])
    out = tmp_path / "ds"
    assert main(["render", str(scene), "--pattern", "snb", "--scale", "0.25", "--spp", "1",
                 "--quiet", "--out", str(out)]) == 0
    estimate = tmp_path / "est.pfm"
    write_pfm(estimate, np.full((120, 160), 3.0, np.float32))
    capsys.readouterr()
    assert main(["eval", str(out), str(estimate)]) == 0
    err = capsys.readouterr().err
    assert "no pixel of the nonocc / all mask has ground truth" in err
