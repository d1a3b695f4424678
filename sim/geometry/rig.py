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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.geometry.cameras import DEFAULT_GAMMA, Camera, Projector, _size, yaw_rotation
from sim.geometry.depth import depth_to_disparity, disparity_to_depth
from sim.io import atomic_write_text, write_calib_txt

__all__ = ["Rig", "MAX_IMAGE_PX"]

#: the widest image (px) a scaled default rig may have: its projector at scale 32; larger
#: scales are typing errors that would otherwise fail deep inside an allocation
MAX_IMAGE_PX = 32768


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
            raise ValueError("Rig.left and Rig.right must be sim.geometry.Camera objects")
        if not isinstance(self.projector, Projector):
            raise ValueError("Rig.projector must be a sim.geometry.Projector")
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
        if wp > MAX_IMAGE_PX:
            raise ValueError(f"scale {scale:g} gives a {wp} px wide projector and {w} px wide "
                             f"cameras; pass a scale of at most {MAX_IMAGE_PX / 1024:g} (a "
                             f"{MAX_IMAGE_PX} px wide projector)")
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
        from sim.geometry.rig_files import read_rig_file

        return cls(**read_rig_file(Path(path)))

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

    def projector_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(R, t): left camera -> projector, X_projector = R @ X_left + t (metres)."""
        rotation = self.projector.R @ self.left.R.T
        return rotation, self.projector.t - rotation @ self.left.t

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
        """Middlebury calib dict for :func:`sim.io.write_calib_txt` (baseline in mm).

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
        rotation, translation = self.projector_pose()
        fs.write("projector_R", rotation)
        fs.write("projector_T", translation.reshape(3, 1))
        fs.write("projector_width", p.width)
        fs.write("projector_height", p.height)
        fs.write("projector_brightness", p.brightness)
        if p.gamma != DEFAULT_GAMMA:  # default files unchanged
            fs.write("projector_gamma", p.gamma)
        if p.black_level:
            fs.write("projector_black_level", p.black_level)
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
