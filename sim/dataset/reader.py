"""Reading a dataset folder, ours (checked against ``capture.json``'s file list) or a plain
Middlebury-style one (``docs/dataset.md``)."""

from __future__ import annotations

import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

import numpy as np

from sim.dataset.names import (
    CALIB,
    CAPTURE_JSON,
    DEPTH_LEFT,
    DISP_LEFT,
    DISP_LEFT_FRAMES,
    DISP_RIGHT,
    LEFT_FRAMES,
    LEFT_IMAGE,
    MASK_LEFT,
    MASK_LEFT_FRAMES,
    MATERIAL_LEFT,
    MATERIAL_LEFT_FRAMES,
    MIDDLEBURY_DISP_LEFT,
    MIDDLEBURY_DISP_RIGHT,
    PROJ_GT_FILES,
    RIGHT_FRAMES,
    RIGHT_IMAGE,
    WRITER_ONLY,
)
from sim.dataset.records import (
    RECORD_KEY,
    RENDER_AGAIN,
    file_record,
    our_files,
    read_capture_json,
    sealed_json_intact,
)
from sim.dataset.writer import SIBLING
from sim.io import (
    read_calib_txt,
    read_pfm,
    read_png,
)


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
    material : uint8 (H, W) left material class of each pixel of frame 0 (0 = no surface; the
        class names are ``meta["materials"]["classes"]``) or None.
    material_frames : uint8 (F, H, W) per-frame material maps (dynamic scenes) or None.
    proj_col, proj_row : float32 (H, W) exact projector column and row (projector px, OpenCV
        convention) of the point each left pixel sees in frame 0, NaN where the projector does
        not light it; None without ``projcol0GT.pfm`` / ``projrow0GT.pfm``.
    proj_col_right, proj_row_right : the same for the right view, or None.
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
    material: np.ndarray | None = None
    material_frames: np.ndarray | None = None
    proj_col: np.ndarray | None = None
    proj_row: np.ndarray | None = None
    proj_col_right: np.ndarray | None = None
    proj_row_right: np.ndarray | None = None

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


def _load_images(root: Path, frames_dir: str, image: str, frames: int | None,
                 before_read: Callable[[Path], None]) -> np.ndarray:
    """The (F, H, W) float32 images of one view; ``before_read(file)`` before each file."""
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
    for p in files:
        before_read(p)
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


def _read_material(path: Path) -> np.ndarray:
    m = read_png(path)
    if m.ndim != 2 or m.dtype != np.uint8:
        raise ValueError(f"{path}: a material map must be a 1-channel 8-bit PNG of class ids, "
                         f"got {m.dtype} with shape {m.shape}")
    return m


def _check_shape(path: Path, arr: np.ndarray, shape: tuple[int, int]) -> None:
    if arr.shape[-2:] != shape:
        raise ValueError(f"{path}: shape {arr.shape[-2:]} differs from the images' {shape}")


def _listed_files(root: Path, meta: dict) -> dict:
    """``meta["files"]`` checked for shape: {relative path: (size, sha256)}."""
    files = meta.get("files")
    where = f"{root / CAPTURE_JSON}"
    if files is None:
        raise ValueError(f"{where}: lists no files (written by an older activestereo or by "
                         f"hand), so the folder cannot be checked; {RENDER_AGAIN}")
    if not isinstance(files, dict):
        raise ValueError(f"{where}: its file list is not a mapping; {RENDER_AGAIN}")
    listed = {}
    for name, record in files.items():
        parts = PurePosixPath(name).parts
        ok = (isinstance(record, dict) and parts and not PurePosixPath(name).is_absolute()
              and ".." not in parts and "\\" not in name)
        size, digest = (record.get("size"), record.get("sha256")) if ok else (None, None)
        if not (ok and isinstance(size, int) and not isinstance(size, bool) and size >= 0
                and isinstance(digest, str) and re.fullmatch(r"[0-9a-f]{64}", digest)):
            raise ValueError(f"{where}: its file list is damaged at {_short(name)}; "
                             f"{RENDER_AGAIN}")
        listed[name] = (size, digest)
    return listed


def _short(text: str) -> str:
    text = repr(text)
    return text if len(text) <= 40 else text[:37] + "..."


