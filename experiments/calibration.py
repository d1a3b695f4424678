"""A simulated calibration target, and calibrating a stereo rig from its renders with OpenCV.

The target (:class:`CheckerBoard`) is a textured plane: ``cols`` x ``rows`` inner corners of
``square`` metres, a white margin around the squares, placed at seeded poses in front of the
rig (:func:`board_poses`) and rendered with the projector off under ambient light, through
the sensor model (:func:`render_board_views`). The true corners of each pose are known
(:func:`true_corners`); :func:`detect_corners` finds them as a real pipeline does
(``cv2.findChessboardCorners`` + ``cv2.cornerSubPix``); :func:`calibrate_rig` runs
``cv2.calibrateCamera`` per camera and ``cv2.stereoCalibrate``, and
:func:`calibration_errors` compares the result with the rig's truth.

Frames (``docs/rig.md``): board frame = the OpenCV object frame, origin at inner corner 0, x
along a row of corners, y down the columns, z = 0 on the board (its normal -z faces the
cameras); a pose maps board to world, ``x_world = R @ x_board + t``. Pixels: OpenCV (pixel
centres at integers). Units: metres, px, degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from scenes.scene import Scene, SceneObject
from sim.rig import Camera, Rig
from sim.sensor import SensorModel

__all__ = [
    "CheckerBoard",
    "BoardPose",
    "CameraCalibration",
    "StereoCalibration",
    "board_poses",
    "board_scene",
    "render_board_views",
    "true_corners",
    "detect_corners",
    "calibrate_camera",
    "calibrate_rig",
    "calibration_errors",
    "CALIBRATION_SENSOR",
    "OUTLIER_VIEW_FACTOR",
]

#: The sensor of the calibration renders: the default sensor under bright ambient light (a
#: white square at about 200 DN, a dark one at 20 DN), projector off.
CALIBRATION_SENSOR = replace(SensorModel(), ambient=220.0)


@dataclass(frozen=True)
class CheckerBoard:
    """A checkerboard target: ``cols`` x ``rows`` inner corners, ``square`` metres per square.

    The (cols + 1) x (rows + 1) squares sit inside a white ``margin`` (in squares). The
    square beyond inner corner 0 (outside the grid, diagonally) is dark, the one beyond the
    last corner light, which fixes the corner order (``cols + rows`` must be odd). Edges are
    smoothed over about ``edge`` squares (a tanh profile of sin(pi x) sin(pi y), whose zero
    lines are exactly the square edges), as a lens' blur would: the corners stay exact and
    one sample per pixel locates them. Albedo: ``dark`` and ``light``; the margin is light.
    """

    cols: int = 9
    rows: int = 6
    square: float = 0.06
    margin: float = 1.0
    edge: float = 0.04
    dark: float = 0.10
    light: float = 0.95
    texels_per_square: int = 48

    def __post_init__(self):
        for name in ("cols", "rows"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 3:
                raise ValueError(f"CheckerBoard.{name} must be an integer >= 3 (inner corners), "
                                 f"got {v!r}")
        if (self.cols + self.rows) % 2 == 0:
            raise ValueError(f"CheckerBoard cols + rows must be odd so that the corner order is "
                             f"unique (e.g. 9 x 6), got {self.cols} x {self.rows}")
        if not (np.isfinite(self.square) and self.square > 0):
            raise ValueError(f"CheckerBoard.square must be > 0 metres, got {self.square!r}")
        if not (np.isfinite(self.margin) and self.margin >= 0.5):
            raise ValueError(f"CheckerBoard.margin must be >= 0.5 squares, got {self.margin!r}")
        if not 0 < self.edge < 0.25:
            raise ValueError(f"CheckerBoard.edge must be in (0, 0.25) squares, got {self.edge!r}")
        if not 0 <= self.dark < self.light <= 1:
            raise ValueError("CheckerBoard albedos need 0 <= dark < light <= 1, got "
                             f"{self.dark!r}, {self.light!r}")
        if not 8 <= self.texels_per_square <= 256:
            raise ValueError(f"CheckerBoard.texels_per_square must be in 8..256, got "
                             f"{self.texels_per_square!r}")

    @property
    def pattern_size(self) -> tuple[int, int]:
        """(cols, rows): OpenCV's ``patternSize``."""
        return self.cols, self.rows

    def object_points(self) -> np.ndarray:
        """(cols * rows, 3) float32 inner corners in the board frame (metres), OpenCV order
        (row by row, corner 0 first)."""
        j, i = np.mgrid[0:self.rows, 0:self.cols]
        return np.stack([i.ravel() * self.square, j.ravel() * self.square,
                         np.zeros(i.size)], 1).astype(np.float32)

    def extent(self) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1): the plane's edges in the board frame, metres."""
        m = 1.0 + self.margin
        return (-m * self.square, (self.cols - 1 + m) * self.square,
                -m * self.square, (self.rows - 1 + m) * self.square)

    def texture(self) -> np.ndarray:
        """(h, w) float32 albedo of the plane (texel (i, j) covers the plane's
        [j/w, (j+1)/w] x [i/h, (i+1)/h], row 0 at the board's y0 edge)."""
        x0, x1, y0, y1 = self.extent()
        n = self.texels_per_square
        w, h = round((x1 - x0) / self.square * n), round((y1 - y0) / self.square * n)
        x = x0 / self.square + (np.arange(w) + 0.5) / w * (x1 - x0) / self.square
        y = y0 / self.square + (np.arange(h) + 0.5) / h * (y1 - y0) / self.square
        k = 1.0 / (math.pi * self.edge)
        # light where sin(pi x) sin(pi y) < 0: the square [-1, 0] x [-1, 0] beyond corner 0
        # (both sines negative) is dark
        g = np.tanh(k * np.sin(math.pi * x)[None, :] * np.sin(math.pi * y)[:, None])
        inside = (((x >= -1) & (x <= self.cols))[None, :]
                  & ((y >= -1) & (y <= self.rows))[:, None])
        f = np.where(inside, 0.5 - 0.5 * g, 1.0)
        return (self.dark + (self.light - self.dark) * f).astype(np.float32)

    def mesh(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(vertices (4, 3) board frame m, faces (2, 3), uv (4, 2)): the plane, normal -z."""
        x0, x1, y0, y1 = self.extent()
        v = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
        faces = np.array([[0, 2, 1], [0, 3, 2]], dtype=np.int64)
        uv = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
        return v, faces, uv


@dataclass(frozen=True, eq=False)
class BoardPose:
    """Board -> world pose: ``x_world = R @ x_board + t`` (metres)."""

    R: np.ndarray
    t: np.ndarray

    def apply(self, points) -> np.ndarray:
        """(N, 3) board-frame points -> world points, metres."""
        return np.asarray(points, dtype=np.float64) @ self.R.T + self.t


def _rotation(rx_deg: float, ry_deg: float, rz_deg: float) -> np.ndarray:
    """Rotation about z (in-plane), then y, then x, degrees (applied to board vectors)."""
    a, b, c = (math.radians(v) for v in (rx_deg, ry_deg, rz_deg))
    rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    rz = np.array([[math.cos(c), -math.sin(c), 0], [math.sin(c), math.cos(c), 0], [0, 0, 1]])
    return rx @ ry @ rz


def true_corners(rig: Rig, board: CheckerBoard, pose: BoardPose) -> tuple[np.ndarray,
                                                                         np.ndarray]:
    """(left, right): (cols * rows, 2) float64 pixel positions of the inner corners, from
    ``Camera.project`` (distortion applied), OpenCV order."""
    pts = pose.apply(board.object_points())
    return rig.left.project(pts), rig.right.project(pts)


def _fits(rig: Rig, board: CheckerBoard, pose: BoardPose, margin_px: float,
          max_tilt_deg: float, min_square_px: float) -> bool:
    """The whole board (margin included) in front of both cameras, every corner more than
    ``margin_px`` inside both images, neighbouring corners at least ``min_square_px`` apart,
    and the board turned less than ``max_tilt_deg`` from each camera's line of sight."""
    normal = pose.R @ np.array([0.0, 0.0, -1.0])
    centre = pose.apply(board.object_points().mean(0, keepdims=True))[0]
    v, _, _ = board.mesh()
    for cam in (rig.left, rig.right):
        to_cam = cam.center - centre
        cos = normal @ to_cam / np.linalg.norm(to_cam)
        if cos < math.cos(math.radians(max_tilt_deg)):
            return False
        if np.any(cam.world_to_camera(pose.apply(v))[:, 2] <= 0.05):
            return False
    for uv, cam in zip(true_corners(rig, board, pose), (rig.left, rig.right), strict=True):
        if not np.all(np.isfinite(uv)):
            return False
        if (uv[:, 0].min() < margin_px or uv[:, 1].min() < margin_px
                or uv[:, 0].max() > cam.width - 1 - margin_px
                or uv[:, 1].max() > cam.height - 1 - margin_px):
            return False
        grid = uv.reshape(board.rows, board.cols, 2)
        if min(np.linalg.norm(np.diff(grid, axis=0), axis=2).min(),
               np.linalg.norm(np.diff(grid, axis=1), axis=2).min()) < min_square_px:
            return False
    return True


def board_poses(rig: Rig, board: CheckerBoard, n: int, *, seed: int = 0,
                distance: tuple[float, float] = (0.8, 1.6), tilt_deg: float = 35.0,
                roll_deg: float = 15.0, margin_px: float | None = None,
                min_square_px: float = 10.0) -> list[BoardPose]:
    """``n`` seeded board poses in view of both cameras (``np.random.default_rng(seed)``).

    Each pose: the board centre on a ray of the left camera through a uniformly drawn pixel,
    at a depth drawn in ``distance`` (m, along the world z); turned about its x and y axes by
    up to ``tilt_deg`` and in its plane by up to ``roll_deg`` (uniform); kept only if every
    corner lies ``margin_px`` (default 4 % of the image width) inside both images, its
    squares look at least ``min_square_px`` wide (smaller ones defeat ``cornerSubPix``: its
    window must stay inside a square) and the board faces both cameras within 60 degrees.
    Raises ValueError when 200 * n draws do not
    give n poses (the board does not fit: a smaller board or a larger distance).
    """
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"the number of board poses must be an integer >= 1, got {n!r}")
    near, far = (float(v) for v in distance)
    if not 0 < near <= far:
        raise ValueError(f"distance must be (near, far) metres with 0 < near <= far, got "
                         f"{distance!r}")
    rng = np.random.default_rng(seed)
    margin = 0.04 * rig.left.width if margin_px is None else float(margin_px)
    centre_b = board.object_points().mean(0).astype(np.float64)
    poses: list[BoardPose] = []
    for _ in range(200 * int(n)):
        x = rng.uniform(0, rig.left.width - 1)
        y = rng.uniform(0, rig.left.height - 1)
        z = rng.uniform(near, far)
        r = _rotation(rng.uniform(-tilt_deg, tilt_deg), rng.uniform(-tilt_deg, tilt_deg),
                      rng.uniform(-roll_deg, roll_deg))
        d = rig.left.ray_directions(np.array([x]), np.array([y]))[0]
        target = rig.left.center + d * (z - rig.left.center[2]) / d[2]
        pose = BoardPose(r, target - r @ centre_b)
        if _fits(rig, board, pose, margin, 60.0, float(min_square_px)):
            poses.append(pose)
            if len(poses) == n:
                return poses
    raise ValueError(f"only {len(poses)} of {n} board poses fit in both images after "
                     f"{200 * n} draws (with squares of at least {min_square_px:g} px); pass "
                     f"another board (square {board.square} m) or distance than {distance}, "
                     "or a larger scale")


