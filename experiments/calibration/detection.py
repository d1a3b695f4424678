"""Corner detection in rendered board views: cv2.findChessboardCorners + cornerSubPix for the
checkerboard, cv2.aruco.CharucoDetector for the ChArUco board (corners by id)."""

from __future__ import annotations

import numpy as np

from experiments.calibration.targets import CharucoTarget, CheckerBoard

__all__ = ["detect_corners", "charuco_detector", "detect_charuco", "CHARUCO_WINDOW",
           "CHARUCO_MIN_CORNERS"]


def _bilinear(image: np.ndarray, x: float, y: float) -> float:
    import cv2

    patch = cv2.getRectSubPix(np.asarray(image, np.float32), (1, 1), (float(x), float(y)))
    return float(patch[0, 0])


def detect_corners(image: np.ndarray, board: CheckerBoard) -> np.ndarray | None:
    """(cols * rows, 2) float64 sub-pixel corners of ``board`` in ``image`` (uint8 or float
    in [0, 1]), OpenCV order with corner 0 the one whose outer square is dark; None when
    ``cv2.findChessboardCorners`` does not find the board.

    ``cv2.cornerSubPix`` refines with a window of half-size 0.3 x the smallest corner spacing
    (2..15 px), iterating to 0.001 px.
    """
    import cv2

    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = np.clip(np.round(np.asarray(img, np.float64) * 255), 0, 255).astype(np.uint8)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(img, board.pattern_size, flags=flags)
    if not found:
        return None
    c = corners.reshape(board.rows, board.cols, 2).astype(np.float64)
    spacing = min(np.linalg.norm(np.diff(c, axis=1), axis=2).min(),
                  np.linalg.norm(np.diff(c, axis=0), axis=2).min())
    win = int(np.clip(0.3 * spacing, 2, 15))
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-3)
    refined = cv2.cornerSubPix(img, corners.astype(np.float32), (win, win), (-1, -1), crit)
    c = refined.reshape(-1, 2).astype(np.float64)
    # the square beyond corner 0 is dark, the one beside it (across the row direction) light
    ex = c[1] - c[0]
    ey = c[board.cols] - c[0]
    outer = c[0] - 0.5 * ex - 0.5 * ey
    beside = c[0] - 0.5 * ex + 0.5 * ey
    if _bilinear(img, *outer) > _bilinear(img, *beside):
        c = c[::-1].copy()
    return c


#: ChArUco corners are refined with ``cv2.cornerSubPix`` in a window of half-size this times
#: the smallest corner spacing in the image: the box stays inside the part of the image that
#: is point-symmetric about the corner (the X junction and the nearest black marker borders,
#: 0.23 squares for 0.75-square 5 x 5 markers), which keeps the refinement unbiased
CHARUCO_WINDOW = 0.15


#: views whose two images share fewer ChArUco corners than this are dropped
CHARUCO_MIN_CORNERS = 8


def charuco_detector(board: CharucoTarget):
    """The ``cv2.aruco.CharucoDetector`` of :func:`detect_charuco`: marker corners refined
    with CORNER_REFINE_SUBPIX to 0.001 px, missed markers recovered (``tryRefineMarkers``)."""
    import cv2

    dp = cv2.aruco.DetectorParameters()
    dp.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    dp.cornerRefinementMinAccuracy = 1e-3
    dp.cornerRefinementMaxIterations = 100
    cp = cv2.aruco.CharucoParameters()
    cp.tryRefineMarkers = True
    return cv2.aruco.CharucoDetector(board.cv_board(), cp, dp)


def detect_charuco(image: np.ndarray, board: CharucoTarget, detector=None
                   ) -> tuple[np.ndarray, np.ndarray] | None:
    """(ids (N,) int, corners (N, 2) float64 px) of the ChArUco corners found in ``image``
    (uint8 or float in [0, 1]), ids ascending (row k of ``board.object_points()``); None
    when fewer than 4 are found.

    ``cv2.aruco.CharucoDetector.detectBoard`` (:func:`charuco_detector`) finds the markers
    and interpolates the corners; they are then refined with ``cv2.cornerSubPix`` in a
    window of half-size :data:`CHARUCO_WINDOW` x the smallest distance between two found
    corners (at least 2 px), to 0.001 px. OpenCV's own window reaches the markers' corners
    (their distance less 2 px, at most 10 px) and is biased by them: measured on 6 poses at
    640 x 480 without noise, 0.035 px mean and 0.072 px 90th percentile against 0.025 and
    0.038 px refined (with noise 0.076 / 0.150 against 0.064 / 0.114 px).
    """
    import cv2

    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = np.clip(np.round(np.asarray(img, np.float64) * 255), 0, 255).astype(np.uint8)
    det = charuco_detector(board) if detector is None else detector
    corners, ids, _, _ = det.detectBoard(img)
    if ids is None or len(ids) < 4:
        return None
    ids = np.asarray(ids).ravel().astype(np.int64)
    c = np.asarray(corners, np.float64).reshape(-1, 2)
    d = np.linalg.norm(c[:, None] - c[None], axis=2)
    np.fill_diagonal(d, np.inf)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-3)
    win = max(int(CHARUCO_WINDOW * d.min()), 2)
    refined = cv2.cornerSubPix(img, c.astype(np.float32).reshape(-1, 1, 2), (win, win),
                               (-1, -1), crit).reshape(-1, 2).astype(np.float64)
    order = np.argsort(ids)
    return ids[order], refined[order]
