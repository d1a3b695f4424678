"""Ground truth for scoring, from every layout ``activestereo eval`` reads, and KITTI's 16-bit
disparity PNGs (``docs/evaluation.md``, "What eval reads").

Layouts, told apart by the files there (the first that matches):

=================  ===============================================================================
``activestereo``   a folder with ``capture.json``: read with :func:`~sim.dataset.load_dataset`
                   (checked against its file list; per-frame GT of dynamic scenes)
``middeval3``      a folder with ``disp0GT.pfm`` or ``disp0GT/NNNN.pfm``: MiddEval3 training,
                   ETH3D, hand-made folders; optional ``mask0nocc.png`` (``mask0nocc/NNNN.png``)
                   and ``calib.txt``; no images needed
``middlebury2014`` a folder with ``disp0.pfm`` (Middlebury 2014 full datasets); optional
                   ``mask0nocc.png``, ``disp1.pfm`` (right view, read only with ``right=True``)
                   and ``calib.txt``
``kitti``          a 16-bit PNG file (KITTI 2012 / 2015 ``disp_occ_0/000000_10.png``): value / 256
                   px, 0 = no GT; its ``disp_noc*`` sibling of the same name, when there, gives
                   the ``nonocc`` mask
=================  ===============================================================================

Without ``calib.txt`` (KITTI always) there is no calibration: disparity metrics only.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim import io as sim_io
from sim.dataset.names import (
    CALIB,
    CAPTURE_JSON,
    DISP_LEFT,
    DISP_LEFT_FRAMES,
    DISP_RIGHT,
    LEFT_FRAMES,
    MASK_LEFT,
    MASK_LEFT_FRAMES,
    MIDDLEBURY_DISP_LEFT,
    MIDDLEBURY_DISP_RIGHT,
)
from sim.dataset.reader import _frame_files, _read_disp, _read_mask, load_dataset, verify_dataset

LAYOUT_OURS = "activestereo"
LAYOUT_MIDDEVAL3 = "middeval3"
LAYOUT_MIDDLEBURY2014 = "middlebury2014"
LAYOUT_KITTI = "kitti"
LAYOUTS = (LAYOUT_OURS, LAYOUT_MIDDEVAL3, LAYOUT_MIDDLEBURY2014, LAYOUT_KITTI)


#: KITTI disparity PNGs: uint16 = round(d * 256), 0 = no value (the devkits' disp_read/write)
KITTI_SCALE = 256.0
KITTI_MAX_VALUE = 65535
#: KITTI's GT folder with occluded pixels -> its sibling holding the non-occluded ones only
#: (2012: disp_occ, disp_refl_occ; 2015: disp_occ_0, disp_occ_1)
KITTI_NOC_FOLDERS = {"disp_occ": "disp_noc", "disp_refl_occ": "disp_refl_noc",
                     "disp_occ_0": "disp_noc_0", "disp_occ_1": "disp_noc_1"}

NO_GROUND_TRUTH = (f"an activestereo dataset has {CAPTURE_JSON}, a MiddEval3 folder {DISP_LEFT}, "
                   f"a Middlebury 2014 folder {MIDDLEBURY_DISP_LEFT}; pass a folder with one of "
                   "them, or a KITTI disparity PNG file")


# ---------------------------------------------------------------------------------------------
# KITTI 16-bit disparity PNGs
# ---------------------------------------------------------------------------------------------

def kitti_png_values(disparity: np.ndarray) -> np.ndarray:
    """uint16 KITTI encoding of a disparity map in px: ``round(d * 256)`` (halves away from
    zero, as the MATLAB devkit's ``uint16``), 0 where d is NaN, inf or negative (no value), and
    at least 1 for a finite d >= 0 (0 is reserved for "no value": d = 0 is stored as 1, as both
    devkits do). ValueError if a disparity is beyond 65535 / 256 = 255.996 px."""
    d = np.asarray(disparity, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(d) & (d >= 0)
    scaled = np.floor(np.where(valid, d, 0.0) * KITTI_SCALE + 0.5)
    too_big = valid & (scaled > KITTI_MAX_VALUE)
    if too_big.any():
        raise ValueError(f"{int(too_big.sum())} pixel(s) have a disparity above "
                         f"{KITTI_MAX_VALUE / KITTI_SCALE:.3f} px (largest "
                         f"{float(d[too_big].max()):g} px), which a KITTI PNG cannot store; "
                         "write a PFM instead")
    return np.where(valid, np.maximum(scaled, 1.0), 0.0).astype(np.uint16)


def write_kitti_disparity(path: str | os.PathLike, disparity: np.ndarray) -> Path:
    """Write an (H, W) disparity map in px as a KITTI 16-bit PNG (:func:`kitti_png_values`),
    atomically; returns the path."""
    d = np.asarray(disparity)
    if d.ndim != 2:
        raise ValueError(f"a KITTI disparity PNG holds an (H, W) map, got shape {d.shape}")
    return sim_io.write_png(path, kitti_png_values(d))


def read_kitti_disparity(path: str | os.PathLike) -> np.ndarray:
    """A KITTI 16-bit disparity PNG as float32 (H, W) px, ``value / 256``, NaN where the value
    is 0 (no disparity). ValueError for a PNG that is not 16-bit grey."""
    import cv2

    path = Path(path)
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        with open(path, "rb") as fh:  # an OSError (missing, permissions, I/O) says why
            fh.read(1)
        raise ValueError(f"{path}: not a readable PNG image; pass a KITTI 16-bit disparity PNG "
                         "or a PFM")
    if raw.dtype != np.uint16 or raw.ndim != 2:
        kind = f"{raw.dtype} with {1 if raw.ndim == 2 else raw.shape[2]} channel(s)"
        raise ValueError(f"{path}: a KITTI disparity PNG is 16-bit grey (value / 256 px, 0 = no "
                         f"disparity), this one is {kind}; pass a KITTI disparity PNG or a PFM")
    d = raw.astype(np.float32) / np.float32(KITTI_SCALE)  # exact: 16-bit / 256 fits float32
    d[raw == 0] = np.nan
    return d


def read_estimate(path: str | os.PathLike) -> np.ndarray:
    """A disparity estimate of the left view as float32 (H, W) px: a ``.png`` as a KITTI 16-bit
    PNG (NaN = no estimate), any other file as a 1-channel PFM (INF / NaN = no estimate)."""
    path = Path(path)
    if path.suffix.lower() == ".png":
        return read_kitti_disparity(path)
    d = sim_io.read_pfm(path)
    if d.ndim != 2:
        raise ValueError(f"{path}: expected a 1-channel (Pf) disparity PFM, got shape {d.shape}")
    return d


# ---------------------------------------------------------------------------------------------
# Ground truth
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class GroundTruth:
    """Left-view ground truth for scoring, in the left camera's pixel grid.

    Attributes
    ----------
    path : the folder (or the KITTI PNG file) it was read from.
    layout : one of :data:`LAYOUTS`.
    disparity : float32 (H, W) GT disparity of frame 0 in px, NaN where unknown.
    mask : uint8 (H, W) 255 = ``nonocc`` pixel, 128 = occluded (or unlit), 0 = no GT; or None.
    calib : Middlebury calib dict (``cam0`` 3x3, ``baseline`` mm, ``doffs`` px) or None.
    n_frames : frames a map may be scored against (0 .. n_frames - 1).
    disparity_frames, mask_frames : float32 / uint8 (F, H, W) per-frame GT and masks of a
        dynamic scene, or None (every frame then has frame 0's).
    disparity_right : float32 (H, W) right-view GT in px, only when read with ``right=True``.
    mask_source : the file the mask came from, relative to ``path`` (or its folder), or None.
    """

    path: Path
    layout: str
    disparity: np.ndarray
    mask: np.ndarray | None = None
    calib: dict | None = None
    n_frames: int = 1
    disparity_frames: np.ndarray | None = None
    mask_frames: np.ndarray | None = None
    disparity_right: np.ndarray | None = None
    mask_source: str | None = None

    @property
    def dynamic(self) -> bool:
        """Whether the GT differs per frame (per-frame files)."""
        return self.disparity_frames is not None

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) in px."""
        return int(self.disparity.shape[0]), int(self.disparity.shape[1])

    def for_frame(self, index: int) -> tuple[np.ndarray, np.ndarray | None]:
        """(GT disparity px, mask or None) of frame ``index``: the per-frame files of a dynamic
        scene, else frame 0's."""
        if not 0 <= index < self.n_frames:
            raise ValueError(f"frame {index} out of range: {self.path} has {self.n_frames} "
                             f"frame(s), 0..{self.n_frames - 1}")
        if self.disparity_frames is None:
            return self.disparity, self.mask
        mask = self.mask_frames[index] if self.mask_frames is not None else self.mask
        return self.disparity_frames[index], mask


def ground_truth_layout(path: str | os.PathLike) -> str | None:
    """The layout of :data:`LAYOUTS` that ``path`` holds, by the files there, or None."""
    p = Path(path)
    if p.is_file():
        return LAYOUT_KITTI if p.suffix.lower() == ".png" else None
    if not p.is_dir():
        return None
    if (p / CAPTURE_JSON).is_file():
        return LAYOUT_OURS
    if (p / DISP_LEFT).is_file() or (p / DISP_LEFT_FRAMES).is_dir():
        return LAYOUT_MIDDEVAL3
    if (p / MIDDLEBURY_DISP_LEFT).is_file():
        return LAYOUT_MIDDLEBURY2014
    return None


def is_dataset_folder(path: str | os.PathLike) -> bool:
    """Whether the folder ``path`` is a dataset (ground truth or ``calib.txt`` there)."""
    p = Path(path)
    return p.is_dir() and (ground_truth_layout(p) is not None or (p / CALIB).is_file())


def load_ground_truth(path: str | os.PathLike, *, right: bool = False,
                      checksums: bool = True) -> GroundTruth:
    """Read the ground truth of a dataset folder or a KITTI disparity PNG (the layouts of the
    module docstring); ``right`` also reads the right view's GT where the layout has one.

    One-line ValueError for a folder without ground truth, files of different sizes, a
    ``calib.txt`` whose width / height differ from the GT, or a per-frame folder with a gap;
    FileNotFoundError for a path that is not there.
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such dataset folder or KITTI disparity PNG")
    layout = ground_truth_layout(p)
    if layout == LAYOUT_KITTI:
        return _load_kitti(p)
    if p.is_file():
        raise ValueError(f"{p}: a file that is not a KITTI disparity PNG; pass a dataset folder "
                         "or a KITTI disparity PNG")
    if layout is None:
        verify_dataset(p)  # a folder of ours that was not written completely says so first
        raise ValueError(f"{p}: no ground truth disparity: {NO_GROUND_TRUTH}")
    if layout == LAYOUT_OURS:
        return _load_ours(p, right, checksums)
    verify_dataset(p)
    return _load_middlebury(p, layout, right)


def _load_ours(root: Path, right: bool, checksums: bool) -> GroundTruth:
    ds = load_dataset(root, require_gt=True, checksums=checksums)
    return GroundTruth(path=root, layout=LAYOUT_OURS, disparity=ds.gt_disparity, mask=ds.mask,
                       calib=ds.calib, n_frames=ds.n_frames,
                       disparity_frames=ds.gt_disparity_frames, mask_frames=ds.mask_frames,
                       disparity_right=ds.gt_disparity_right if right else None,
                       mask_source=MASK_LEFT if ds.mask is not None else None)


def _check_shape(file: Path, arr: np.ndarray, shape: tuple[int, int], first: Path) -> None:
    if arr.shape[-2:] != shape:
        raise ValueError(f"{file}: {arr.shape[-1]}x{arr.shape[-2]} but {first.name} is "
                         f"{shape[1]}x{shape[0]} (W x H); the files of one dataset need one size")


def _per_frame(folder: Path, suffix: str, reader) -> tuple[np.ndarray, list[Path]] | None:
    """The (F, H, W) stack of ``folder``'s NNNN files numbered 0 .. F-1 without a gap, or None
    when there is no such folder."""
    if not folder.is_dir():
        return None
    files = _frame_files(folder, suffix)
    if not files:
        raise ValueError(f"{folder}: no NNNN{suffix} frame files")
    for i, f in enumerate(files):
        if int(f.stem) != i:
            raise ValueError(f"{folder}: frame {i} is missing (found {f.name} after "
                             f"{files[i - 1].name if i else 'nothing'}); per-frame files are "
                             f"numbered from 0000 without a gap")
    arrs = [reader(f) for f in files]
    for f, a in zip(files, arrs, strict=True):
        _check_shape(f, a, arrs[0].shape, files[0])
    return np.stack(arrs), files


def _read_calib(root: Path, shape: tuple[int, int]) -> dict | None:
    file = root / CALIB
    if not file.is_file():
        return None
    calib = sim_io.read_calib_txt(file)
    cw, ch = calib.get("width"), calib.get("height")
    if cw is not None and ch is not None and (int(ch), int(cw)) != shape:
        raise ValueError(f"{file}: width={cw} height={ch} but the ground truth is "
                         f"{shape[1]}x{shape[0]}")
    return calib


def _load_middlebury(root: Path, layout: str, right: bool) -> GroundTruth:
    """MiddEval3 (``disp0GT.pfm``, per-frame ``disp0GT/``) or Middlebury 2014 (``disp0.pfm``)."""
    frames = masks = None
    if layout == LAYOUT_MIDDEVAL3:
        top_file, right_file = root / DISP_LEFT, root / DISP_RIGHT
        stacked = _per_frame(root / DISP_LEFT_FRAMES, ".pfm", _read_disp)
        if stacked is not None:
            frames, frame_files = stacked
    else:
        top_file, right_file = root / MIDDLEBURY_DISP_LEFT, root / MIDDLEBURY_DISP_RIGHT
    if top_file.is_file():
        disparity, first = _read_disp(top_file), top_file
    else:
        disparity, first = frames[0], frame_files[0]
    shape = disparity.shape
    if frames is not None:
        _check_shape(frame_files[0], frames, shape, first)
    mask = _read_mask(root / MASK_LEFT) if (root / MASK_LEFT).is_file() else None
    if mask is not None:
        _check_shape(root / MASK_LEFT, mask, shape, first)
    mask_source = MASK_LEFT if mask is not None else None
    if frames is not None:
        stacked = _per_frame(root / MASK_LEFT_FRAMES, ".png", _read_mask)
        if stacked is not None:
            masks, mask_files = stacked
            if len(masks) != len(frames):
                raise ValueError(f"{root / MASK_LEFT_FRAMES}: {len(masks)} masks but "
                                 f"{root / DISP_LEFT_FRAMES} has {len(frames)} frames")
            _check_shape(mask_files[0], masks, shape, first)
            mask_source = MASK_LEFT_FRAMES
    disparity_right = None
    if right and right_file.is_file():
        disparity_right = _read_disp(right_file)
        _check_shape(right_file, disparity_right, shape, first)
    if frames is not None:
        n_frames = len(frames)
    elif (root / LEFT_FRAMES).is_dir():  # a static sequence: every frame has frame 0's GT
        n_frames = max(1, len(_frame_files(root / LEFT_FRAMES, ".png")))
    else:
        n_frames = 1
    return GroundTruth(path=root, layout=layout, disparity=disparity, mask=mask,
                       calib=_read_calib(root, shape), n_frames=n_frames, disparity_frames=frames,
                       mask_frames=masks, disparity_right=disparity_right,
                       mask_source=mask_source)


def kitti_noc_file(path: str | os.PathLike) -> Path | None:
    """The non-occluded sibling of a KITTI ``disp_occ*`` GT file
    (``disp_occ_0/000000_10.png`` -> ``disp_noc_0/000000_10.png``) if it exists, else None."""
    p = Path(path)
    sibling = KITTI_NOC_FOLDERS.get(p.parent.name)
    if sibling is None:
        return None
    noc = p.parent.parent / sibling / p.name
    return noc if noc.is_file() else None


def _load_kitti(file: Path) -> GroundTruth:
    disparity = read_kitti_disparity(file)
    noc_file = kitti_noc_file(file)
    mask = mask_source = None
    if noc_file is not None:
        noc = read_kitti_disparity(noc_file)
        _check_shape(noc_file, noc, disparity.shape, file)
        has_gt = np.isfinite(disparity)
        mask = np.where(has_gt & np.isfinite(noc), 255, np.where(has_gt, 128, 0))
        mask = mask.astype(np.uint8)
        mask_source = f"{noc_file.parent.name}/{noc_file.name}"
    return GroundTruth(path=file, layout=LAYOUT_KITTI, disparity=disparity, mask=mask,
                       mask_source=mask_source)