def board_scene(board: CheckerBoard, pose: BoardPose, name: str = "checkerboard") -> Scene:
    """The board at ``pose`` as a one-object Scene (albedo 1 times the texture)."""
    v, faces, uv = board.mesh()
    obj = SceneObject("board", pose.apply(v), faces, albedo=1.0, uv=uv,
                      texture=board.texture())
    return Scene(name, (obj,))


def render_board_views(rig: Rig, board: CheckerBoard, poses, *, seed: int = 0,
                       sensor: SensorModel = CALIBRATION_SENSOR, spp: int = 1,
                       cache=True) -> list[tuple[np.ndarray, np.ndarray]]:
    """[(left, right)] sensor images (uint8 DN, (H, W)) of the board at each pose, projector
    off; pose k's noise streams are seeded with (seed, k)."""
    from sim.render import RenderSettings, render_capture

    views = []
    for k, pose in enumerate(poses):
        cap = render_capture(board_scene(board, pose), rig, None, n_frames=1, sensor=sensor,
                             seed=(int(seed), k), settings=RenderSettings(spp=spp),
                             cache=cache)
        views.append((cap.left[0], cap.right[0]))
    return views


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
    size (W, H), the views used (indices into the rendered views), how it was solved, and
    the views dropped as outliers (found, but fitting worse than
    :data:`OUTLIER_VIEW_FACTOR` x the median view)."""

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

    @property
    def baseline(self) -> float:
        """|T|, metres."""
        return float(np.linalg.norm(self.T))

    def cameras(self) -> tuple[Camera, Camera]:
        """(left, right) as ``sim.rig.Camera`` in the calibrated left camera's frame; fx and fy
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
                "rms_stereo_px": self.rms,
                "rms_left_px": self.left.rms, "rms_right_px": self.right.rms,
                "K1": self.left.K.tolist(), "D1": self.left.dist.tolist(),
                "K2": self.right.K.tolist(), "D2": self.right.dist.tolist(),
                "R": self.R.tolist(), "T": self.T.ravel().tolist(), "baseline_m": self.baseline}


