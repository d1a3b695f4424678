"""Calibration records: one camera's cv2.calibrateCamera result and the calibrated pair
(cv2.stereoCalibrate: R, T left -> right, metres), plain data the rectifier and the pipeline's
report read."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.geometry.cameras import Camera

__all__ = ["CameraCalibration", "StereoCalibration"]


@dataclass(frozen=True, eq=False)
class CameraCalibration:
    """One camera's ``cv2.calibrateCamera`` result: K (3x3 px), dist (k1, k2, p1, p2, k3),
    rms reprojection error (px), per-view rms (px) and the board poses (rvecs, tvecs:
    board -> camera, metres)."""

    K: np.ndarray
    dist: np.ndarray
    rms: float
    per_view_rms: np.ndarray
    rvecs: tuple
    tvecs: tuple


@dataclass(frozen=True, eq=False)
class StereoCalibration:
    """The calibrated pair: both cameras, R and T (left camera -> right camera, T metres, as
    ``cv2.stereoCalibrate`` gives them), the stereo rms reprojection error (px), the image
    size (W, H), the views used (indices into the rendered views), how it was solved, the
    views dropped as outliers (found, but fitting worse than :data:`OUTLIER_VIEW_FACTOR` x
    the median view), the ChArUco views dropped for sharing fewer than
    :data:`CHARUCO_MIN_CORNERS` corners between the two images (or only collinear ones),
    and the corners each used view gave stereoCalibrate."""

    left: CameraCalibration
    right: CameraCalibration
    R: np.ndarray
    T: np.ndarray
    rms: float
    image_size: tuple[int, int]
    views: tuple[int, ...]
    mode: str
    flags: dict = field(default_factory=dict)
    rejected: tuple[int, ...] = ()
    too_few: tuple[int, ...] = ()
    points: tuple[int, ...] = ()

    @property
    def baseline(self) -> float:
        """|T|, metres."""
        return float(np.linalg.norm(self.T))

    def cameras(self) -> tuple[Camera, Camera]:
        """(left, right) as ``sim.geometry.Camera`` in the calibrated left camera's frame; fx and fy
        are averaged (the renderer's camera has one focal length)."""
        w, h = self.image_size
        out = []
        for cal, r, t, name in ((self.left, np.eye(3), np.zeros(3), "left"),
                                (self.right, self.R, self.T.ravel(), "right")):
            k = np.array(cal.K, dtype=np.float64)
            f = 0.5 * (k[0, 0] + k[1, 1])
            k = np.array([[f, 0, k[0, 2]], [0, f, k[1, 2]], [0, 0, 1]])
            out.append(Camera(k, w, h, R=r, t=t, dist=cal.dist, name=name))
        return out[0], out[1]

    def to_dict(self) -> dict:
        """JSON-able summary (matrices as lists)."""
        return {"mode": self.mode, "flags": dict(self.flags), "image_size": list(self.image_size),
                "views": list(self.views), "rejected_views": list(self.rejected),
                "too_few_corners_views": list(self.too_few),
                "stereo_points_per_view": list(self.points),
                "rms_stereo_px": self.rms,
                "rms_left_px": self.left.rms, "rms_right_px": self.right.rms,
                "K1": self.left.K.tolist(), "D1": self.left.dist.tolist(),
                "K2": self.right.K.tolist(), "D2": self.right.dist.tolist(),
                "R": self.R.tolist(), "T": self.T.ravel().tolist(), "baseline_m": self.baseline}
