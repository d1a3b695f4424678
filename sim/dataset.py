"""The dataset folder contract: its file names, the writer and the reader (``docs/dataset.md``).

A dataset folder is Middlebury 2014-style; every name below is spelled here and nowhere else:

    calib.txt          Middlebury calibration; vmin/vmax = GT disparity bounds, ndisp = search
    rig.yaml           OpenCV FileStorage: K1 D1 K2 D2 R T R1 R2 P1 P2 Q and the projector
    im0.png, im1.png   frame 0 of the left / right camera (uint8, or uint16 above 8 bits)
    im0/, im1/         every frame as NNNN.png
    disp0GT.pfm        left GT disparity of frame 0, px, INF where no surface (disp1GT: right)
    depth0GT.pfm       left GT camera-z depth of frame 0, metres, INF where no surface
    mask0nocc.png      255 evaluated (non-occluded and lit), 128 occluded or unlit, 0 no surface
    disp0GT/, disp1GT/, depth0GT/, mask0nocc/   dynamic scenes: one NNNN file per frame
    gt_points.ply      GT points of frame 0, left camera frame, metres, coloured by im0.png
    capture.json       everything that made the capture

Formats (PFM, PNG, calib.txt, PLY, JSON) are in :mod:`sim.formats`. :func:`load_dataset` also
reads plain Middlebury 2014 folders (``im0.png``, ``im1.png``, ``calib.txt``, ...).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING

import numpy as np

from sim.formats import (
    read_calib_txt,
    read_pfm,
    read_png,
    write_json,
    write_pfm,
    write_ply_points,
    write_png,
)

if TYPE_CHECKING:
    from sim.capture import Capture

__all__ = [
    "CALIB", "RIG_YAML", "LEFT_IMAGE", "RIGHT_IMAGE", "LEFT_FRAMES", "RIGHT_FRAMES",
    "DISP_LEFT", "DISP_RIGHT", "DEPTH_LEFT", "MASK_LEFT", "MASK_RIGHT", "DISP_LEFT_FRAMES",
    "DISP_RIGHT_FRAMES", "DEPTH_LEFT_FRAMES", "MASK_LEFT_FRAMES", "GT_POINTS", "CAPTURE_JSON",
    "FRAME_DIGITS", "frame_file", "SearchRangeCheck", "check_search_range",
    "gt_disparity_bounds", "write_dataset", "Dataset", "load_dataset", "to_grey_float",
]

# ------------------------------------------------------------------------------ file names

CALIB = "calib.txt"
RIG_YAML = "rig.yaml"
LEFT_IMAGE = "im0.png"
RIGHT_IMAGE = "im1.png"
LEFT_FRAMES = "im0"
RIGHT_FRAMES = "im1"
DISP_LEFT = "disp0GT.pfm"
DISP_RIGHT = "disp1GT.pfm"
DEPTH_LEFT = "depth0GT.pfm"
MASK_LEFT = "mask0nocc.png"
MASK_RIGHT = "mask1nocc.png"
DISP_LEFT_FRAMES = "disp0GT"
DISP_RIGHT_FRAMES = "disp1GT"
DEPTH_LEFT_FRAMES = "depth0GT"
MASK_LEFT_FRAMES = "mask0nocc"
GT_POINTS = "gt_points.ply"
CAPTURE_JSON = "capture.json"

FRAME_DIGITS = 4  # per-frame files are NNNN.png / NNNN.pfm

_FRAME_DIRS = (LEFT_FRAMES, RIGHT_FRAMES, DISP_LEFT_FRAMES, DISP_RIGHT_FRAMES,
               DEPTH_LEFT_FRAMES, MASK_LEFT_FRAMES)


def frame_file(name: str, frame: int | None = None) -> str:
    """Relative path of frame ``frame`` of the file ``name``, as a '/'-separated string.

    ``frame_file(DISP_LEFT, 3) == "disp0GT/0003.pfm"``; ``frame=None`` gives ``name`` itself
    (the frame-0 or static file).
    """
    if frame is None:
        return name
    if isinstance(frame, bool) or int(frame) != frame or frame < 0:
        raise ValueError(f"frame must be an integer >= 0 or None, got {frame!r}")
    p = PurePosixPath(name)
    return str(p.with_suffix("") / f"{int(frame):0{FRAME_DIGITS}d}{p.suffix}")


# ------------------------------------------------------------------------------ GT summary

def _distinct(views) -> list:
    """The distinct objects of ``views`` in order (static captures repeat one GT)."""
    seen, out = set(), []
    for v in views:
        if id(v) not in seen:
            seen.add(id(v))
            out.append(v)
    return out


def gt_disparity_bounds(capture: Capture) -> tuple[float, float] | None:
    """(min, max) left GT disparity in px over the pixels with a surface, all frames; None
    when no pixel of any frame sees a surface."""
    lo, hi = math.inf, -math.inf
    for gt in _distinct(capture.gt_left):
        d = gt.disparity[gt.valid]
        if d.size:
            lo, hi = min(lo, float(d.min())), max(hi, float(d.max()))
    return None if lo > hi else (lo, hi)


@dataclass(frozen=True)
class SearchRangeCheck:
    """How much of the evaluated GT the rig's search range d = min_disp .. ndisp - 1 misses.

    share: evaluated pixels (mask 255, all frames pooled) whose GT disparity is outside
        [min_disp, ndisp - 1], over all evaluated pixels; 0 when nothing is evaluated.
    min_disparity, max_disparity: GT disparity bounds over the evaluated pixels, px (None when
        nothing is evaluated). ndisp, min_disp: the search range of ``calib.txt``.
    """

    share: float
    min_disparity: float | None
    max_disparity: float | None
    ndisp: int
    min_disp: int = 0

    def to_dict(self) -> dict:
        """JSON-able record (``capture.json``'s ``beyond_search_range``)."""
        return {"share": self.share, "min_disparity": self.min_disparity,
                "max_disparity": self.max_disparity, "ndisp": self.ndisp,
                "min_disp": self.min_disp}

    def notice(self) -> str | None:
        """One line telling that part of the scene is beyond the search range, or None."""
        if self.share <= 0:
            return None
        top = self.ndisp - 1
        if self.max_disparity is not None and self.max_disparity > top:
            where = f"> {top} px (max {self.max_disparity:.1f})"
            fix = (f"Match with --max-disp {math.ceil(self.max_disparity) + 1} or move the "
                   "scene back")
        else:
            where = f"< {self.min_disp} px (min {self.min_disparity:.1f})"
            fix = "Move the scene further away"
        return (f"note: {100 * self.share:.1f} % of the evaluated pixels have GT disparity "
                f"{where}, beyond the search range ndisp = {self.ndisp}; they count as errors. "
                f"{fix}")


def check_search_range(capture: Capture) -> SearchRangeCheck:
    """The share of evaluated pixels whose left GT disparity the rig's search range
    (d = 0 .. ``rig.ndisp`` - 1) cannot reach, pooled over the frames."""
    ndisp, min_disp = int(capture.rig.ndisp), 0
    outside = evaluated = 0
    lo, hi = math.inf, -math.inf
    for gt in _distinct(capture.gt_left):
        d = gt.disparity[gt.evaluated]
        if d.size:
            evaluated += d.size
            outside += int(np.count_nonzero((d < min_disp) | (d > ndisp - 1)))
            lo, hi = min(lo, float(d.min())), max(hi, float(d.max()))
    if evaluated == 0:
        return SearchRangeCheck(0.0, None, None, ndisp, min_disp)
    return SearchRangeCheck(outside / evaluated, lo, hi, ndisp, min_disp)


# ---------------------------------------------------------------------------------- writer

def _grey8(img: np.ndarray) -> np.ndarray:
    return img if img.dtype in (np.uint8, np.uint16) else np.clip(img, 0, 255).astype(np.uint8)


def _point_colours(image: np.ndarray, valid: np.ndarray, max_dn: int) -> np.ndarray:
    """uint8 (N, 3) grey RGB of the ``valid`` pixels (row-major) of a sensor image; uint16
    images are scaled from 0 .. ``max_dn`` to 0 .. 255."""
    grey = _grey8(image)[valid]
    if grey.dtype != np.uint8:
        grey = np.clip(np.rint(grey * (255.0 / max_dn)), 0, 255).astype(np.uint8)
    return np.repeat(grey[:, None], 3, axis=1)


def _remove_stale_frames(out: Path, n_images: int, n_gt: int) -> None:
    """Delete NNNN.png/.pfm files a previous, longer (or dynamic) capture left behind."""
    for name in _FRAME_DIRS:
        keep = n_images if name in (LEFT_FRAMES, RIGHT_FRAMES) else n_gt
        folder = out / name
        if not folder.is_dir():
            continue
        for f in folder.iterdir():
            if f.suffix in (".png", ".pfm") and f.stem.isdigit() and int(f.stem) >= keep:
                f.unlink()
        if not any(folder.iterdir()):
            folder.rmdir()


def write_dataset(capture: Capture, out_dir: str | os.PathLike, *,
                  progress: bool = False) -> Path:
    """Write ``capture`` as a dataset folder (the files of this module's docstring).

    ``calib.txt``'s vmin/vmax are the left GT disparity range over all frames, rounded outward
    to integers (the rig's working range when no pixel has GT); ndisp is the rig's search
    range. ``capture.json`` holds ``capture.meta`` plus n_frames, pattern_index, dynamic,
    image_size and beyond_search_range (:func:`check_search_range`). Frame files a previous
    capture left in ``out_dir`` are removed. Returns the folder.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: exists and is not a folder; pass a folder for --out")
    out.mkdir(parents=True, exist_ok=True)
    n = capture.n_frames
    dynamic = len({id(g) for g in capture.gt_left}) > 1
    _remove_stale_frames(out, n, n if dynamic else 0)
    steps = 4 + n + (n if dynamic else 0)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc="write", unit="file", leave=False)

    def tick():
        if bar is not None:
            bar.update(1)

    bounds = gt_disparity_bounds(capture)
    vmin, vmax = (None, None) if bounds is None else (math.floor(bounds[0]),
                                                      math.ceil(bounds[1]))
    capture.rig.write_calib_txt(out / CALIB, vmin=vmin, vmax=vmax)
    capture.rig.write_opencv_yaml(out / RIG_YAML)
    tick()
    write_png(out / LEFT_IMAGE, _grey8(capture.left[0]))
    write_png(out / RIGHT_IMAGE, _grey8(capture.right[0]))
    for f in range(n):
        write_png(out / frame_file(LEFT_IMAGE, f), _grey8(capture.left[f]))
        write_png(out / frame_file(RIGHT_IMAGE, f), _grey8(capture.right[f]))
        tick()
    gl, gr = capture.gt_left[0], capture.gt_right[0]
    write_pfm(out / DISP_LEFT, gl.disparity)
    write_pfm(out / DISP_RIGHT, gr.disparity)
    write_pfm(out / DEPTH_LEFT, gl.depth)
    write_png(out / MASK_LEFT, gl.mask())
    write_png(out / MASK_RIGHT, gr.mask())
    tick()
    if dynamic:
        for f in range(n):
            gl_f, gr_f = capture.gt_left[f], capture.gt_right[f]
            write_pfm(out / frame_file(DISP_LEFT, f), gl_f.disparity)
            write_pfm(out / frame_file(DISP_RIGHT, f), gr_f.disparity)
            write_pfm(out / frame_file(DEPTH_LEFT, f), gl_f.depth)
            write_png(out / frame_file(MASK_LEFT, f), gl_f.mask())
            tick()
    colours = _point_colours(capture.left[0], gl.valid, capture.sensor.max_dn)
    write_ply_points(out / GT_POINTS, gl.points(capture.rig.left), colours,
                     comment=f"activestereo GT of frame 0, left camera frame, metres, "
                             f"coloured by {LEFT_IMAGE}")
    tick()
    meta = dict(capture.meta)
    meta.update(n_frames=n, pattern_index=[int(i) for i in capture.pattern_index],
                dynamic=dynamic, image_size=[capture.shape[1], capture.shape[0]],
                beyond_search_range=check_search_range(capture).to_dict())
    write_json(out / CAPTURE_JSON, meta)
    tick()
    if bar is not None:
        bar.close()
    return out


# ---------------------------------------------------------------------------------- reader

@dataclass(frozen=True)
class Dataset:
    """A loaded dataset; images and ground truth in the left camera's pixel grid.

    Attributes
    ----------
    path : the folder.
    left, right : float32 (F, H, W) grey images in [0, 1], frame order.
    gt_disparity : float32 (H, W) left GT disparity of frame 0 in px, NaN where unknown, or
        None if the folder has no ``disp0GT.pfm``.
    gt_disparity_right : float32 (H, W) right GT disparity (px, positive) or None.
    depth : float32 (H, W) left GT camera-z depth in metres (NaN where unknown) or None.
    mask : uint8 (H, W) 255 = evaluated, 128 = occluded/unlit, 0 = no GT; or None.
    gt_disparity_frames : float32 (F, H, W) per-frame left GT (dynamic scenes) or None.
    mask_frames : uint8 (F, H, W) per-frame masks or None.
    calib : Middlebury calib dict (``cam0``/``cam1`` 3x3, ``baseline`` mm, ``doffs`` px, ...).
    meta : ``capture.json`` contents, or {} if absent.
    """

    path: Path
    left: np.ndarray
    right: np.ndarray
    calib: dict
    gt_disparity: np.ndarray | None = None
    gt_disparity_right: np.ndarray | None = None
    depth: np.ndarray | None = None
    mask: np.ndarray | None = None
    gt_disparity_frames: np.ndarray | None = None
    mask_frames: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        """Number of frames F."""
        return int(self.left.shape[0])

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) in px."""
        return int(self.left.shape[1]), int(self.left.shape[2])

    @property
    def ndisp(self) -> int | None:
        """``ndisp`` from calib.txt (search d = 0..ndisp-1), or None."""
        v = self.calib.get("ndisp")
        return None if v is None else int(v)

    @property
    def focal_px(self) -> float:
        """Left camera focal length fx in px."""
        return float(np.asarray(self.calib["cam0"])[0, 0])

    @property
    def baseline_m(self) -> float:
        """Baseline in metres (calib.txt stores mm)."""
        return float(self.calib["baseline"]) / 1000.0

    def gt_for_frame(self, index: int) -> tuple[np.ndarray, np.ndarray | None]:
        """(gt disparity, mask) of frame ``index``: per-frame GT if present, else frame 0's."""
        if not 0 <= index < self.n_frames:
            raise ValueError(f"frame {index} out of range: the dataset has {self.n_frames} frames")
        if self.gt_disparity_frames is not None:
            mask = self.mask_frames[index] if self.mask_frames is not None else self.mask
            return self.gt_disparity_frames[index], mask
        if self.gt_disparity is None:
            raise FileNotFoundError(f"{self.path / DISP_LEFT}: no ground truth disparity")
        return self.gt_disparity, self.mask


def to_grey_float(image: np.ndarray) -> np.ndarray:
    """uint8/uint16 grey or RGB image -> float32 (H, W) grey in [0, 1] (Rec. 601 weights)."""
    a = np.asarray(image)
    if a.dtype == np.uint8:
        f = a.astype(np.float32) / 255.0
    elif a.dtype == np.uint16:
        f = a.astype(np.float32) / 65535.0
    else:
        raise ValueError(f"expected a uint8 or uint16 image, got {a.dtype}")
    if f.ndim == 3:
        if f.shape[2] == 4:
            f = f[:, :, :3]
        if f.shape[2] != 3:
            raise ValueError(f"expected a grey or RGB image, got shape {a.shape}")
        f = f @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
    elif f.ndim != 2:
        raise ValueError(f"expected a grey or RGB image, got shape {a.shape}")
    return np.ascontiguousarray(f, dtype=np.float32)


def _frame_files(folder: Path, suffix: str) -> list[Path]:
    files = [p for p in folder.iterdir() if p.suffix == suffix and p.stem.isdigit()]
    return sorted(files, key=lambda p: int(p.stem))


def _load_images(root: Path, frames_dir: str, image: str, frames: int | None) -> np.ndarray:
    folder = root / frames_dir
    if folder.is_dir():
        files = _frame_files(folder, ".png")
        if not files:
            raise FileNotFoundError(f"{folder}: no NNNN.png frames")
    elif (root / image).is_file():
        files = [root / image]
    else:
        raise FileNotFoundError(f"{root}: no {image} or {frames_dir}/NNNN.png images")
    if frames is not None:
        files = files[:frames]
    imgs = [to_grey_float(read_png(p)) for p in files]
    shapes = {im.shape for im in imgs}
    if len(shapes) != 1:
        raise ValueError(f"{folder}: frames differ in size: {sorted(shapes)}")
    return np.stack(imgs)


def _read_disp(path: Path) -> np.ndarray:
    d = read_pfm(path)
    if d.ndim != 2:
        raise ValueError(f"{path}: expected a 1-channel (Pf) PFM, got shape {d.shape}")
    return np.where(np.isfinite(d), d, np.nan).astype(np.float32)


def _read_mask(path: Path) -> np.ndarray:
    m = read_png(path)
    if m.ndim == 3:
        m = m[:, :, 0]
    if m.dtype != np.uint8:
        raise ValueError(f"{path}: mask must be an 8-bit PNG (255/128/0), got {m.dtype}")
    return m


def _check_shape(path: Path, arr: np.ndarray, shape: tuple[int, int]) -> None:
    if arr.shape[-2:] != shape:
        raise ValueError(f"{path}: shape {arr.shape[-2:]} differs from the images' {shape}")


def load_dataset(path: str | os.PathLike, *, frames: int | None = None,
                 require_gt: bool = False) -> Dataset:
    """Load a dataset folder.

    Parameters
    ----------
    path : folder with at least ``calib.txt`` and ``im0``/``im1`` images.
    frames : load only the first ``frames`` frames (None = all).
    require_gt : raise FileNotFoundError if ``disp0GT.pfm`` is missing.

    Returns
    -------
    Dataset. Missing required files raise FileNotFoundError naming the file; images,
    ground truth or masks of different sizes raise ValueError.
    """
    root = Path(path)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such dataset folder")
    if frames is not None and frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    calib = read_calib_txt(root / CALIB)
    left = _load_images(root, LEFT_FRAMES, LEFT_IMAGE, frames)
    right = _load_images(root, RIGHT_FRAMES, RIGHT_IMAGE, frames)
    if left.shape[1:] != right.shape[1:]:
        raise ValueError(f"{root}: left images are {left.shape[1:]} but right images are "
                         f"{right.shape[1:]} (H, W)")
    if left.shape[0] != right.shape[0]:
        raise ValueError(f"{root}: {left.shape[0]} left frames but {right.shape[0]} right frames")
    shape = left.shape[1:]
    cw, ch = calib.get("width"), calib.get("height")
    if cw is not None and ch is not None and (int(ch), int(cw)) != shape:
        raise ValueError(f"{root / CALIB}: width={cw} height={ch} but the images are "
                         f"{shape[1]}x{shape[0]}")

    def optional(name, reader):
        p = root / name
        if not p.is_file():
            return None
        arr = reader(p)
        _check_shape(p, arr, shape)
        return arr

    gt = optional(DISP_LEFT, _read_disp)
    if gt is None and require_gt:
        raise FileNotFoundError(f"{root / DISP_LEFT}: no ground truth disparity")
    gt_right = optional(DISP_RIGHT, _read_disp)
    depth = optional(DEPTH_LEFT, _read_disp)
    mask = optional(MASK_LEFT, _read_mask)

    n = left.shape[0]

    def per_frame(name, suffix, reader):
        folder = root / name
        if not folder.is_dir():
            return None
        files = _frame_files(folder, suffix)[:n]
        if len(files) < n:
            raise ValueError(f"{folder}: {len(files)} files but {n} image frames were loaded")
        arrs = [reader(p) for p in files]
        for p, a in zip(files, arrs, strict=True):
            _check_shape(p, a, shape)
        return np.stack(arrs)

    gt_frames = per_frame(DISP_LEFT_FRAMES, ".pfm", _read_disp)
    mask_frames = per_frame(MASK_LEFT_FRAMES, ".png", _read_mask)
    meta = {}
    cap = root / CAPTURE_JSON
    if cap.is_file():
        try:
            meta = json.loads(cap.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{cap}: not valid JSON: {exc}") from None
    return Dataset(path=root, left=left, right=right, calib=calib, gt_disparity=gt,
                   gt_disparity_right=gt_right, depth=depth, mask=mask,
                   gt_disparity_frames=gt_frames, mask_frames=mask_frames, meta=meta)