#: a view whose per-view rms (the worse camera's) exceeds this times the median is dropped
OUTLIER_VIEW_FACTOR = 3.0

#: calibrateCamera's model: one focal length (fx / fy fixed at 1) and k1, k2, p1, p2 (k3 = 0)
_CAMERA_FLAGS = ("CALIB_FIX_ASPECT_RATIO", "CALIB_FIX_K3")


def _flag_value(names) -> int:
    import cv2

    value = 0
    for name in names:
        value |= getattr(cv2, name)
    return value


def calibrate_camera(object_points, image_points, image_size) -> CameraCalibration:
    """``cv2.calibrateCamera`` of one camera from matching lists of (N, 3) board points and
    (N, 2) pixel corners, with fx = fy and k1, k2, p1, p2 free (k3 = 0)."""
    import cv2

    obj = [np.asarray(o, np.float32).reshape(-1, 1, 3) for o in object_points]
    img = [np.asarray(p, np.float32).reshape(-1, 1, 2) for p in image_points]
    if len(obj) < 3:
        raise ValueError(f"calibrating a camera needs corners in at least 3 views, got "
                         f"{len(obj)}; render more board poses")
    w, h = image_size
    k0 = np.array([[1.0, 0, (w - 1) / 2], [0, 1.0, (h - 1) / 2], [0, 0, 1]])
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    out = cv2.calibrateCameraExtended(obj, img, (w, h), k0, np.zeros(5),
                                      flags=_flag_value(_CAMERA_FLAGS), criteria=crit)
    rms, k, dist, rvecs, tvecs = out[:5]
    per_view = np.asarray(out[7], dtype=np.float64).ravel()
    return CameraCalibration(np.asarray(k, np.float64), np.asarray(dist, np.float64).ravel(),
                             float(rms), per_view, tuple(rvecs), tuple(tvecs))


