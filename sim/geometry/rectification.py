"""Rectification of a calibrated pair (cv2.stereoRectify with CALIB_ZERO_DISPARITY,
initUndistortRectifyMap, remap) and triangulation with Q (cv2.reprojectImageTo3D): the rectified
left camera's frame, metres; disparity in rectified px."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.geometry.calibration import StereoCalibration
from sim.geometry.rig import Rig

__all__ = ["Rectification", "point_criteria", "rectify_pair", "stereo_parameters", "triangulate"]

_POINT_CRITERIA = None  # built on first use (needs cv2)


def point_criteria():
    global _POINT_CRITERIA
    if _POINT_CRITERIA is None:
        import cv2

        _POINT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    return _POINT_CRITERIA


def stereo_parameters(source) -> tuple:
    """(K1, D1, K2, D2, R, T, (W, H)) of a StereoCalibration or a Rig (its truth)."""
    if isinstance(source, StereoCalibration):
        return (source.left.K, source.left.dist, source.right.K, source.right.dist, source.R,
                source.T.reshape(3), source.image_size)
    if isinstance(source, Rig):
        return (source.left.K, source.left.distortion, source.right.K,
                source.right.distortion, source.R, source.T.reshape(3), source.left.size)
    raise ValueError(f"expected a StereoCalibration or a Rig, got {type(source).__name__}")


@dataclass(frozen=True, eq=False)
class Rectification:
    """A rectified pair (``cv2.stereoRectify`` with CALIB_ZERO_DISPARITY and ``alpha``).

    R1, R2 (3x3): raw camera -> rectified camera; P1, P2 (3x4): rectified projections; Q
    (4x4): (x, y, d, 1) -> rectified left frame, metres. K1, D1, K2, D2: the intrinsics the
    rectification undistorts with. maps: (map1x, map1y, map2x, map2y) float32 (H, W), the raw
    pixel each rectified pixel samples; valid_left / valid_right: bool (H, W), rectified
    pixels that sample inside the raw image.
    """

    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray
    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    image_size: tuple[int, int]
    alpha: float
    maps: tuple
    valid_left: np.ndarray
    valid_right: np.ndarray

    @property
    def focal(self) -> float:
        """Rectified focal length, px."""
        return float(self.P1[0, 0])

    @property
    def baseline(self) -> float:
        """Rectified baseline -P2[0, 3] / P2[0, 0], metres."""
        return float(-self.P2[0, 3] / self.P2[0, 0])

    def rectify_images(self, images, view: str) -> np.ndarray:
        """(H, W) or (T, H, W) raw images of ``view`` ('left' / 'right') -> float32 rectified
        images (bilinear, 0 outside the raw image), same leading shape."""
        import cv2

        mx, my = self.maps[:2] if view == "left" else self.maps[2:]
        a = np.asarray(images, dtype=np.float32)
        flat = a.reshape(-1, *a.shape[-2:])
        out = [cv2.remap(im, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=0) for im in flat]
        return np.stack(out).reshape(*a.shape[:-2], *mx.shape)

    def rectify_points(self, points, view: str) -> np.ndarray:
        """(N, 2) raw pixel coordinates of ``view`` -> (N, 2) rectified coordinates
        (``cv2.undistortPoints`` with R and P, iterated to 1e-14)."""
        import cv2

        k, d, r, p = ((self.K1, self.D1, self.R1, self.P1) if view == "left"
                      else (self.K2, self.D2, self.R2, self.P2))
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 1, 2)
        if len(pts) == 0:
            return np.zeros((0, 2))
        return cv2.undistortPoints(pts, k, d, R=r, P=p, criteria=point_criteria()).reshape(-1, 2)

    def calib(self, ndisp: int) -> dict:
        """Middlebury calib dict of the rectified pair (``sim.io.write_calib_txt``):
        doffs 0 (CALIB_ZERO_DISPARITY), baseline in mm."""
        w, h = self.image_size
        k = np.array(self.P1[:, :3], dtype=np.float64)
        return {"cam0": k, "cam1": np.array(self.P2[:, :3], dtype=np.float64), "doffs": 0.0,
                "baseline": self.baseline * 1000.0, "width": w, "height": h,
                "ndisp": int(ndisp), "isint": 0, "vmin": 0.0, "vmax": float(ndisp - 1)}


def rectify_pair(source, *, alpha: float = 0.0) -> Rectification:
    """Rectify the pair of ``source`` (a StereoCalibration, or a Rig for its true geometry).

    alpha: ``cv2.stereoRectify``'s free scaling, 0 (only valid pixels, zoomed) .. 1 (every
    raw pixel kept). The rectified images keep the raw size.
    """
    import cv2

    if not (np.isfinite(alpha) and 0 <= alpha <= 1):
        raise ValueError(f"alpha must be in [0, 1], got {alpha!r}")
    k1, d1, k2, d2, r, t, size = stereo_parameters(source)
    k1, k2 = (np.asarray(k, np.float64) for k in (k1, k2))
    d1, d2 = (np.asarray(d, np.float64).ravel() for d in (d1, d2))
    r1, r2, p1, p2, q, _, _ = cv2.stereoRectify(
        k1, d1, k2, d2, tuple(size), np.asarray(r, np.float64),
        np.asarray(t, np.float64).reshape(3, 1), flags=cv2.CALIB_ZERO_DISPARITY, alpha=alpha)
    maps = []
    valid = []
    w, h = size
    for k, d, rr, p in ((k1, d1, r1, p1), (k2, d2, r2, p2)):
        mx, my = cv2.initUndistortRectifyMap(k, d, rr, p, tuple(size), cv2.CV_32FC1)
        maps += [mx, my]
        valid.append((mx >= 0) & (mx <= w - 1) & (my >= 0) & (my <= h - 1))
    return Rectification(r1, r2, p1, p2, q, k1, d1, k2, d2, (int(w), int(h)), float(alpha),
                         tuple(maps), valid[0], valid[1])


def triangulate(disparity: np.ndarray, rect: Rectification) -> np.ndarray:
    """(H, W, 3) float32 points in the rectified left frame (metres) from a rectified
    disparity map, ``cv2.reprojectImageTo3D`` with Q; NaN where the disparity is NaN or <= 0."""
    import cv2

    d = np.asarray(disparity, dtype=np.float32)
    ok = np.isfinite(d) & (d > 0)
    pts = cv2.reprojectImageTo3D(np.where(ok, d, 1.0).astype(np.float32), rect.Q)
    pts[~ok] = np.nan
    return pts
