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

A folder is written as one unit: into a temporary sibling, then renamed into place (an old
folder is renamed aside and removed), so a reader never sees a mix of two captures or a half
written one. ``capture.json`` lists every other file with its size and sha256;
:func:`load_dataset` refuses a folder of ours whose files do not match that list.

Formats (PFM, PNG, calib.txt, PLY, JSON) are in :mod:`sim.formats`. :func:`load_dataset` also
reads plain Middlebury 2014 folders (``im0.png``, ``im1.png``, ``calib.txt``, ...).
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import re
import secrets
import shutil
import socket
from collections.abc import Callable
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
    "file_record", "dataset_files", "file_list", "verify_dataset", "write_file_list",
    "write_sealed_json", "sealed_json_intact",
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
_FILES = (CALIB, RIG_YAML, LEFT_IMAGE, RIGHT_IMAGE, DISP_LEFT, DISP_RIGHT, DEPTH_LEFT, MASK_LEFT,
          MASK_RIGHT, GT_POINTS)
_OUR_NAMES = frozenset((*_FILES, *_FRAME_DIRS, CAPTURE_JSON))
# written by write_dataset and by no Middlebury, ETH3D or hand-made folder: with one of these
# and no capture.json, the folder is one of ours that was not written completely
_WRITER_ONLY = (RIG_YAML, DEPTH_LEFT, GT_POINTS, DISP_RIGHT_FRAMES, DEPTH_LEFT_FRAMES)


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
    """(min, max) finite left GT disparity in px over the pixels with a surface, all frames
    (a point behind the other camera has a surface but no finite disparity); None when no
    pixel of any frame has one."""
    lo, hi = math.inf, -math.inf
    for gt in _distinct(capture.gt_left):
        d = gt.disparity[gt.valid & np.isfinite(gt.disparity)]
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
    in_view: whether any left pixel of any frame sees a surface (not in ``to_dict``).
    working_range: the rig's (near, far) depth in m, for the notice (not in ``to_dict``).
    """

    share: float
    min_disparity: float | None
    max_disparity: float | None
    ndisp: int
    min_disp: int = 0
    in_view: bool = True
    working_range: tuple[float, float] | None = None

    def to_dict(self) -> dict:
        """JSON-able record (``capture.json``'s ``beyond_search_range``)."""
        return {"share": self.share, "min_disparity": self.min_disparity,
                "max_disparity": self.max_disparity, "ndisp": self.ndisp,
                "min_disp": self.min_disp}

    def notice(self) -> str | None:
        """One line telling that nothing is in view, or that part of the scene is beyond the
        search range; None when neither."""
        if not self.in_view:
            near, far = self.working_range or (1.0, 3.0)
            return ("warning: no pixel of the left camera sees a surface in any frame, so the "
                    "dataset is empty (GT all INF, mask all 0, no GT points); move the objects "
                    f"in front of the cameras, z = {near:g} to {far:g} m")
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
    view = {"in_view": gt_disparity_bounds(capture) is not None,
            "working_range": tuple(float(v) for v in capture.rig.working_range)}
    outside = evaluated = 0
    lo, hi = math.inf, -math.inf
    for gt in _distinct(capture.gt_left):
        d = gt.disparity[gt.evaluated]
        if d.size:
            evaluated += d.size
            outside += int(np.count_nonzero((d < min_disp) | (d > ndisp - 1)))
            lo, hi = min(lo, float(d.min())), max(hi, float(d.max()))
    if evaluated == 0:
        return SearchRangeCheck(0.0, None, None, ndisp, min_disp, **view)
    return SearchRangeCheck(outside / evaluated, lo, hi, ndisp, min_disp, **view)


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


# ------------------------------------------------------------------------------ file list

def file_record(path: str | os.PathLike) -> dict:
    """{"size": bytes, "sha256": hex digest} of the file ``path``."""
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as fh:
        while chunk := fh.read(1 << 20):
            h.update(chunk)
            size += len(chunk)
    return {"size": size, "sha256": h.hexdigest()}


def _our_files(root: Path) -> list[str]:
    """'/'-separated paths of the files in ``root`` that this contract names (without
    ``capture.json``): the top-level files and the NNNN frame files, sorted."""
    found = [name for name in _FILES if (root / name).is_file()]
    for name in _FRAME_DIRS:
        folder = root / name
        if folder.is_dir():
            found += [f"{name}/{p.name}" for p in folder.iterdir()
                      if p.suffix in (".png", ".pfm") and p.stem.isdigit() and p.is_file()]
    return sorted(found)


def dataset_files(folder: str | os.PathLike) -> list[str]:
    """'/'-separated paths of every file of the dataset ``folder`` (``capture.json`` too),
    relative to it, sorted."""
    root = Path(folder)
    found = _our_files(root)
    return sorted(found + [CAPTURE_JSON]) if (root / CAPTURE_JSON).is_file() else found


def file_list(folder: str | os.PathLike) -> dict:
    """``capture.json``'s ``files``: {path: :func:`file_record`} of every file of the dataset
    ``folder`` but ``capture.json``."""
    root = Path(folder)
    return {name: file_record(root / name) for name in _our_files(root)}


_RECORD_SHA256 = "record_sha256"


def _json_sha256(record: dict) -> str:
    """sha256 hex of ``record`` without its ``record_sha256``, as sorted-key compact JSON."""
    rest = {k: v for k, v in record.items() if k != _RECORD_SHA256}
    return hashlib.sha256(json.dumps(rest, sort_keys=True, separators=(",", ":"))
                          .encode()).hexdigest()


def write_sealed_json(path: str | os.PathLike, record: dict, *, strict: bool = True) -> Path:
    """Write the mapping ``record`` as JSON (:func:`sim.formats.write_json`, ``strict`` as
    there) with one more key, ``record_sha256``: the sha256 of the rest as read back
    (:func:`sealed_json_intact` checks it). Returns the path."""
    path = Path(path)
    write_json(path, record, strict=strict)
    loaded = json.loads(path.read_bytes())
    loaded[_RECORD_SHA256] = _json_sha256(loaded)
    return write_json(path, loaded, strict=strict)


def sealed_json_intact(record: dict) -> bool:
    """Whether ``record`` (as read from a :func:`write_sealed_json` file) is unchanged."""
    return isinstance(record, dict) and record.get(_RECORD_SHA256) == _json_sha256(record)


def write_file_list(folder: str | os.PathLike) -> Path:
    """Record the files now in the dataset ``folder`` in its ``capture.json`` (created when
    absent): for a folder assembled or edited by hand. Returns ``capture.json``'s path."""
    root = Path(folder)
    cap = root / CAPTURE_JSON
    meta = _read_capture_json(root) if cap.is_file() else {}
    meta["files"] = file_list(root)
    return write_sealed_json(cap, meta)


# ------------------------------------------------------------------------ folder as a unit

_HOST = re.sub(r"[^A-Za-z0-9.-]", "_", socket.gethostname()) or "host"
_SIBLING = re.compile(r"^\.(?P<name>.+)\.(?P<kind>tmp|old)\.[0-9a-f]{8}\."
                      r"(?P<pid>\d+)@(?P<host>.+)$")


def _sibling(target: Path, kind: str) -> Path:
    """A fresh hidden sibling of ``target``: ``.NAME.tmp.TOKEN.PID@HOST`` (the folder being
    written) or ``.NAME.old...`` (the folder it replaces, removed after the swap)."""
    return target.with_name(f".{target.name}.{kind}.{secrets.token_hex(4)}.{os.getpid()}@{_HOST}")


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def _remove_stale_siblings(target: Path) -> None:
    """Remove the temporary siblings of ``target`` that a killed writer on this host left."""
    try:
        entries = list(target.parent.iterdir())
    except OSError:
        return
    for entry in entries:
        m = _SIBLING.match(entry.name)
        if (m and m["name"] == target.name and m["host"] == _HOST
                and not _process_alive(int(m["pid"]))):
            shutil.rmtree(entry, ignore_errors=True)


def _check_replaceable(target: Path) -> None:
    """ValueError unless ``target`` is absent, an empty folder or a dataset folder (one with a
    file this contract names): a folder of other files is not replaced."""
    if not target.exists():
        return
    if not target.is_dir():
        raise ValueError(f"{target}: exists and is not a folder; pass a folder for --out")
    try:
        here = Path.cwd().resolve()
    except OSError:  # the current folder was removed
        here = None
    if here is not None and target.resolve() in (here, *here.parents):
        raise ValueError(f"{target}: is the current folder or holds it, and a dataset folder is "
                         "replaced as a whole; pass it from outside (e.g. cd ..)")
    entries = sorted(p.name for p in target.iterdir())
    if entries and not _OUR_NAMES.intersection(entries):
        shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
        raise ValueError(f"{target}: holds {len(entries)} other entries ({shown}) and no "
                         "dataset, and a dataset folder is replaced as a whole; pass a new or "
                         "empty folder")


def _move_other_entries(source: Path, dest: Path) -> None:
    """Move the entries of folder ``source`` that are not dataset files into ``dest``."""
    for entry in source.iterdir():
        if entry.name not in _OUR_NAMES:
            os.rename(entry, dest / entry.name)


def _swap_in(tmp: Path, target: Path) -> None:
    """Rename the written folder ``tmp`` to ``target``; an existing ``target`` is renamed
    aside first (entries that are not dataset files move into the new folder) and removed.
    With several writers at once the last rename wins, each folder whole. On a failure (or
    Ctrl-C) between the renames the old folder is put back."""
    asides: list[Path] = []
    try:
        for _ in range(1000):
            try:
                os.rename(tmp, target)  # target absent, or an empty folder
                break
            except OSError as exc:
                if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                    raise
            aside = _sibling(target, "old")
            try:
                os.rename(target, aside)
            except FileNotFoundError:
                continue  # another writer moved it aside first
            asides.append(aside)
            _move_other_entries(aside, tmp)
        else:
            raise OSError(errno.EBUSY, f"{target}: other writers kept replacing it; try again")
    except BaseException:
        if asides and not target.exists():
            try:
                _move_other_entries(tmp, asides[-1])
                os.rename(asides.pop(), target)
            except OSError:
                pass  # the old folder stays in its sibling; the next write removes it
        raise
    for aside in asides:
        shutil.rmtree(aside, ignore_errors=True)


# ---------------------------------------------------------------------------------- writer

def write_dataset(capture: Capture, out_dir: str | os.PathLike, *,
                  progress: bool = False) -> Path:
    """Write ``capture`` as a dataset folder (the files of this module's docstring).

    ``calib.txt``'s vmin/vmax are the left GT disparity range over all frames, rounded outward
    to integers (the rig's working range when no pixel has GT); ndisp is the rig's search
    range. ``capture.json`` holds ``capture.meta`` plus n_frames, pattern_index, dynamic,
    image_size, beyond_search_range (:func:`check_search_range`) and ``files``
    (:func:`file_list`). The folder is written as a temporary sibling and renamed into place;
    an existing dataset folder is replaced whole (other entries in it are kept), stale
    siblings of killed writers are removed, and a folder of other files is refused
    (ValueError). Returns ``Path(out_dir)``.
    """
    out = Path(out_dir)
    target = out.resolve() if out.is_symlink() else out
    _check_replaceable(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_siblings(target)
    tmp = _sibling(target, "tmp")
    tmp.mkdir()
    try:
        _write_files(capture, tmp, progress=progress)
        _swap_in(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _write_files(capture: Capture, out: Path, *, progress: bool) -> None:
    """Write every file of ``capture`` into the (new, empty) folder ``out``."""
    n = capture.n_frames
    dynamic = len({id(g) for g in capture.gt_left}) > 1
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
    meta["files"] = file_list(out)
    write_sealed_json(out / CAPTURE_JSON, meta)
    tick()
    if bar is not None:
        bar.close()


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


def _check_shape(path: Path, arr: np.ndarray, shape: tuple[int, int]) -> None:
    if arr.shape[-2:] != shape:
        raise ValueError(f"{path}: shape {arr.shape[-2:]} differs from the images' {shape}")


_RENDER_AGAIN = "render it again (activestereo render, or reproduce for its datasets)"


def _read_capture_json(root: Path) -> dict:
    cap = root / CAPTURE_JSON
    try:
        meta = json.loads(cap.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise ValueError(f"{cap}: not valid JSON ({type(exc).__name__} at byte "
                         f"{getattr(exc, 'pos', getattr(exc, 'start', '?'))}); "
                         f"{_RENDER_AGAIN}") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{cap}: not a JSON object; {_RENDER_AGAIN}")
    return meta


def _listed_files(root: Path, meta: dict) -> dict:
    """``meta["files"]`` checked for shape: {relative path: (size, sha256)}."""
    files = meta.get("files")
    where = f"{root / CAPTURE_JSON}"
    if files is None:
        raise ValueError(f"{where}: lists no files (written by an older activestereo or by "
                         f"hand), so the folder cannot be checked; {_RENDER_AGAIN}")
    if not isinstance(files, dict):
        raise ValueError(f"{where}: its file list is not a mapping; {_RENDER_AGAIN}")
    listed = {}
    for name, record in files.items():
        parts = PurePosixPath(name).parts
        ok = (isinstance(record, dict) and parts and not PurePosixPath(name).is_absolute()
              and ".." not in parts and "\\" not in name)
        size, digest = (record.get("size"), record.get("sha256")) if ok else (None, None)
        if not (ok and isinstance(size, int) and not isinstance(size, bool) and size >= 0
                and isinstance(digest, str) and re.fullmatch(r"[0-9a-f]{64}", digest)):
            raise ValueError(f"{where}: its file list is damaged at {_short(name)}; "
                             f"{_RENDER_AGAIN}")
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
        ours = [name for name in _WRITER_ONLY if (root / name).exists()]
        if ours:
            raise ValueError(f"{root}: has {', '.join(ours)} of an activestereo dataset but no "
                             f"{CAPTURE_JSON}, so it was not written completely (interrupted, "
                             f"or out of disk space); {_RENDER_AGAIN}")
        return {}
    meta = _read_capture_json(root)
    listed = _listed_files(root, meta)
    if not sealed_json_intact(meta):
        raise ValueError(f"{root / CAPTURE_JSON}: changed after it was written (its "
                         f"{_RECORD_SHA256} does not match); {_RENDER_AGAIN}")
    unlisted = [name for name in _our_files(root) if name not in listed]
    if unlisted:
        more = f" (and {len(unlisted) - 1} more)" if len(unlisted) > 1 else ""
        raise ValueError(f"{root}: {unlisted[0]}{more} is not in {CAPTURE_JSON}'s file list "
                         f"(left by another capture, or added by hand); {_RENDER_AGAIN}")
    for name, (size, _) in sorted(listed.items()):
        file = root / name
        try:
            found = file.stat().st_size if file.is_file() else None
        except OSError:
            found = None
        if found is None:
            raise ValueError(f"{root}: {name}, listed in {CAPTURE_JSON}, is missing; "
                             f"{_RENDER_AGAIN}")
        if found != size:
            raise ValueError(f"{root}: {name} has {found} bytes but {CAPTURE_JSON} lists "
                             f"{size} (not written completely, or changed); {_RENDER_AGAIN}")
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
    require_gt : raise FileNotFoundError if ``disp0GT.pfm`` is missing.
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
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such dataset folder")
    if frames is not None and frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    for _ in range(3):
        before = _stamp(root / CAPTURE_JSON)
        try:
            meta = verify_dataset(root)
            listed = _listed_files(root, meta) if checksums and meta else {}
            ds = _load_files(root, frames, require_gt, meta,
                             lambda file, listed=listed: _check_sha256(root, listed, [file]))
        except (OSError, ValueError):
            if _stamp(root / CAPTURE_JSON) == before:
                raise
            continue  # replaced while being read: read the new folder
        if _stamp(root / CAPTURE_JSON) == before:
            return ds
    raise ValueError(f"{root}: was replaced while it was read, three times; try again when "
                     "the render that writes it has ended")


def _check_sha256(root: Path, listed: dict, files: list[Path]) -> None:
    """ValueError naming the first of ``files`` whose sha256 is not the one ``listed``."""
    for file in files:
        name = file.relative_to(root).as_posix()
        if name in listed and file_record(file)["sha256"] != listed[name][1]:
            raise ValueError(f"{root}: {name} differs from the file {CAPTURE_JSON} lists "
                             f"(sha256), so it was changed; {_RENDER_AGAIN}")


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
        for p in files:
            before_read(p)
        arrs = [reader(p) for p in files]
        for p, a in zip(files, arrs, strict=True):
            _check_shape(p, a, shape)
        return np.stack(arrs)

    gt_frames = per_frame(DISP_LEFT_FRAMES, ".pfm", _read_disp)
    mask_frames = per_frame(MASK_LEFT_FRAMES, ".png", _read_mask)
    return Dataset(path=root, left=left, right=right, calib=calib, gt_disparity=gt,
                   gt_disparity_right=gt_right, depth=depth, mask=mask,
                   gt_disparity_frames=gt_frames, mask_frames=mask_frames, meta=meta)
