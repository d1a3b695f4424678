"""Writing a capture as a dataset folder, as one unit: into a hidden sibling folder renamed
into place (``docs/dataset.md``); and the GT summaries the writer records."""

from __future__ import annotations

import errno
import math
import os
import re
import secrets
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sim.dataset.names import (
    CALIB,
    CAPTURE_JSON,
    DEPTH_LEFT,
    DISP_LEFT,
    DISP_RIGHT,
    GT_POINTS,
    LEFT_IMAGE,
    MASK_LEFT,
    MASK_RIGHT,
    MATERIAL_LEFT,
    OUR_NAMES,
    PROJ_GT_FILES,
    RIG_YAML,
    RIGHT_IMAGE,
    frame_file,
)
from sim.dataset.records import (
    file_list,
    write_sealed_json,
)
from sim.io import (
    HOST,
    process_running,
    write_pfm,
    write_ply,
    write_png,
)

if TYPE_CHECKING:
    from sim.capture import Capture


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


def material_map(capture: Capture, gt) -> np.ndarray | None:
    """uint8 (H, W) material class of each pixel of the view ``gt`` (``ViewGroundTruth``):
    ``capture.meta["materials"]["objects"][object_id]``, 0 where no surface (the classes are
    ``capture.meta["materials"]["classes"]``); None for a capture whose record has no
    materials (one built by hand)."""
    record = capture.meta.get("materials")
    if not isinstance(record, dict) or "objects" not in record:
        return None
    table = np.zeros(len(record["objects"]) + 1, np.uint8)
    table[1:] = record["objects"]
    return table[gt.object_id.astype(np.int64) + 1]


def _grey8(img: np.ndarray) -> np.ndarray:
    return img if img.dtype in (np.uint8, np.uint16) else np.clip(img, 0, 255).astype(np.uint8)


def _point_colours(image: np.ndarray, valid: np.ndarray, max_dn: int) -> np.ndarray:
    """uint8 (N, 3) grey RGB of the ``valid`` pixels (row-major) of a sensor image; uint16
    images are scaled from 0 .. ``max_dn`` to 0 .. 255."""
    grey = _grey8(image)[valid]
    if grey.dtype != np.uint8:
        grey = np.clip(np.rint(grey * (255.0 / max_dn)), 0, 255).astype(np.uint8)
    return np.repeat(grey[:, None], 3, axis=1)


#: a writer's hidden sibling of dataset folder ``name``: the new folder (tmp) or the old one
SIBLING = re.compile(r"^\.(?P<name>.+)\.(?P<kind>tmp|old)\.[0-9a-f]{8}\."
                     r"(?P<pid>\d+)@(?P<host>.+)$")


def _sibling(target: Path, kind: str) -> Path:
    """A fresh hidden sibling of ``target``: ``.NAME.tmp.TOKEN.PID@HOST`` (the folder being
    written) or ``.NAME.old...`` (the folder it replaces, removed after the swap)."""
    return target.with_name(f".{target.name}.{kind}.{secrets.token_hex(4)}.{os.getpid()}@{HOST}")


def _remove_stale_siblings(target: Path) -> None:
    """Remove the temporary siblings of ``target`` that a killed writer on this host left."""
    try:
        entries = list(target.parent.iterdir())
    except OSError:
        return
    for entry in entries:
        m = SIBLING.match(entry.name)
        if (m and m["name"] == target.name and m["host"] == HOST
                and not process_running(int(m["pid"]))):
            shutil.rmtree(entry, ignore_errors=True)


def check_replaceable(target: Path) -> None:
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
    if entries and not OUR_NAMES.intersection(entries):
        shown = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
        what = "1 other entry" if len(entries) == 1 else f"{len(entries)} other entries"
        raise ValueError(f"{target}: holds {what} ({shown}) and no dataset, and a dataset "
                         "folder is replaced as a whole; pass a new or empty folder")


def _move_other_entries(source: Path, dest: Path) -> None:
    """Move the entries of folder ``source`` that are not dataset files into ``dest``."""
    for entry in source.iterdir():
        if entry.name not in OUR_NAMES:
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


def write_dataset(capture: Capture, out_dir: str | os.PathLike, *,
                  progress: bool = False, projector_gt: bool = True) -> Path:
    """Write ``capture`` as a dataset folder (the files of this module's docstring).

    ``projector_gt=False`` leaves out the exact projector coordinates (``projcol0GT.pfm``
    and the rest: four float32 maps per frame, half of a moving capture's bytes), which only
    structured-light decoding is scored against; the reader gives None for them.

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
    check_replaceable(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_siblings(target)
    tmp = _sibling(target, "tmp")
    tmp.mkdir()
    try:
        _write_files(capture, tmp, progress=progress, projector_gt=projector_gt)
        _swap_in(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _write_projector_gt(out: Path, gl, gr, frame: int | None) -> None:
    """The four projector-coordinate maps of one frame (float32 PFM, NaN where unlit)."""
    maps = (gl.proj_col, gl.proj_row, gr.proj_col, gr.proj_row)
    for name, values in zip(PROJ_GT_FILES, maps, strict=True):
        write_pfm(out / frame_file(name, frame), np.asarray(values, np.float32))


def _write_files(capture: Capture, out: Path, *, progress: bool, projector_gt: bool) -> None:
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
    if projector_gt:
        _write_projector_gt(out, gl, gr, None)
    materials = material_map(capture, gl)
    if materials is not None:
        write_png(out / MATERIAL_LEFT, materials)
    tick()
    if dynamic:
        for f in range(n):
            gl_f, gr_f = capture.gt_left[f], capture.gt_right[f]
            write_pfm(out / frame_file(DISP_LEFT, f), gl_f.disparity)
            write_pfm(out / frame_file(DISP_RIGHT, f), gr_f.disparity)
            write_pfm(out / frame_file(DEPTH_LEFT, f), gl_f.depth)
            write_png(out / frame_file(MASK_LEFT, f), gl_f.mask())
            if projector_gt:
                _write_projector_gt(out, gl_f, gr_f, f)
            if materials is not None:
                write_png(out / frame_file(MATERIAL_LEFT, f), material_map(capture, gl_f))
            tick()
    colours = _point_colours(capture.left[0], gl.valid, capture.sensor.max_dn)
    write_ply(out / GT_POINTS, gl.points(capture.rig.left), colours,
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
