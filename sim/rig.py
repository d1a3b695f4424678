"""The calibrated rig: two OpenCV pinhole cameras and a centred pinhole projector.

World frame = the rig frame: the left camera's OpenCV frame (x right, y down, z forward),
metres, for every rig whose left camera is not turned (``Rig.default``); a verged rig
(``Rig.verged_default``) turns each camera about its own vertical, and the world stays the
frame of the unturned left camera (origin at its centre, x along the baseline). Poses are
world -> device: ``x_dev = R @ x_world + t``. Pixel coordinates follow OpenCV: the centre of
pixel (column i, row j) is at (i, j); pixel i spans [i - 0.5, i + 0.5).

``Rig.default()`` (the numbers of ``docs/rig.md``)::

    cameras    640 x 480, fx = fy = 600 px, cx = 319.5, cy = 239.5, no distortion, rectified
    baseline   B = 0.10 m (right camera at x = +0.10), doffs = 0
    projector  1024 x 768, focal 960 px, at x = +0.05 (on the baseline), same orientation
    range      1.0 .. 3.0 m -> disparity d = f B / Z = 60 / Z px: 60 .. 20 px, ndisp = 64
    stripes    4 projector px = 2.5 camera px at every depth; SNB(2, 7) period 42 stripes =
               105 camera px > 64 (the period is longer than the search range)

``Rig.default(scale=s)`` scales every resolution and focal length by ``s`` (and ndisp), so the
stripe width in camera pixels and all angles stay the same.

``Rig.verged_default()`` is the unrectified rig of the calibration pipeline (cameras toed in
by 2 degrees each, barrel distortion, off-centre principal points, focal lengths 600 and
603 px); ``Rig.from_opencv_yaml(path)`` reads a rig file (``docs/rig.md``, "Rig files").
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sim.formats import atomic_write_text, write_calib_txt

__all__ = [
    "Camera",
    "Projector",
    "Rig",
    "RigFileError",
    "depth_to_disparity",
    "disparity_to_depth",
    "yaw_rotation",
]


def _mat(value, shape, what) -> np.ndarray:
    a = np.array(value, dtype=np.float64)
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be a finite array of shape {shape}, got {np.shape(value)}")
    a.setflags(write=False)
    return a


def _rotation(value, what) -> np.ndarray:
    r = _mat(value, (3, 3), what)
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
        raise ValueError(f"{what} must be a rotation matrix (orthonormal, det +1)")
    return r


def _size(value, what) -> int:
    if isinstance(value, bool) or int(value) != value or int(value) < 2:
        raise ValueError(f"{what} must be an integer >= 2, got {value!r}")
    return int(value)


def yaw_rotation(angle_deg: float) -> np.ndarray:
    """World -> camera rotation (3x3) of a camera turned by ``angle_deg`` degrees about its
    vertical (y) axis, positive towards +x: its optical axis is (sin a, 0, cos a) in the world."""
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def depth_to_disparity(z, focal: float, baseline: float, doffs: float = 0.0) -> np.ndarray:
    """Disparity ``d = focal * baseline / z - doffs`` in px (float64); inf where z is not > 0.

    ``z`` is camera-z depth in metres, ``baseline`` in metres, ``focal`` and ``doffs`` in px.
    """
    z = np.asarray(z, dtype=np.float64)
    ok = np.isfinite(z) & (z > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ok, focal * baseline / np.where(ok, z, 1.0) - doffs, np.inf)


def disparity_to_depth(d, focal: float, baseline: float, doffs: float = 0.0) -> np.ndarray:
    """Camera-z depth ``Z = focal * baseline / (d + doffs)`` in metres; inf where d + doffs <= 0.

    NaN or inf disparities give inf.
    """
    d = np.asarray(d, dtype=np.float64) + doffs
    ok = np.isfinite(d) & (d > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ok, focal * baseline / np.where(ok, d, 1.0), np.inf)


@dataclass(frozen=True, eq=False)
class Camera:
    """OpenCV pinhole camera.

    K: 3x3 intrinsics with fx == fy (Mitsuba's perspective sensor has one focal length).
    width, height: image size in px. R, t: world -> camera. dist: OpenCV distortion
    coefficients (k1, k2, p1, p2[, k3...]) or None for none.
    """

    K: np.ndarray
    width: int
    height: int
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))
    dist: np.ndarray | None = None
    name: str = "camera"

    def __post_init__(self):
        k = _mat(self.K, (3, 3), f"{self.name}.K")
        if not math.isclose(k[0, 0], k[1, 1], rel_tol=1e-9) or k[0, 0] <= 0:
            raise ValueError(f"{self.name}.K needs fx == fy > 0 (Mitsuba's perspective camera "
                             f"has one focal length), got fx={k[0, 0]}, fy={k[1, 1]}")
        if k[0, 1] != 0 or k[1, 0] != 0 or k[2, 0] != 0 or k[2, 1] != 0 or k[2, 2] != 1:
            raise ValueError(f"{self.name}.K must be [[f, 0, cx], [0, f, cy], [0, 0, 1]]")
        object.__setattr__(self, "K", k)
        object.__setattr__(self, "width", _size(self.width, f"{self.name}.width"))
        object.__setattr__(self, "height", _size(self.height, f"{self.name}.height"))
        object.__setattr__(self, "R", _rotation(self.R, f"{self.name}.R"))
        object.__setattr__(self, "t", _mat(self.t, (3,), f"{self.name}.t"))
        if self.dist is not None:
            d = np.array(self.dist, dtype=np.float64).ravel()
            if d.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(d)):
                raise ValueError(f"{self.name}.dist must hold 4, 5, 8, 12 or 14 OpenCV "
                                 f"distortion coefficients, got {d.size}")
            d.setflags(write=False)
            object.__setattr__(self, "dist", None if not d.any() else d)

    @property
    def f(self) -> float:
        """Focal length in px."""
        return float(self.K[0, 0])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in px, OpenCV's order."""
        return self.width, self.height

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width), numpy's order."""
        return self.height, self.width

    @property
    def center(self) -> np.ndarray:
        """Camera centre in world coordinates, metres."""
        return -self.R.T @ self.t

    @property
    def distortion(self) -> np.ndarray:
        """OpenCV distortion vector (5 zeros when there is none)."""
        return np.zeros(5) if self.dist is None else np.array(self.dist)

    def world_to_camera(self, points) -> np.ndarray:
        """(..., 3) world points -> (..., 3) camera-frame points."""
        p = np.asarray(points, dtype=np.float64)
        return p @ self.R.T + self.t

    def project(self, points) -> np.ndarray:
        """(..., 3) world points -> (..., 2) pixel coordinates (x, y), distortion applied.

        Points at or behind the camera give NaN.
        """
        pc = self.world_to_camera(points)
        z = pc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = np.where(z > 0, pc[..., 0] / z, np.nan)
            yn = np.where(z > 0, pc[..., 1] / z, np.nan)
        if self.dist is not None:
            import cv2

            pts = np.stack([xn, yn, np.ones_like(xn)], -1).reshape(-1, 1, 3)
            uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), self.K, self.dist)
            return uv.reshape(*xn.shape, 2)
        return np.stack([self.f * xn + self.cx, self.f * yn + self.cy], -1)

    def normalized(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates -> undistorted normalised coordinates (x/z, y/z)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if self.dist is None:
            return (x - self.cx) / self.f, (y - self.cy) / self.f
        import cv2

        pts = np.stack(np.broadcast_arrays(x, y), -1).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
        if hasattr(cv2, "undistortPointsIter"):  # OpenCV 4
            n = cv2.undistortPointsIter(pts, self.K, self.dist, None, None, crit)
        else:
            n = cv2.undistortPoints(pts, self.K, self.dist, R=None, P=None, criteria=crit)
        n = n.reshape(*np.broadcast(x, y).shape, 2)
        return n[..., 0], n[..., 1]

    def ray_directions(self, x, y) -> np.ndarray:
        """Unit world-frame directions (..., 3) of the rays through pixel coordinates (x, y)."""
        xn, yn = self.normalized(x, y)
        d = np.stack(np.broadcast_arrays(xn, yn, np.ones_like(xn)), -1) @ self.R
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def backproject(self, x, y, z) -> np.ndarray:
        """World points (..., 3) at camera-z depth ``z`` (m) along pixels (x, y)."""
        xn, yn = self.normalized(x, y)
        z = np.asarray(z, dtype=np.float64)
        pc = np.stack(np.broadcast_arrays(xn * z, yn * z, z), -1)
        return (pc - self.t) @ self.R

    def to_dict(self) -> dict:
        return {"name": self.name, "K": self.K.tolist(), "width": self.width,
                "height": self.height, "R": self.R.tolist(), "t": self.t.tolist(),
                "dist": None if self.dist is None else self.dist.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> Camera:
        return cls(K=d["K"], width=d["width"], height=d["height"], R=d["R"], t=d["t"],
                   dist=d.get("dist"), name=d.get("name", "camera"))


@dataclass(frozen=True, eq=False)
class Projector:
    """Centred pinhole projector (Mitsuba's ``projector`` emitter has no principal offset).

    width, height: pattern resolution in projector px. focal: px (fx == fy). R, t: world ->
    projector (same axis convention as the cameras). brightness: Mitsuba's ``scale``: a white
    pattern pixel gives radiance ``albedo * brightness * cos_s / (z_p**2 * cos_e)`` on a
    diffuse surface (z_p = depth along the projector axis, m).
    """

    width: int = 1024
    height: int = 768
    focal: float = 960.0
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.array([-0.05, 0.0, 0.0]))
    brightness: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "width", _size(self.width, "projector.width"))
        object.__setattr__(self, "height", _size(self.height, "projector.height"))
        if not (np.isfinite(self.focal) and self.focal > 0):
            raise ValueError(f"projector.focal must be > 0 px, got {self.focal!r}")
        if not (np.isfinite(self.brightness) and self.brightness >= 0):
            raise ValueError(f"projector.brightness must be >= 0, got {self.brightness!r}")
        object.__setattr__(self, "focal", float(self.focal))
        object.__setattr__(self, "brightness", float(self.brightness))
        object.__setattr__(self, "R", _rotation(self.R, "projector.R"))
        object.__setattr__(self, "t", _mat(self.t, (3,), "projector.t"))

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsics, principal point at the image centre ((W-1)/2, (H-1)/2)."""
        return np.array([[self.focal, 0, (self.width - 1) / 2],
                         [0, self.focal, (self.height - 1) / 2], [0, 0, 1.0]])

    @property
    def center(self) -> np.ndarray:
        return -self.R.T @ self.t

    @property
    def fov_x(self) -> float:
        """Horizontal field of view in degrees (Mitsuba's ``fov`` with ``fov_axis='x'``)."""
        return math.degrees(2 * math.atan(self.width / (2 * self.focal)))

    def project(self, points) -> np.ndarray:
        """(..., 3) world points -> (..., 2) projector (column, row), OpenCV convention.

        The pattern pixel that lights a point is ``floor(column + 0.5), floor(row + 0.5)``;
        points behind the projector give NaN.
        """
        pc = np.asarray(points, dtype=np.float64) @ self.R.T + self.t
        z = pc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            col = np.where(z > 0, self.focal * pc[..., 0] / z + (self.width - 1) / 2, np.nan)
            row = np.where(z > 0, self.focal * pc[..., 1] / z + (self.height - 1) / 2, np.nan)
        return np.stack([col, row], -1)

    def to_dict(self) -> dict:
        return {"width": self.width, "height": self.height, "focal": self.focal,
                "R": self.R.tolist(), "t": self.t.tolist(), "brightness": self.brightness}

    @classmethod
    def from_dict(cls, d: dict) -> Projector:
        return cls(width=d["width"], height=d["height"], focal=d["focal"], R=d["R"], t=d["t"],
                   brightness=d.get("brightness", 1.0))


@dataclass(frozen=True, eq=False)
class Rig:
    """Left and right camera plus projector; the left camera defines the world frame.

    ndisp: disparity search range d = 0 .. ndisp-1 written to ``calib.txt``.
    working_range: (near, far) depth in metres the rig is designed for.
    """

    left: Camera
    right: Camera
    projector: Projector
    ndisp: int = 64
    working_range: tuple[float, float] = (1.0, 3.0)

    def __post_init__(self):
        if not isinstance(self.left, Camera) or not isinstance(self.right, Camera):
            raise ValueError("Rig.left and Rig.right must be sim.rig.Camera objects")
        if not isinstance(self.projector, Projector):
            raise ValueError("Rig.projector must be a sim.rig.Projector")
        object.__setattr__(self, "ndisp", _size(self.ndisp, "Rig.ndisp"))
        near, far = (float(v) for v in self.working_range)
        if not 0 < near < far:
            raise ValueError(f"Rig.working_range must be (near, far) with 0 < near < far, got "
                             f"{self.working_range!r}")
        object.__setattr__(self, "working_range", (near, far))

    @classmethod
    def default(cls, scale: float = 1.0, *, baseline: float = 0.10,
                projector_offset=(0.0, 0.0, 0.0), projector_roll_deg: float = 0.0,
                brightness: float = 1.0, ndisp: int | None = None) -> Rig:
        """The contract's rig (see the module docstring), optionally scaled or modified.

        scale: multiplies every resolution and focal length (0.25 -> 160 x 120 cameras,
        256 x 192 projector); ndisp scales with it unless given. baseline: metres, right camera
        at (+baseline, 0, 0). projector_offset: (dx, dy, dz) metres added to the projector's
        position (baseline / 2, 0, 0); (0, -0.08, 0) puts it 8 cm above the baseline.
        projector_roll_deg: turns the projector about its optical axis (degrees, from +x
        towards +y: positive turns its stripes clockwise as the cameras see them).
        """
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"scale must be > 0, got {scale!r}")
        if not (np.isfinite(baseline) and baseline > 0):
            raise ValueError(f"baseline must be > 0 metres, got {baseline!r}")
        off = np.array(projector_offset, dtype=np.float64)
        if off.shape != (3,) or not np.all(np.isfinite(off)):
            raise ValueError(f"projector_offset must be (dx, dy, dz) in metres, got "
                             f"{projector_offset!r}")
        w, h = round(640 * scale), round(480 * scale)
        wp, hp = round(1024 * scale), round(768 * scale)
        if min(w, h, wp, hp) < 8:
            raise ValueError(f"scale {scale} gives images smaller than 8 px; pass scale >= "
                             f"{8 / 480:.3f}")
        f = 600.0 * scale
        k = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]])
        left = Camera(k, w, h, name="left")
        right = Camera(k, w, h, t=np.array([-baseline, 0.0, 0.0]), name="right")
        if not np.isfinite(projector_roll_deg):
            raise ValueError(f"projector_roll_deg must be a finite angle in degrees, got "
                             f"{projector_roll_deg!r}")
        pos = np.array([baseline / 2, 0.0, 0.0]) + off
        if projector_roll_deg == 0:
            proj = Projector(wp, hp, 960.0 * scale, t=-pos, brightness=brightness)
        else:
            a = math.radians(projector_roll_deg)
            # world -> projector: the projector's x axis is the world's turned by +a about z
            r = np.array([[math.cos(a), math.sin(a), 0.0], [-math.sin(a), math.cos(a), 0.0],
                          [0.0, 0.0, 1.0]])
            proj = Projector(wp, hp, 960.0 * scale, R=r, t=-r @ pos, brightness=brightness)
        if ndisp is None:
            ndisp = max(2, math.ceil(64 * scale))
        return cls(left, right, proj, ndisp=ndisp)

    @classmethod
    def verged_default(cls, scale: float = 1.0, *, verge_deg: float = 4.0,
                       baseline: float = 0.10, distortion: bool = True,
                       projector_offset=(0.0, 0.0, 0.0), ndisp: int | None = None) -> Rig:
        """The unrectified rig of the calibration pipeline (``docs/rig.md``, "Rig files").

        Cameras of ``Rig.default(scale)``'s size, each toed in by ``verge_deg / 2`` degrees
        about its own vertical (the optical axes cross 1.43 m ahead for 4 degrees and
        0.1 m), left centre at the origin, right at (+baseline, 0, 0). At scale 1: left f =
        600 px, principal point (317.5, 241.0), distortion (k1, k2, p1, p2, k3) = (-0.15,
        0.03, 0.0005, -0.0003, 0); right f = 603 px, (322.0, 237.5), (-0.12, 0.02, -0.0004,
        0.0002, 0); focal lengths and principal-point offsets scale with ``scale``, the
        distortion coefficients (of normalised coordinates) do not. ``distortion=False``
        drops them. The projector is ``Rig.default``'s (midway, axes of the world).
        """
        base = cls.default(scale, baseline=baseline, projector_offset=projector_offset,
                           ndisp=ndisp)
        if not (np.isfinite(verge_deg) and -30 <= verge_deg <= 30):
            raise ValueError(f"verge_deg must be an angle in -30..30 degrees, got {verge_deg!r}")
        w, h = base.left.size

        def camera(f, dcx, dcy, dist, turn, centre, name):
            k = np.array([[f * scale, 0, (w - 1) / 2 + dcx * scale],
                          [0, f * scale, (h - 1) / 2 + dcy * scale], [0, 0, 1]])
            r = yaw_rotation(turn)
            return Camera(k, w, h, R=r, t=-r @ np.asarray(centre, float),
                          dist=dist if distortion else None, name=name)

        left = camera(600.0, -2.0, 1.5, (-0.15, 0.03, 0.0005, -0.0003, 0.0), verge_deg / 2,
                      (0, 0, 0), "left")
        right = camera(603.0, 2.5, -2.0, (-0.12, 0.02, -0.0004, 0.0002, 0.0), -verge_deg / 2,
                       (baseline, 0, 0), "right")
        return cls(left, right, base.projector, ndisp=base.ndisp)

    @classmethod
    def from_opencv_yaml(cls, path: str | os.PathLike) -> Rig:
        """Read a rig file: what :meth:`write_opencv_yaml` writes, or a hand-written OpenCV
        FileStorage YAML with the extensions of ``docs/rig.md`` ("Rig files": ``verge_deg``,
        ``baseline_m``, ``left_R`` / ``left_T``, ``projector_offset``, ...).

        Every mistake raises :class:`RigFileError` (a ValueError), one line naming the file,
        the key and what to write.
        """
        return _read_rig_file(Path(path))

    # ---- geometry --------------------------------------------------------------------------

    @property
    def R(self) -> np.ndarray:
        """Rotation left camera -> right camera (OpenCV stereoCalibrate's R)."""
        return self.right.R @ self.left.R.T

    @property
    def T(self) -> np.ndarray:
        """Translation left camera -> right camera in metres (OpenCV's T; (-B, 0, 0))."""
        return self.right.t - self.R @ self.left.t

    @property
    def baseline(self) -> float:
        """Distance between the camera centres, metres."""
        return float(np.linalg.norm(self.right.center - self.left.center))

    @property
    def focal(self) -> float:
        """Left camera focal length, px."""
        return self.left.f

    @property
    def doffs(self) -> float:
        """Middlebury doffs = cx_right - cx_left, px."""
        return self.right.cx - self.left.cx

    @property
    def is_rectified(self) -> bool:
        """True when the pair is already rectified: same orientation and focal length, same
        cy, right camera displaced along the left camera's +x only, no distortion."""
        t = self.T
        return (np.allclose(self.R, np.eye(3), atol=1e-12)
                and abs(t[1]) < 1e-12 and abs(t[2]) < 1e-12 and t[0] < 0
                and math.isclose(self.left.f, self.right.f, rel_tol=1e-12)
                and math.isclose(self.left.cy, self.right.cy, rel_tol=0, abs_tol=1e-9)
                and self.left.dist is None and self.right.dist is None
                and self.left.size == self.right.size)

    def depth_to_disparity(self, z) -> np.ndarray:
        """Left camera-z depth (m) -> disparity f B / z - doffs (px); inf where z <= 0."""
        return depth_to_disparity(z, self.focal, self.baseline, self.doffs)

    def disparity_to_depth(self, d) -> np.ndarray:
        """Disparity (px) -> left camera-z depth f B / (d + doffs) (m); inf where invalid."""
        return disparity_to_depth(d, self.focal, self.baseline, self.doffs)

    def stripe_width_camera_px(self, stripe_px: float = 4.0) -> float:
        """Width in camera px of a ``stripe_px``-wide projector stripe (parallel axes)."""
        return stripe_px * self.left.f / self.projector.focal

    # ---- exports ---------------------------------------------------------------------------

    def stereo_rectify(self) -> dict:
        """R1, R2, P1, P2, Q as ``cv2.stereoRectify`` gives them (CALIB_ZERO_DISPARITY).

        An already rectified pair is the identity rectification, computed in closed form;
        any other rig is passed to ``cv2.stereoRectify`` (alpha = -1).
        """
        if self.is_rectified and math.isclose(self.left.cx, self.right.cx, abs_tol=1e-9):
            f, cx, cy, tx = self.left.f, self.left.cx, self.left.cy, self.T[0]
            p1 = np.array([[f, 0, cx, 0], [0, f, cy, 0], [0, 0, 1, 0]])
            p2 = p1.copy()
            p2[0, 3] = f * tx
            q = np.array([[1, 0, 0, -cx], [0, 1, 0, -cy], [0, 0, 0, f], [0, 0, -1 / tx, 0]])
            return {"R1": np.eye(3), "R2": np.eye(3), "P1": p1, "P2": p2, "Q": q}
        import cv2

        r1, r2, p1, p2, q, _, _ = cv2.stereoRectify(
            self.left.K, self.left.distortion.reshape(1, -1), self.right.K,
            self.right.distortion.reshape(1, -1), self.left.size, self.R,
            self.T.reshape(3, 1), flags=cv2.CALIB_ZERO_DISPARITY, alpha=-1)
        return {"R1": r1, "R2": r2, "P1": p1, "P2": p2, "Q": q}

    def disparity_range(self) -> tuple[float, float]:
        """(vmin, vmax): disparities of the far and near ends of the working range, px."""
        near, far = self.working_range
        return float(self.depth_to_disparity(far)), float(self.depth_to_disparity(near))

    def calib(self, vmin: float | None = None, vmax: float | None = None) -> dict:
        """Middlebury calib dict for :func:`sim.formats.write_calib_txt` (baseline in mm).

        vmin, vmax: disparity bounds in px (Middlebury: tight bounds of the scene's GT);
        each one left None comes from :meth:`disparity_range` (the working range).
        """
        range_min, range_max = self.disparity_range()
        return {"cam0": self.left.K, "cam1": self.right.K, "doffs": self.doffs,
                "baseline": self.baseline * 1000.0, "width": self.left.width,
                "height": self.left.height, "ndisp": self.ndisp, "isint": 0,
                "vmin": range_min if vmin is None else float(vmin),
                "vmax": range_max if vmax is None else float(vmax)}

    def write_calib_txt(self, path: str | os.PathLike, *, vmin: float | None = None,
                        vmax: float | None = None) -> Path:
        """Write Middlebury ``calib.txt`` (vmin/vmax as in :meth:`calib`); returns the path."""
        return write_calib_txt(path, self.calib(vmin, vmax))

    def opencv_yaml(self) -> str:
        """OpenCV FileStorage YAML text: image size, K1 D1 K2 D2 R T, R1 R2 P1 P2 Q, the
        projector (projector_K, projector_R, projector_T: left camera -> projector, its size
        and brightness), baseline_m, ndisp, and, where they differ from the defaults,
        working_range_m and left_R / left_T (world -> left camera, when the left camera is
        not the world frame). :meth:`from_opencv_yaml` reads it back."""
        import cv2

        # in memory: the name only picks the format
        fs = cv2.FileStorage(".yaml", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
        fs.write("image_width", self.left.width)
        fs.write("image_height", self.left.height)
        fs.write("K1", self.left.K)
        fs.write("D1", self.left.distortion.reshape(1, -1))
        fs.write("K2", self.right.K)
        fs.write("D2", self.right.distortion.reshape(1, -1))
        fs.write("R", self.R)
        fs.write("T", self.T.reshape(3, 1))
        for key, value in self.stereo_rectify().items():
            fs.write(key, np.asarray(value, dtype=np.float64))
        p = self.projector
        fs.write("projector_K", p.K)
        fs.write("projector_R", p.R @ self.left.R.T)
        fs.write("projector_T", (p.t - p.R @ self.left.R.T @ self.left.t).reshape(3, 1))
        fs.write("projector_width", p.width)
        fs.write("projector_height", p.height)
        fs.write("projector_brightness", p.brightness)
        fs.write("baseline_m", self.baseline)
        fs.write("ndisp", self.ndisp)
        if self.working_range != (1.0, 3.0):  # the reader's default; default files unchanged
            fs.write("working_range_m", np.array([self.working_range], dtype=np.float64))
        if not (np.array_equal(self.left.R, np.eye(3)) and not self.left.t.any()):
            fs.write("left_R", self.left.R)
            fs.write("left_T", self.left.t.reshape(3, 1))
        return fs.releaseAndGetString()

    def write_opencv_yaml(self, path: str | os.PathLike) -> Path:
        """Write :meth:`opencv_yaml` to ``path`` atomically; returns the path."""
        return atomic_write_text(path, self.opencv_yaml())

    def to_dict(self) -> dict:
        """JSON-able description (inverse: :meth:`from_dict`)."""
        return {"left": self.left.to_dict(), "right": self.right.to_dict(),
                "projector": self.projector.to_dict(), "ndisp": self.ndisp,
                "working_range": list(self.working_range)}

    @classmethod
    def from_dict(cls, d: dict) -> Rig:
        return cls(Camera.from_dict(d["left"]), Camera.from_dict(d["right"]),
                   Projector.from_dict(d["projector"]), ndisp=d.get("ndisp", 64),
                   working_range=tuple(d.get("working_range", (1.0, 3.0))))

    def fingerprint(self) -> str:
        """sha256 hex digest of the rig's description (for cache keys)."""
        text = json.dumps(self.to_dict(), sort_keys=True, default=repr)
        return hashlib.sha256(text.encode()).hexdigest()


# ---- rig files ------------------------------------------------------------------------------

class RigFileError(ValueError):
    """A rig file that cannot be used: one line naming the file, the key and what to write."""


#: keys that ``write_opencv_yaml`` writes and the reader recomputes itself (ignored on reading)
_DERIVED_KEYS = ("R1", "R2", "P1", "P2", "Q")
#: every key a rig file may hold (docs/rig.md, "Rig files")
RIG_FILE_KEYS = ("image_width", "image_height", "K1", "D1", "K2", "D2", "R", "T", "baseline_m",
                 "verge_deg", "left_R", "left_T", "projector_K", "projector_R", "projector_T",
                 "projector_width", "projector_height", "projector_brightness",
                 "projector_offset", "projector_roll_deg", "ndisp", "working_range_m",
                 *_DERIVED_KEYS)


def _cv2_reason(exc: BaseException) -> str:
    """The useful part of an OpenCV parse error: "line 9: Missing , between the elements"."""
    import re

    while exc.__cause__ is not None and "cv2" not in type(exc).__module__:
        exc = exc.__cause__
    text = " ".join(str(exc).split())
    m = re.search(r"\((\d+)\): ([^']*)'?", text)
    if m:
        return f"line {m.group(1)}: {m.group(2).strip()}"
    m = re.search(r"error: \([^)]*\) (.*)$", text)
    return (m.group(1) if m else text).strip() or type(exc).__name__


class _RigFile:
    """The keys of one OpenCV FileStorage file, read as float64 arrays with one-line errors."""

    def __init__(self, path: Path):
        import cv2

        self.path = path
        if not path.exists():
            raise FileNotFoundError(f"rig file {path}: no such file; check the path")
        if path.is_dir():
            raise IsADirectoryError(f"rig file {path} is a folder; pass a rig YAML file")
        if not path.read_bytes().strip():
            raise RigFileError(f"rig file {path}: is empty; write 'key: value' lines (docs/rig.md, "
                               "'Rig files')")
        try:
            self.fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
            opened = self.fs.isOpened()
            keys = tuple(self.fs.root().keys()) if opened else ()
        except Exception as exc:  # noqa: BLE001 - cv2.error, or SystemError wrapping it
            raise RigFileError(f"rig file {path}: not an OpenCV FileStorage YAML "
                               f"({_cv2_reason(exc)}); see docs/rig.md, 'Rig files'") from None
        if not opened or not keys:
            raise RigFileError(f"rig file {path}: holds no keys (an OpenCV FileStorage YAML of "
                               "'key: value' lines is expected); see docs/rig.md, 'Rig files'")
        self.keys = keys

    def fail(self, key: str, problem: str):
        raise RigFileError(f"rig file {self.path}: {key} {problem}")

    def has(self, key: str) -> bool:
        node = self.fs.getNode(key)
        return not (node.empty() or node.isNone())

    def _read(self, node, key: str) -> np.ndarray:
        if node.isMap():
            m = node.mat()
            if m is None:
                self.fail(key, "is a mapping that is not an !!opencv-matrix; write a number, a "
                          "list of numbers or an !!opencv-matrix")
            return np.asarray(m, dtype=np.float64)
        if node.isSeq():
            items = [self._read(node.at(i), key) for i in range(node.size())]
            try:
                return np.array(items, dtype=np.float64)
            except ValueError:
                self.fail(key, "has rows of different lengths; write a list of equal rows")
        if node.isInt() or node.isReal():
            return np.array(node.real(), dtype=np.float64)
        self.fail(key, f"is {node.string()!r}, not a number; write a number or a list of "
                  "numbers")

    def array(self, key: str, size: int | tuple[int, ...], what: str, default=None):
        """The value of ``key`` with ``size`` elements (reshaped: 3x1, 1x3 and [a, b, c] are
        all a 3-vector), finite; ``default`` when absent (None: the key is required)."""
        if not self.has(key):
            if default is None:
                self.fail(key, f"is missing; write {what}")
            return np.array(default, dtype=np.float64)
        a = self._read(self.fs.getNode(key), key)
        shape = (size,) if isinstance(size, int) else size
        if a.size != math.prod(shape):
            self.fail(key, f"has {a.size} numbers; write {what}")
        if not np.all(np.isfinite(a)):
            self.fail(key, f"holds a NaN or infinite number; write {what}")
        return a.reshape(shape)

    def number(self, key: str, what: str, default=None, *, low=None, high=None,
               integer=False, above=None) -> float:
        v = float(self.array(key, 1, what, default).reshape(()))
        if (integer and v != round(v)) or (low is not None and v < low) or (
                high is not None and v > high) or (above is not None and v <= above):
            self.fail(key, f"is {v:g}; write {what}")
        return int(round(v)) if integer else v

    def intrinsics(self, key: str, default=None) -> np.ndarray:
        what = "[[f, 0, cx], [0, f, cy], [0, 0, 1]] in px (one focal length, no skew)"
        k = self.array(key, (3, 3), what, default)
        if not (k[0, 0] > 0 and math.isclose(k[0, 0], k[1, 1], rel_tol=1e-9)):
            self.fail(key, f"has fx = {k[0, 0]:g}, fy = {k[1, 1]:g}; write fx == fy > 0 (the "
                      "renderer's camera has one focal length)")
        if k[0, 1] != 0 or k[1, 0] != 0 or list(k[2]) != [0, 0, 1]:
            self.fail(key, f"is not of the form {what}")
        return k

    def rotation(self, key: str, default=None) -> np.ndarray:
        r = self.array(key, (3, 3), "a 3x3 rotation matrix", default)
        if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            self.fail(key, "is not a rotation matrix (orthonormal, det +1); write one, e.g. "
                      "from cv2.Rodrigues")
        return r

    def distortion(self, key: str) -> np.ndarray | None:
        if not self.has(key):
            return None
        d = self._read(self.fs.getNode(key), key).ravel()
        if d.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(d)):
            self.fail(key, f"has {d.size} numbers; write 4, 5, 8, 12 or 14 finite OpenCV "
                      "distortion coefficients (k1, k2, p1, p2[, k3, ...])")
        return d


