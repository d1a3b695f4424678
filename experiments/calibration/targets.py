"""Calibration targets as rendered scenes.

The target (:class:`CheckerBoard`) is a textured plane: ``cols`` x ``rows`` inner corners of
``square`` metres, a white margin around the squares, placed at seeded poses in front of the
rig (:func:`board_poses`) and rendered with the projector off under ambient light, through
the sensor model (:func:`render_board_views`). The true corners of each pose are known
(:func:`true_corners`). The ChArUco target (:class:`CharucoTarget`, OpenCV's ``CharucoBoard``
texture) shares the plane, the poses and the renders. Frames: as
:mod:`experiments.calibration.calibrate`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from scenes.scene import Scene, SceneObject
from sim.geometry import Rig
from sim.sensor import SensorModel

__all__ = ["CheckerBoard", "CharucoTarget", "CALIBRATION_TARGETS", "CHARUCO_DICTIONARIES",
           "Target", "BoardPose", "board_poses", "board_scene", "render_board_views",
           "true_corners", "CALIBRATION_SENSOR"]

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
                       cache=True, optics="default", progress: bool = False
                       ) -> list[tuple[np.ndarray, np.ndarray]]:
    """[(left, right)] sensor images (uint8 DN, (H, W)) of the board at each pose, projector
    off; pose k's noise streams are seeded with (seed, k). ``optics``: the render's
    (:class:`sim.render.lens.Optics`, None = sharp; default the package default's).
    ``progress``: a tqdm bar of the poses on stderr."""
    from tqdm import tqdm

    from sim.render import RenderSettings, render_capture

    views = []
    poses = list(poses)
    bar = tqdm(total=len(poses), desc="board views", unit="pose", leave=False,
               disable=not progress)
    try:
        for k, pose in enumerate(poses):
            cap = render_capture(board_scene(board, pose), rig, None, n_frames=1,
                                 sensor=sensor, seed=(int(seed), k),
                                 settings=RenderSettings(spp=spp, optics=optics), cache=cache)
            views.append((cap.left[0], cap.right[0]))
            bar.update()
    finally:
        bar.close()
    return views