def verify_dataset(path: str | os.PathLike, *, checksums: bool = False) -> dict:
    """Check that the folder ``path`` is a whole dataset; returns its ``capture.json`` ({} for
    a plain Middlebury-style folder without one).

    A folder with files only ``write_dataset`` writes (``rig.yaml``, ``depth0GT.pfm``,
    ``gt_points.ply``, ...) needs ``capture.json``; with ``capture.json``, every file of the
    folder that this contract names must be in its ``files`` list and every listed file must
    be there with the listed size (and, with ``checksums``, sha256). Anything else is a
    one-line ValueError naming the folder, what is wrong and what to do.
    """
    root = Path(path)
    if not (root / CAPTURE_JSON).is_file():
        ours = [name for name in WRITER_ONLY if (root / name).exists()]
        if ours:
            raise ValueError(f"{root}: has {', '.join(ours)} of an activestereo dataset but no "
                             f"{CAPTURE_JSON}, so it was not written completely (interrupted, "
                             f"or out of disk space); {RENDER_AGAIN}")
        return {}
    meta = read_capture_json(root)
    listed = _listed_files(root, meta)
    if not sealed_json_intact(meta):
        raise ValueError(f"{root / CAPTURE_JSON}: changed after it was written (its "
                         f"{RECORD_KEY} does not match); {RENDER_AGAIN}")
    unlisted = [name for name in our_files(root) if name not in listed]
    if unlisted:
        more = f" (and {len(unlisted) - 1} more)" if len(unlisted) > 1 else ""
        raise ValueError(f"{root}: {unlisted[0]}{more} is not in {CAPTURE_JSON}'s file list "
                         f"(left by another capture, or added by hand); {RENDER_AGAIN}")
    for name, (size, _) in sorted(listed.items()):
        file = root / name
        try:
            found = file.stat().st_size if file.is_file() else None
        except OSError:
            found = None
        if found is None:
            raise ValueError(f"{root}: {name}, listed in {CAPTURE_JSON}, is missing; "
                             f"{RENDER_AGAIN}")
        if found != size:
            raise ValueError(f"{root}: {name} has {found} bytes but {CAPTURE_JSON} lists "
                             f"{size} (not written completely, or changed); {RENDER_AGAIN}")
    if checksums:
        _check_sha256(root, listed, [root / name for name in sorted(listed)])
    return meta


def _stamp(file: Path) -> tuple | None:
    try:
        st = file.stat()
    except OSError:
        return None
    return st.st_ino, st.st_dev, st.st_mtime_ns, st.st_size


def load_dataset(path: str | os.PathLike, *, frames: int | None = None,
                 require_gt: bool = False, checksums: bool = True) -> Dataset:
    """Load a dataset folder.

    Parameters
    ----------
    path : folder with at least ``calib.txt`` and ``im0``/``im1`` images.
    frames : load only the first ``frames`` frames (None = all).
    require_gt : raise FileNotFoundError if there is no ``disp0GT.pfm`` (nor, in a folder
        without ``capture.json``, a Middlebury 2014 ``disp0.pfm``, read in its place).
    checksums : compare the sha256 of every file read with ``capture.json`` before reading
        it (the sizes of all listed files are always compared, :func:`verify_dataset`).
        Adds 10 to 40 % to the load time (+6 ms for a 640x480 7-frame static capture, +45 ms
        for a 13-frame dynamic one); pass False where the same folder is loaded many times.

    Returns
    -------
    Dataset. Missing required files raise FileNotFoundError naming the file; images,
    ground truth or masks of different sizes, and a folder of ours that is not whole
    (:func:`verify_dataset`), raise ValueError. A folder replaced while it was read is read
    again.
    """
    root = Path(path)
    if frames is not None and frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    deadline = time.monotonic() + _REPLACE_WAIT_S
    while True:
        while not root.is_dir() and _being_replaced(root) and time.monotonic() < deadline:
            time.sleep(0.01)  # between a writer's two renames
        if not root.is_dir():
            raise FileNotFoundError(f"{root}: no such dataset folder")
        before = _stamp(root / CAPTURE_JSON)
        try:
            meta = verify_dataset(root)
            listed = _listed_files(root, meta) if checksums and meta else {}
            ds = _load_files(root, frames, require_gt, meta,
                             lambda file, listed=listed: _check_sha256(root, listed, [file]))
        except (OSError, ValueError):
            replaced = _stamp(root / CAPTURE_JSON) != before or _being_replaced(root)
            if not replaced or time.monotonic() > deadline:
                raise
            continue  # replaced while being read: read the new folder
        if _stamp(root / CAPTURE_JSON) == before:
            return ds
        if time.monotonic() > deadline:
            raise ValueError(f"{root}: was replaced again and again while it was read; try "
                             "again when the render that writes it has ended")


