"""The dataset folder's file and folder names, spelled here and nowhere else, and the
names of per-frame files (``docs/dataset.md``)."""

from __future__ import annotations

from pathlib import PurePosixPath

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
MATERIAL_LEFT = "material0.png"
DISP_LEFT_FRAMES = "disp0GT"
DISP_RIGHT_FRAMES = "disp1GT"
DEPTH_LEFT_FRAMES = "depth0GT"
MASK_LEFT_FRAMES = "mask0nocc"
MATERIAL_LEFT_FRAMES = "material0"
GT_POINTS = "gt_points.ply"
#: exact projector coordinates (column, row; projector px, NaN where unlit) each pixel sees
PROJ_COL_LEFT = "projcol0GT.pfm"
PROJ_ROW_LEFT = "projrow0GT.pfm"
PROJ_COL_RIGHT = "projcol1GT.pfm"
PROJ_ROW_RIGHT = "projrow1GT.pfm"
PROJ_GT_FILES = (PROJ_COL_LEFT, PROJ_ROW_LEFT, PROJ_COL_RIGHT, PROJ_ROW_RIGHT)
PROJ_GT_FRAMES = tuple(name.removesuffix(".pfm") for name in PROJ_GT_FILES)
#: Middlebury 2014 full datasets name their ground truth without "GT"
MIDDLEBURY_DISP_LEFT = "disp0.pfm"
MIDDLEBURY_DISP_RIGHT = "disp1.pfm"
CAPTURE_JSON = "capture.json"

FRAME_DIGITS = 4  # per-frame files are NNNN.png / NNNN.pfm

#: the per-frame folders and the top-level files a dataset of ours may hold
FRAME_FOLDERS = (LEFT_FRAMES, RIGHT_FRAMES, DISP_LEFT_FRAMES, DISP_RIGHT_FRAMES,
                 DEPTH_LEFT_FRAMES, MASK_LEFT_FRAMES, MATERIAL_LEFT_FRAMES, *PROJ_GT_FRAMES)
DATASET_FILES = (CALIB, RIG_YAML, LEFT_IMAGE, RIGHT_IMAGE, DISP_LEFT, DISP_RIGHT, DEPTH_LEFT,
                 MASK_LEFT, MASK_RIGHT, MATERIAL_LEFT, GT_POINTS, *PROJ_GT_FILES)
OUR_NAMES = frozenset((*DATASET_FILES, *FRAME_FOLDERS, CAPTURE_JSON))
# written by write_dataset and by no Middlebury, ETH3D or hand-made folder: with one of these
# and no capture.json, the folder is one of ours that was not written completely
WRITER_ONLY = (RIG_YAML, DEPTH_LEFT, GT_POINTS, DISP_RIGHT_FRAMES, DEPTH_LEFT_FRAMES,
               MATERIAL_LEFT, MATERIAL_LEFT_FRAMES, *PROJ_GT_FILES, *PROJ_GT_FRAMES)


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
