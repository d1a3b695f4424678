"""A simulated calibration target, and calibrating a stereo rig from its renders with OpenCV.

The target (:class:`CheckerBoard`) is a textured plane: ``cols`` x ``rows`` inner corners of
``square`` metres, a white margin around the squares, placed at seeded poses in front of the
rig (:func:`board_poses`) and rendered with the projector off under ambient light, through
the sensor model (:func:`render_board_views`). The true corners of each pose are known
(:func:`true_corners`); :func:`detect_corners` finds them as a real pipeline does
(``cv2.findChessboardCorners`` + ``cv2.cornerSubPix``). The ChArUco target
(:class:`CharucoTarget`, OpenCV's ``CharucoBoard`` texture) shares the plane, the poses and
the renders; :func:`detect_charuco` finds its corners by id (``cv2.aruco.CharucoDetector``),
so a view may show part of it. :func:`calibrate_rig` runs
``cv2.calibrateCamera`` per camera and ``cv2.stereoCalibrate``, and
:func:`calibration_errors` compares the result with the rig's truth.

Frames (``docs/rig.md``): board frame = the OpenCV object frame, origin at inner corner 0
(ChArUco: at the outer corner of the first square, OpenCV's ChArUco frame), x
along a row of corners, y down the columns, z = 0 on the board (its normal -z faces the
cameras); a pose maps board to world, ``x_world = R @ x_board + t``. Pixels: OpenCV (pixel
centres at integers). Units: metres, px, degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from scenes.scene import Scene, SceneObject
from sim.geometry import Camera, Rig
from sim.sensor import SensorModel

__all__ = [
    "CheckerBoard",
    "CharucoTarget",
    "CALIBRATION_TARGETS",
    "CHARUCO_DICTIONARIES",
    "Target",
    "BoardPose",
    "CameraCalibration",
    "StereoCalibration",
    "board_poses",
    "board_scene",
    "render_board_views",
    "true_corners",
    "detect_corners",
    "charuco_detector",
    "detect_charuco",
    "calibrate_camera",
    "calibrate_rig",
    "calibration_errors",
    "CALIBRATION_SENSOR",
    "OUTLIER_VIEW_FACTOR",
    "CHARUCO_WINDOW",
    "CHARUCO_MIN_CORNERS",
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

    #: :func:`board_poses` keeps poses whose squares look at least this wide (px)
    min_square_px = 10.0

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
        return _plane_mesh(self.extent())


#: the predefined ArUco dictionaries a :class:`CharucoTarget` may use (``cv2.aruco`` names)
CHARUCO_DICTIONARIES = ("DICT_4X4_50", "DICT_4X4_100", "DICT_5X5_50", "DICT_5X5_100",
                        "DICT_6X6_50", "DICT_6X6_100")


@dataclass(frozen=True)
class CharucoTarget:
    """A ChArUco target (``cv2.aruco.CharucoBoard``): ``cols`` x ``rows`` inner corners, so
    (cols + 1) x (rows + 1) squares of ``square`` metres, an ArUco marker of ``marker`` x
    ``square`` in each light square (``dictionary``), inside a white ``margin`` (squares).

    Board frame: OpenCV's ChArUco frame, origin at the outer corner of the first square, x
    along a row, y down the columns, z = 0 on the board (normal -z faces the cameras); inner
    corner k (its ChArUco id) at ``getChessboardCorners()[k]``, so corner 0 is at
    (square, square). The markers' ids fix every corner, so a view may show part of the board.
    The texture is OpenCV's ``generateImage`` at ``texels_per_square`` texels per square,
    Gaussian-smoothed with a sigma of ``edge`` squares: an X junction stays point-symmetric
    about its corner (so do the markers' black borders nearest to it), which keeps the corners
    exact, as the checkerboard's tanh edges do. Albedo: ``dark`` and ``light``.
    ``min_square_px``: the smallest square (px) :func:`board_poses` accepts; below about
    18 px the 1.5-px marker bits of a 5 x 5 dictionary are lost and the corner window
    (:func:`detect_charuco`) holds too few pixels.
    """

    cols: int = 7
    rows: int = 5
    square: float = 0.075
    marker: float = 0.75
    dictionary: str = "DICT_5X5_100"
    margin: float = 1.0
    edge: float = 0.04
    dark: float = 0.10
    light: float = 0.95
    texels_per_square: int = 48
    min_square_px: float = 18.0

    def __post_init__(self):
        for name in ("cols", "rows"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 2:
                raise ValueError(f"CharucoTarget.{name} must be an integer >= 2 (inner "
                                 f"corners), got {v!r}")
        if self.dictionary not in CHARUCO_DICTIONARIES:
            raise ValueError(f"CharucoTarget.dictionary must be one of "
                             f"{', '.join(CHARUCO_DICTIONARIES)}, got {self.dictionary!r}")
        markers = ((self.cols + 1) * (self.rows + 1)) // 2
        size = int(self.dictionary.rsplit("_", 1)[1])
        if markers > size:
            raise ValueError(f"a {self.cols + 1} x {self.rows + 1}-square ChArUco board needs "
                             f"{markers} markers, {self.dictionary} has {size}; pass a larger "
                             "dictionary or fewer squares")
        if not (np.isfinite(self.square) and self.square > 0):
            raise ValueError(f"CharucoTarget.square must be > 0 metres, got {self.square!r}")
        if not 0.3 <= self.marker <= 0.9:
            raise ValueError(f"CharucoTarget.marker must be 0.3..0.9 of a square, got "
                             f"{self.marker!r}")
        if not (np.isfinite(self.margin) and self.margin >= 0.5):
            raise ValueError(f"CharucoTarget.margin must be >= 0.5 squares, got {self.margin!r}")
        if not 0 < self.edge < 0.25 * (1 - self.marker):
            raise ValueError(f"CharucoTarget.edge must be in (0, {0.25 * (1 - self.marker):g}) "
                             f"squares (a quarter of the gap around a marker), got {self.edge!r}")
        if not 0 <= self.dark < self.light <= 1:
            raise ValueError("CharucoTarget albedos need 0 <= dark < light <= 1, got "
                             f"{self.dark!r}, {self.light!r}")
        if not 16 <= self.texels_per_square <= 256:
            raise ValueError(f"CharucoTarget.texels_per_square must be in 16..256, got "
                             f"{self.texels_per_square!r}")
        if not (np.isfinite(self.min_square_px) and self.min_square_px > 0):
            raise ValueError(f"CharucoTarget.min_square_px must be > 0, got "
                             f"{self.min_square_px!r}")

    @property
    def pattern_size(self) -> tuple[int, int]:
        """(cols, rows): inner corners per row and per column."""
        return self.cols, self.rows

    def cv_board(self):
        """The ``cv2.aruco.CharucoBoard`` (squares, metres, the dictionary)."""
        import cv2

        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.cols + 1, self.rows + 1), float(self.square),
                                      float(self.marker * self.square), d)

    def object_points(self) -> np.ndarray:
        """(cols * rows, 3) float32 inner corners in the board frame (metres), row k = ChArUco
        id k (``getChessboardCorners``; row by row, corner 0 first)."""
        return np.asarray(self.cv_board().getChessboardCorners(), np.float32).reshape(-1, 3)

    def extent(self) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1): the plane's edges in the board frame, metres."""
        m = self.margin
        return (-m * self.square, (self.cols + 1 + m) * self.square,
                -m * self.square, (self.rows + 1 + m) * self.square)

    def texture(self) -> np.ndarray:
        """(h, w) float32 albedo of the plane (texel (i, j) covers the plane's
        [j/w, (j+1)/w] x [i/h, (i+1)/h], row 0 at the board's y0 edge)."""
        import cv2

        n = self.texels_per_square
        squares = self.cv_board().generateImage(((self.cols + 1) * n, (self.rows + 1) * n),
                                                marginSize=0, borderBits=1)
        pad = round(self.margin * n)
        img = np.pad(squares, pad, constant_values=255).astype(np.float32) / 255.0
        sigma = self.edge * n
        img = cv2.GaussianBlur(img, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
        return (self.dark + (self.light - self.dark) * img).astype(np.float32)

    def mesh(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(vertices (4, 3) board frame m, faces (2, 3), uv (4, 2)): the plane, normal -z."""
        return _plane_mesh(self.extent())


def _plane_mesh(extent) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, faces, uv) of the rectangle ``extent`` = (x0, x1, y0, y1) at z = 0."""
    x0, x1, y0, y1 = extent
    v = np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])
    faces = np.array([[0, 2, 1], [0, 3, 2]], dtype=np.int64)
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    return v, faces, uv


#: the calibration targets by name (``run_pipeline(target=...)``, ``--target``)
CALIBRATION_TARGETS = {"checkerboard": CheckerBoard, "charuco": CharucoTarget}

#: either calibration target
Target = CheckerBoard | CharucoTarget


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


def true_corners(rig: Rig, board: Target, pose: BoardPose) -> tuple[np.ndarray,
                                                                         np.ndarray]:
    """(left, right): (cols * rows, 2) float64 pixel positions of the inner corners, from
    ``Camera.project`` (distortion applied), in the order of ``board.object_points()``."""
    pts = pose.apply(board.object_points())
    return rig.left.project(pts), rig.right.project(pts)


def _fits(rig: Rig, board: Target, pose: BoardPose, margin_px: float,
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


def board_poses(rig: Rig, board: Target, n: int, *, seed: int = 0,
                distance: tuple[float, float] = (0.8, 1.6), tilt_deg: float = 35.0,
                roll_deg: float = 15.0, margin_px: float | None = None,
                min_square_px: float | None = None) -> list[BoardPose]:
    """``n`` seeded board poses in view of both cameras (``np.random.default_rng(seed)``).

    Each pose: the board centre on a ray of the left camera through a uniformly drawn pixel,
    at a depth drawn in ``distance`` (m, along the world z); turned about its x and y axes by
    up to ``tilt_deg`` and in its plane by up to ``roll_deg`` (uniform); kept only if every
    corner lies ``margin_px`` (default 4 % of the image width) inside both images, its
    squares look at least ``min_square_px`` wide (default the target's: 10 px for the
    checkerboard, smaller ones defeat ``cornerSubPix``, whose window must stay inside a
    square; 18 px for ChArUco) and the board faces both cameras within 60 degrees.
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
    if min_square_px is None:
        min_square_px = board.min_square_px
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


def board_scene(board: Target, pose: BoardPose, name: str = "checkerboard") -> Scene:
    """The board at ``pose`` as a one-object Scene (albedo 1 times the texture)."""
    v, faces, uv = board.mesh()
    obj = SceneObject("board", pose.apply(v), faces, albedo=1.0, uv=uv,
                      texture=board.texture())
    return Scene(name, (obj,))


def render_board_views(rig: Rig, board: Target, poses, *, seed: int = 0,
                       sensor: SensorModel = CALIBRATION_SENSOR, spp: int = 1,
                       cache=True, optics="default") -> list[tuple[np.ndarray, np.ndarray]]:
    """[(left, right)] sensor images (uint8 DN, (H, W)) of the board at each pose, projector
    off; pose k's noise streams are seeded with (seed, k). ``optics``: the render's
    (:class:`sim.render.lens.Optics`, None = sharp; default the package default's)."""
    from sim.render import RenderSettings, render_capture

    views = []
    for k, pose in enumerate(poses):
        cap = render_capture(board_scene(board, pose), rig, None, n_frames=1, sensor=sensor,
                             seed=(int(seed), k),
                             settings=RenderSettings(spp=spp, optics=optics), cache=cache)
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


def calibrate_rig(views, board: Target, *, mode: str = "fix-intrinsic",
                  min_views: int = 3, min_corners: int = CHARUCO_MIN_CORNERS
                  ) -> StereoCalibration:
    """Calibrate a stereo pair from board images.

    views: [(left, right)] images (uint8 or float in [0, 1]) of ``board``; the views where
    either camera misses the board are dropped. A :class:`CharucoTarget` may be seen in
    part: each camera is calibrated from all the corners it found (object points chosen by
    id), stereoCalibrate from the ids found in both images, and a view sharing fewer than
    ``min_corners`` of them (or only collinear ones) is dropped
    (``StereoCalibration.too_few``). mode: "fix-intrinsic" (default:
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
    # per used view: (left ids, left px, right ids, right px, ids in both)
    found, too_few = _detect_views(views, board, int(min_corners))
    used = sorted(found)
    if len(used) < max(3, int(min_views)):
        raise ValueError(f"the board was found in both images of only {len(used)} of "
                         f"{len(views)} views (at least {max(3, int(min_views))} needed"
                         + (f"; {len(too_few)} dropped with fewer than {int(min_corners)} "
                            "corners in both" if too_few else "")
                         + "); render more poses, or a larger board")
    allpts = board.object_points()

    def cameras(used):
        left = calibrate_camera([allpts[found[i][0]] for i in used],
                                [found[i][1] for i in used], (w, h))
        right = calibrate_camera([allpts[found[i][2]] for i in used],
                                 [found[i][3] for i in used], (w, h))
        return left, right

    left, right = cameras(used)
    # a view whose corners fit far worse than the others holds a failed corner: drop it
    worst = np.maximum(left.per_view_rms, right.per_view_rms)
    keep = worst <= OUTLIER_VIEW_FACTOR * np.median(worst)
    rejected = tuple(i for i, k in zip(used, keep, strict=True) if not k)
    if rejected and keep.sum() >= max(3, int(min_views)):
        used = [i for i, k in zip(used, keep, strict=True) if k]
        left, right = cameras(used)
    else:
        rejected = ()
    obj, left_pts, right_pts = [], [], []
    for i in used:
        ia, pa, ib, pb, both = found[i]
        obj.append(allpts[both])
        left_pts.append(pa[np.searchsorted(ia, both)])
        right_pts.append(pb[np.searchsorted(ib, both)])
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
                             tuple(used), mode, flags, rejected, tuple(too_few),
                             tuple(len(o) for o in obj))


def _detect_views(views, board: Target, min_corners: int) -> tuple[dict, list]:
    """({view: (left ids, left px, right ids, right px, ids in both)}, [ChArUco views dropped
    with too few shared corners]): the corners of each view found in both images (ids
    ascending; for the checkerboard all of them, 0 .. cols * rows - 1)."""
    found, too_few = {}, []
    if isinstance(board, CharucoTarget):
        det = charuco_detector(board)
        cv_board = board.cv_board()
        for i, (a, b) in enumerate(views):
            da, db = detect_charuco(a, board, det), detect_charuco(b, board, det)
            if da is None or db is None:
                continue
            both = np.intersect1d(da[0], db[0])
            if (len(both) < max(4, min_corners)
                    or cv_board.checkCharucoCornersCollinear(both.astype(np.int32))):
                too_few.append(i)
                continue
            found[i] = (*da, *db, both)
        return found, too_few
    ids = np.arange(board.cols * board.rows)
    for i, (a, b) in enumerate(views):
        ca, cb = detect_corners(a, board), detect_corners(b, board)
        if ca is not None and cb is not None:
            found[i] = (ids, ca, ids, cb, ids)
    return found, too_few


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