def calibrate_rig(views, board: CheckerBoard, *, mode: str = "fix-intrinsic",
                  min_views: int = 3) -> StereoCalibration:
    """Calibrate a stereo pair from board images.

    views: [(left, right)] images (uint8 or float in [0, 1]) of ``board``; the views where
    either camera misses the board are dropped. mode: "fix-intrinsic" (default:
    ``calibrateCamera`` per camera, then ``stereoCalibrate`` with CALIB_FIX_INTRINSIC for R
    and T) or "joint" (``stereoCalibrate`` refines intrinsics, distortion, R and T together,
    starting from the per-camera results). A view whose corners fit more than
    :data:`OUTLIER_VIEW_FACTOR` times worse than the median view (the per-view rms of
    ``calibrateCamera``, the worse camera's) is dropped once, and the cameras calibrated
    again without it (``StereoCalibration.rejected``). Raises ValueError with fewer than
    ``min_views`` usable views.
    """
    import cv2

    if mode not in ("fix-intrinsic", "joint"):
        raise ValueError(f"calibration mode must be 'fix-intrinsic' or 'joint', got {mode!r}")
    views = list(views)
    if not views:
        raise ValueError("no calibration views; render at least 3 board poses")
    h, w = np.asarray(views[0][0]).shape[:2]
    used, left_pts, right_pts = [], [], []
    for i, (a, b) in enumerate(views):
        ca, cb = detect_corners(a, board), detect_corners(b, board)
        if ca is not None and cb is not None:
            used.append(i)
            left_pts.append(ca)
            right_pts.append(cb)
    if len(used) < max(3, int(min_views)):
        raise ValueError(f"the board was found in both images of only {len(used)} of "
                         f"{len(views)} views (at least {max(3, int(min_views))} needed); "
                         "render more poses, or a larger board")
    obj = [board.object_points()] * len(used)
    left = calibrate_camera(obj, left_pts, (w, h))
    right = calibrate_camera(obj, right_pts, (w, h))
    # a view whose corners fit far worse than the others holds a failed corner: drop it
    worst = np.maximum(left.per_view_rms, right.per_view_rms)
    keep = worst <= OUTLIER_VIEW_FACTOR * np.median(worst)
    rejected = tuple(i for i, k in zip(used, keep, strict=True) if not k)
    if rejected and keep.sum() >= max(3, int(min_views)):
        used = [i for i, k in zip(used, keep, strict=True) if k]
        left_pts = [p for p, k in zip(left_pts, keep, strict=True) if k]
        right_pts = [p for p, k in zip(right_pts, keep, strict=True) if k]
        obj = obj[:len(used)]
        left = calibrate_camera(obj, left_pts, (w, h))
        right = calibrate_camera(obj, right_pts, (w, h))
    else:
        rejected = ()
    names = ["CALIB_FIX_INTRINSIC"] if mode == "fix-intrinsic" else [
        "CALIB_USE_INTRINSIC_GUESS", *_CAMERA_FLAGS]
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    rms, k1, d1, k2, d2, r, t, _, _ = cv2.stereoCalibrate(
        [o.reshape(-1, 1, 3) for o in obj],
        [p.astype(np.float32).reshape(-1, 1, 2) for p in left_pts],
        [p.astype(np.float32).reshape(-1, 1, 2) for p in right_pts],
        left.K.copy(), left.dist.copy(), right.K.copy(), right.dist.copy(), (w, h),
        flags=_flag_value(names), criteria=crit)
    if mode == "joint":
        left = replace(left, K=np.asarray(k1, np.float64), dist=np.asarray(d1).ravel())
        right = replace(right, K=np.asarray(k2, np.float64), dist=np.asarray(d2).ravel())
    flags = {"calibrateCamera": list(_CAMERA_FLAGS), "stereoCalibrate": names}
    return StereoCalibration(left, right, np.asarray(r, np.float64),
                             np.asarray(t, np.float64).ravel(), float(rms), (int(w), int(h)),
                             tuple(used), mode, flags, rejected)


