"""The dataset folder contract: its file names, the writer and the reader (``docs/dataset.md``).

Rooms: :mod:`~sim.dataset.names` (every file name), :mod:`~sim.dataset.records` (the file
list in ``capture.json``), :mod:`~sim.dataset.writer`, :mod:`~sim.dataset.reader`.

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

Formats (PFM, PNG, calib.txt, PLY, JSON) are in :mod:`sim.io`. :func:`load_dataset` also
reads plain Middlebury 2014 folders (``im0.png``, ``im1.png``, ``calib.txt``, ...).
:mod:`~sim.dataset.foreign` reads the ground truth alone, for scoring, from our folders,
MiddEval3, Middlebury 2014 and KITTI (:func:`load_ground_truth`), and KITTI's 16-bit PNGs.
"""

from sim.dataset.foreign import (
    GroundTruth,
    ground_truth_layout,
    kitti_png_values,
    load_ground_truth,
    read_estimate,
    read_kitti_disparity,
    write_kitti_disparity,
)
from sim.dataset.names import (
    CALIB,
    CAPTURE_JSON,
    DEPTH_LEFT,
    DEPTH_LEFT_FRAMES,
    DISP_LEFT,
    DISP_LEFT_FRAMES,
    DISP_RIGHT,
    DISP_RIGHT_FRAMES,
    FRAME_DIGITS,
    GT_POINTS,
    LEFT_FRAMES,
    LEFT_IMAGE,
    MASK_LEFT,
    MASK_LEFT_FRAMES,
    MASK_RIGHT,
    MATERIAL_LEFT,
    MATERIAL_LEFT_FRAMES,
    RIG_YAML,
    RIGHT_FRAMES,
    RIGHT_IMAGE,
    frame_file,
)
from sim.dataset.reader import Dataset, load_dataset, to_grey_float, verify_dataset
from sim.dataset.records import (
    dataset_files,
    file_list,
    file_record,
    sealed_json_intact,
    write_file_list,
    write_sealed_json,
)
from sim.dataset.writer import (
    SearchRangeCheck,
    check_search_range,
    gt_disparity_bounds,
    write_dataset,
)

__all__ = [
    "CALIB", "RIG_YAML", "LEFT_IMAGE", "RIGHT_IMAGE", "LEFT_FRAMES", "RIGHT_FRAMES",
    "DISP_LEFT", "DISP_RIGHT", "DEPTH_LEFT", "MASK_LEFT", "MASK_RIGHT", "DISP_LEFT_FRAMES",
    "DISP_RIGHT_FRAMES", "DEPTH_LEFT_FRAMES", "MASK_LEFT_FRAMES", "MATERIAL_LEFT",
    "MATERIAL_LEFT_FRAMES", "GT_POINTS", "CAPTURE_JSON",
    "FRAME_DIGITS", "frame_file", "SearchRangeCheck", "check_search_range",
    "gt_disparity_bounds", "write_dataset", "Dataset", "load_dataset", "to_grey_float",
    "file_record", "dataset_files", "file_list", "verify_dataset", "write_file_list",
    "write_sealed_json", "sealed_json_intact", "GroundTruth", "load_ground_truth",
    "ground_truth_layout", "read_estimate", "read_kitti_disparity", "write_kitti_disparity",
    "kitti_png_values",
]