def _read_rig_file(path: Path) -> Rig:
    """:meth:`Rig.from_opencv_yaml`."""
    f = _RigFile(path)
    for key in f.keys:
        if key not in RIG_FILE_KEYS:
            f.fail(key, f"is not a rig-file key; the keys are "
                   f"{', '.join(RIG_FILE_KEYS[:-len(_DERIVED_KEYS)])} (docs/rig.md)")
    w = f.number("image_width", "the image width in px, an integer >= 2", low=2, integer=True)
    h = f.number("image_height", "the image height in px, an integer >= 2", low=2,
                 integer=True)
    k1, k2 = f.intrinsics("K1"), f.intrinsics("K2")
    d1, d2 = f.distortion("D1"), f.distortion("D2")
    if f.has("R") or f.has("T"):
        for key in ("R", "T"):
            if not f.has(key):
                f.fail(key, "is missing; R and T go together (left camera -> right camera, "
                       "T in metres): write both, or baseline_m and verge_deg instead")
        if f.has("verge_deg"):
            f.fail("verge_deg", "is given with R and T, which already fix the pair; drop "
                   "verge_deg, or R and T")
        r = f.rotation("R")
        t = f.array("T", 3, "the translation left camera -> right camera, 3 numbers in metres")
        if f.has("baseline_m"):
            b = f.number("baseline_m", "the baseline in metres", above=0)
            if not math.isclose(b, float(np.linalg.norm(t)), rel_tol=1e-6, abs_tol=1e-12):
                f.fail("baseline_m", f"is {b:g} m but |T| is {np.linalg.norm(t):g} m; make "
                       "them agree or drop baseline_m")
        rl = f.rotation("left_R", np.eye(3))
        tl = f.array("left_T", 3, "the translation world -> left camera, 3 numbers in metres",
                     np.zeros(3))
    else:
        for key in ("left_R", "left_T"):
            if f.has(key):
                f.fail(key, "needs R and T (with baseline_m and verge_deg the left camera's "
                       "pose follows from verge_deg); write R and T too, or drop it")
        if not f.has("baseline_m"):
            f.fail("R", "is missing; write R and T (left camera -> right camera, T in metres), "
                   "or baseline_m (and verge_deg)")
        b = f.number("baseline_m", "the baseline in metres, > 0", above=0)
        verge = f.number("verge_deg", "the verge angle in degrees, -30..30", 0.0, low=-30,
                         high=30)
        rl, tl = yaw_rotation(verge / 2), np.zeros(3)
        rr = yaw_rotation(-verge / 2)
        r, t = rr @ rl.T, -rr @ np.array([b, 0.0, 0.0])
    left = Camera(k1, w, h, R=rl, t=tl, dist=d1, name="left")
    right = Camera(k2, w, h, R=r @ rl, t=r @ tl + t, dist=d2, name="right")

    wp = f.number("projector_width", "the projector width in px, an integer >= 2",
                  round(1.6 * w), low=2, integer=True)
    hp = f.number("projector_height", "the projector height in px, an integer >= 2",
                  round(1.6 * h), low=2, integer=True)
    if f.has("projector_K"):
        kp = f.intrinsics("projector_K")
        centre = ((wp - 1) / 2, (hp - 1) / 2)
        if not np.allclose(kp[:2, 2], centre, rtol=0, atol=1e-6):
            f.fail("projector_K", f"has its principal point at ({kp[0, 2]:g}, {kp[1, 2]:g}); "
                   f"write the image centre {centre} (the projector has no offset)")
        focal = float(kp[0, 0])
    else:
        focal = 1.6 * left.f
    brightness = f.number("projector_brightness", "a number >= 0", 1.0, low=0)
    if f.has("projector_R") or f.has("projector_T"):
        for key in ("projector_offset", "projector_roll_deg"):
            if f.has(key):
                f.fail(key, "is given with projector_R / projector_T, which already fix the "
                       "projector; drop one of them")
        rp_rel = f.rotation("projector_R", np.eye(3))
        tp_rel = f.array("projector_T", 3, "the translation left camera -> projector, 3 numbers "
                         "in metres")
        rp, tp = rp_rel @ rl, rp_rel @ tl + tp_rel
    else:
        off = f.array("projector_offset", 3, "(dx, dy, dz) in metres from the midpoint of the "
                      "camera centres", np.zeros(3))
        roll = f.number("projector_roll_deg", "an angle in degrees", 0.0)
        a = math.radians(roll)
        rp = np.array([[math.cos(a), math.sin(a), 0.0], [-math.sin(a), math.cos(a), 0.0],
                       [0.0, 0.0, 1.0]])
        tp = -rp @ ((left.center + right.center) / 2 + off)
    projector = Projector(wp, hp, focal, R=rp, t=tp, brightness=brightness)
    ndisp = f.number("ndisp", "the disparity search range, an integer >= 2",
                     max(2, math.ceil(w / 10)), low=2, integer=True)
    near, far = f.array("working_range_m", 2, "[near, far] in metres, 0 < near < far",
                        (1.0, 3.0))
    if not 0 < near < far:
        f.fail("working_range_m", f"is [{near:g}, {far:g}]; write [near, far] in metres with "
               "0 < near < far")
    return Rig(left, right, projector, ndisp=ndisp, working_range=(float(near), float(far)))