#: how long a reader waits for a dataset folder that a writer is replacing (s)
_REPLACE_WAIT_S = 5.0


def _being_replaced(root: Path) -> bool:
    """A writer's sibling of ``root`` exists: ``root`` is being written or swapped."""
    try:
        return any(m is not None and m["name"] == root.name
                   for m in (SIBLING.match(e.name) for e in os.scandir(root.parent or ".")))
    except OSError:
        return False


def _check_sha256(root: Path, listed: dict, files: list[Path]) -> None:
    """ValueError naming the first of ``files`` whose sha256 is not the one ``listed``."""
    for file in files:
        name = file.relative_to(root).as_posix()
        if name in listed and file_record(file)["sha256"] != listed[name][1]:
            raise ValueError(f"{root}: {name} differs from the file {CAPTURE_JSON} lists "
                             f"(sha256), so it was changed; {RENDER_AGAIN}")


def _load_files(root: Path, frames: int | None, require_gt: bool, meta: dict,
                before_read: Callable[[Path], None]) -> Dataset:
    """:func:`load_dataset`'s reading of the files of ``root``, calling ``before_read(file)``
    before it reads each one."""
    if (root / CALIB).is_file():
        before_read(root / CALIB)
    calib = read_calib_txt(root / CALIB)
    left = _load_images(root, LEFT_FRAMES, LEFT_IMAGE, frames, before_read)
    right = _load_images(root, RIGHT_FRAMES, RIGHT_IMAGE, frames, before_read)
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
        before_read(p)
        arr = reader(p)
        _check_shape(p, arr, shape)
        return arr

    gt = optional(DISP_LEFT, _read_disp)
    gt_right = optional(DISP_RIGHT, _read_disp)
    if gt is None and not meta:  # a Middlebury 2014 folder
        gt = optional(MIDDLEBURY_DISP_LEFT, _read_disp)
        gt_right = optional(MIDDLEBURY_DISP_RIGHT, _read_disp)
    if gt is None and require_gt:
        raise FileNotFoundError(f"{root}: no ground truth disparity ({DISP_LEFT}, or "
                                f"{MIDDLEBURY_DISP_LEFT} in a Middlebury 2014 folder)")
    depth = optional(DEPTH_LEFT, _read_disp)
    mask = optional(MASK_LEFT, _read_mask)
    material = optional(MATERIAL_LEFT, _read_material)
    proj = [optional(name, _read_disp) for name in PROJ_GT_FILES]

    n = left.shape[0]

    def per_frame(name, suffix, reader):
        folder = root / name
        if not folder.is_dir():
            return None
        files = _frame_files(folder, suffix)[:n]
        if len(files) < n:
            raise ValueError(f"{folder}: {len(files)} files but {n} image frames were loaded")
        for p in files:
            before_read(p)
        arrs = [reader(p) for p in files]
        for p, a in zip(files, arrs, strict=True):
            _check_shape(p, a, shape)
        return np.stack(arrs)

    gt_frames = per_frame(DISP_LEFT_FRAMES, ".pfm", _read_disp)
    mask_frames = per_frame(MASK_LEFT_FRAMES, ".png", _read_mask)
    material_frames = per_frame(MATERIAL_LEFT_FRAMES, ".png", _read_material)
    return Dataset(path=root, left=left, right=right, calib=calib, gt_disparity=gt,
                   gt_disparity_right=gt_right, depth=depth, mask=mask,
                   gt_disparity_frames=gt_frames, mask_frames=mask_frames, meta=meta,
                   material=material, material_frames=material_frames,
                   proj_col=proj[0], proj_row=proj[1], proj_col_right=proj[2],
                   proj_row_right=proj[3])
