"""The devices of a rig: an OpenCV pinhole camera (with optional distortion) and a pinhole
projector, their poses world -> device (x_dev = R @ x_world + t), projection and back-
projection."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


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


#: the projector's default gamma: a display projector in its sRGB-like mode
DEFAULT_GAMMA = 2.2


@dataclass(frozen=True, eq=False)
class Projector:
    """Centred pinhole projector (Mitsuba's ``projector`` emitter has no principal offset).

    width, height: pattern resolution in projector px. focal: px (fx == fy). R, t: world ->
    projector (same axis convention as the cameras). brightness: Mitsuba's ``scale``: a white
    pattern pixel gives radiance ``albedo * brightness * cos_s / (z_p**2 * cos_e)`` on a
    diffuse surface (z_p = depth along the projector axis, m). gamma, black_level: the
    projector's response (:meth:`response`): a pattern value v in [0, 1] casts the light of a
    white pixel times ``black_level + (1 - black_level) * v**gamma`` (docs/render-model.md,
    "Projector response"); binary patterns are unchanged by gamma.
    """

    width: int = 1024
    height: int = 768
    focal: float = 960.0
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.array([-0.05, 0.0, 0.0]))
    brightness: float = 1.0
    gamma: float = DEFAULT_GAMMA
    black_level: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "width", _size(self.width, "projector.width"))
        if not (np.isfinite(self.gamma) and 0.1 <= self.gamma <= 10):
            raise ValueError(f"projector.gamma must be in 0.1..10, got {self.gamma!r}; pass "
                             f"{DEFAULT_GAMMA} (a display projector) or 1 (linear)")
        if not (np.isfinite(self.black_level) and 0 <= self.black_level < 1):
            raise ValueError(f"projector.black_level must be in [0, 1), got "
                             f"{self.black_level!r}; pass e.g. 0.001 (a 1000:1 projector)")
        object.__setattr__(self, "gamma", float(self.gamma))
        object.__setattr__(self, "black_level", float(self.black_level))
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

    @property
    def linear(self) -> bool:
        """True when the response is the identity (gamma 1, no black level)."""
        return self.gamma == 1.0 and self.black_level == 0.0

    def response(self, values: np.ndarray) -> np.ndarray:
        """float32 light of pattern ``values`` (>= 0, 1 = full brightness) through the
        projector's response ``black_level + (1 - black_level) * v**gamma``; 0 and 1 map to
        black_level and 1 exactly."""
        v = np.asarray(values, dtype=np.float32)
        if self.linear:
            return v
        if v.size > 4096 and bool(((v == 0) | (v == 1)).all()):  # binary: two values to map
            zero, one = self.response(np.array([0.0, 1.0], np.float32))
            return np.where(v == 1, one, zero).astype(np.float32)
        out = np.power(v, np.float32(self.gamma))
        if self.black_level:
            out = np.float32(self.black_level) + np.float32(1 - self.black_level) * out
        return out.astype(np.float32, copy=False)

    def to_dict(self) -> dict:
        """JSON-able description; gamma and black_level only where they differ from the
        defaults (so records and cache keys of default projectors do not change)."""
        d = {"width": self.width, "height": self.height, "focal": self.focal,
             "R": self.R.tolist(), "t": self.t.tolist(), "brightness": self.brightness}
        if self.gamma != DEFAULT_GAMMA:
            d["gamma"] = self.gamma
        if self.black_level:
            d["black_level"] = self.black_level
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Projector:
        return cls(width=d["width"], height=d["height"], focal=d["focal"], R=d["R"], t=d["t"],
                   brightness=d.get("brightness", 1.0), gamma=d.get("gamma", DEFAULT_GAMMA),
                   black_level=d.get("black_level", 0.0))