def _rotation_angle_deg(r: np.ndarray) -> float:
    """Angle of a rotation matrix, degrees."""
    return math.degrees(math.acos(float(np.clip((np.trace(r) - 1) / 2, -1, 1))))


def padded_distortion(coefficients) -> np.ndarray:
    """OpenCV distortion coefficients as a float64 vector of at least 5 (k1, k2, p1, p2, k3,
    then any rational / thin-prism / tilt terms): a 4-vector gets k3 = 0."""
    d = np.asarray(coefficients, dtype=np.float64).ravel()
    return np.concatenate([d, np.zeros(max(0, 5 - d.size))])


def calibration_errors(calib: StereoCalibration, rig: Rig) -> dict:
    """The calibration against the rig's truth (estimate - truth unless said otherwise).

    Per camera (``left``, ``right``): focal length (px and %, the mean of fx and fy),
    principal point (px, and its distance), each distortion coefficient k1, k2, p1, p2, k3,
    and ``distortion_shift_px``: the largest distance over the image between where the
    estimated and the true distortion put a point (same undistorted ray). Pair: baseline (m
    and %), rotation error (degrees, angle of R_est R_true^T, and its x/y/z components:
    the yaw about y shifts disparity, pitch/roll tilt rows), direction of T (degrees).
    """
    import cv2

    out = {}
    for name, cal, cam in (("left", calib.left, rig.left), ("right", calib.right, rig.right)):
        f_est = 0.5 * (cal.K[0, 0] + cal.K[1, 1])
        dist_true = padded_distortion(cam.distortion)
        dist_est = padded_distortion(cal.dist)
        # the largest shift the distortion error causes, over a grid of the image
        ys, xs = np.mgrid[0:cam.height:8, 0:cam.width:8].astype(np.float64)
        xn, yn = cam.normalized(xs.ravel(), ys.ravel())
        rays = np.stack([xn, yn, np.ones_like(xn)], 1).reshape(-1, 1, 3)
        a, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), cam.K, dist_true)
        b, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), cam.K, dist_est)
        out[name] = {
            "focal_px": {"true": cam.f, "estimated": f_est, "error": f_est - cam.f},
            "focal_error_percent": 100 * (f_est - cam.f) / cam.f,
            "fx_fy_px": [float(cal.K[0, 0]), float(cal.K[1, 1])],
            "principal_point_px": {"true": [cam.cx, cam.cy],
                                   "estimated": [float(cal.K[0, 2]), float(cal.K[1, 2])],
                                   "error": [float(cal.K[0, 2]) - cam.cx,
                                             float(cal.K[1, 2]) - cam.cy]},
            "principal_point_error_px": math.hypot(cal.K[0, 2] - cam.cx, cal.K[1, 2] - cam.cy),
            "distortion": {k: {"true": float(t), "estimated": float(e), "error": float(e - t)}
                           for k, t, e in zip(("k1", "k2", "p1", "p2", "k3"), dist_true[:5],
                                              dist_est[:5], strict=True)},
            "distortion_shift_px": float(np.linalg.norm(a - b, axis=-1).max()),
            "rms_px": cal.rms,
        }
    b_true, b_est = rig.baseline, calib.baseline
    dr = calib.R @ rig.R.T
    rvec = cv2.Rodrigues(dr)[0].ravel()
    t_true = rig.T / np.linalg.norm(rig.T)
    t_est = calib.T / np.linalg.norm(calib.T)
    out["baseline_m"] = {"true": b_true, "estimated": b_est, "error": b_est - b_true}
    out["baseline_error_percent"] = 100 * (b_est - b_true) / b_true
    out["rotation_error_deg"] = _rotation_angle_deg(dr)
    out["rotation_error_xyz_deg"] = [math.degrees(v) for v in rvec]
    out["translation_direction_error_deg"] = math.degrees(
        math.acos(float(np.clip(t_true @ t_est, -1, 1))))
    out["rms_stereo_px"] = calib.rms
    return out
