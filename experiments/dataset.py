"""Read a dataset folder: our rendered captures and plain Middlebury 2014-style folders.

Layout (``notes/rig-contract.md``): ``calib.txt``, ``im0.png``/``im1.png`` or every frame in
``im0/NNNN.png``/``im1/NNNN.png``, ``disp0GT.pfm``, ``disp1GT.pfm``, ``depth0GT.pfm``,
``mask0nocc.png``, per-frame ``disp0GT/NNNN.pfm`` and ``mask0nocc/NNNN.png``, ``capture.json``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sim.formats import read_calib_txt, read_pfm, read_png

__all__ = ["Dataset", "load_dataset", "to_grey_float"]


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
            raise FileNotFoundError(f"{self.path / 'disp0GT.pfm'}: no ground truth disparity")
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


def _load_images(root: Path, name: str, frames: int | None) -> np.ndarray:
    folder = root / name
    if folder.is_dir():
        files = _frame_files(folder, ".png")
        if not files:
            raise FileNotFoundError(f"{folder}: no NNNN.png frames")
    elif (root / f"{name}.png").is_file():
        files = [root / f"{name}.png"]
    else:
        raise FileNotFoundError(f"{root}: no {name}.png or {name}/NNNN.png images")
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
    calib = read_calib_txt(root / "calib.txt")
    left = _load_images(root, "im0", frames)
    right = _load_images(root, "im1", frames)
    if left.shape[1:] != right.shape[1:]:
        raise ValueError(f"{root}: left images are {left.shape[1:]} but right images are "
                         f"{right.shape[1:]} (H, W)")
    if left.shape[0] != right.shape[0]:
        raise ValueError(f"{root}: {left.shape[0]} left frames but {right.shape[0]} right frames")
    shape = left.shape[1:]
    cw, ch = calib.get("width"), calib.get("height")
    if cw is not None and ch is not None and (int(ch), int(cw)) != shape:
        raise ValueError(f"{root / 'calib.txt'}: width={cw} height={ch} but the images are "
                         f"{shape[1]}x{shape[0]}")

    def optional(name, reader):
        p = root / name
        if not p.is_file():
            return None
        arr = reader(p)
        _check_shape(p, arr, shape)
        return arr

    gt = optional("disp0GT.pfm", _read_disp)
    if gt is None and require_gt:
        raise FileNotFoundError(f"{root / 'disp0GT.pfm'}: no ground truth disparity")
    gt_right = optional("disp1GT.pfm", _read_disp)
    depth = optional("depth0GT.pfm", _read_disp)
    mask = optional("mask0nocc.png", _read_mask)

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

    gt_frames = per_frame("disp0GT", ".pfm", _read_disp)
    mask_frames = per_frame("mask0nocc", ".png", _read_mask)
    meta = {}
    cap = root / "capture.json"
    if cap.is_file():
        try:
            meta = json.loads(cap.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{cap}: not valid JSON: {exc}") from None
    return Dataset(path=root, left=left, right=right, calib=calib, gt_disparity=gt,
                   gt_disparity_right=gt_right, depth=depth, mask=mask,
                   gt_disparity_frames=gt_frames, mask_frames=mask_frames, meta=meta)
