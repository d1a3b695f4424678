"""Rig files: OpenCV FileStorage YAML with the extensions of docs/rig.md ('Rig files'); every
mistake is a RigFileError, one line naming the file, the key and what to write."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sim.geometry.cameras import DEFAULT_GAMMA, Camera, Projector, yaw_rotation


class RigFileError(ValueError):
    """A rig file that cannot be used: one line naming the file, the key and what to write."""


#: keys that ``write_opencv_yaml`` writes and the reader recomputes itself (ignored on reading)
_DERIVED_KEYS = ("R1", "R2", "P1", "P2", "Q")


#: every key a rig file may hold (docs/rig.md, "Rig files")
RIG_FILE_KEYS = ("image_width", "image_height", "K1", "D1", "K2", "D2", "R", "T", "baseline_m",
                 "verge_deg", "left_R", "left_T", "projector_K", "projector_R", "projector_T",
                 "projector_width", "projector_height", "projector_brightness",
                 "projector_gamma", "projector_black_level",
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

    def __init__(self, path: Path | str, text: str | None = None):
        import cv2

        self.path = path
        if text is None:
            if not path.exists():
                raise FileNotFoundError(f"rig file {path}: no such file; check the path")
            if path.is_dir():
                raise IsADirectoryError(f"rig file {path} is a folder; pass a rig YAML file")
            empty = not path.read_bytes().strip()
        else:
            empty = not text.strip()
        if empty:
            raise RigFileError(f"rig file {path}: is empty; write 'key: value' lines (docs/rig.md, "
                               "'Rig files')")
        try:
            if text is None:
                self.fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
            else:
                self.fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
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


def read_rig_file(path: Path | str, text: str | None = None) -> dict:
    """The parts of the rig in the rig file ``path`` (``left``, ``right``, ``projector``,
    ``ndisp``, ``working_range``: the arguments of :class:`sim.geometry.Rig`), for
    :meth:`Rig.from_opencv_yaml`; with ``text``, the rig file's text (``path`` then names it in
    messages)."""
    f = _RigFile(path, text)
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
    offset = rl @ (right.center - left.center)  # the right camera in the left camera's frame
    key = "T" if f.has("T") else "baseline_m"
    if np.linalg.norm(offset) < 1e-9:
        f.fail(key, "puts both cameras at one place (a baseline of 0); write the translation "
               "left camera -> right camera, e.g. T: [-0.1, 0, 0] for 10 cm")
    if offset[0] <= 0:
        f.fail(key, f"puts the right camera {abs(offset[0]):g} m to the left of the left one "
               f"(x = {offset[0]:g} m in its frame); swap the cameras (K1, D1 with K2, D2) or "
               "negate T (OpenCV's T is about (-baseline, 0, 0))")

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
    gamma = f.number("projector_gamma", "the projector's gamma, 0.1..10", DEFAULT_GAMMA,
                     low=0.1, high=10)
    black = f.number("projector_black_level", "the light of a black pixel over a white one, "
                     "0 <= b < 1", 0.0, low=0, high=0.999999)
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
    projector = Projector(wp, hp, focal, R=rp, t=tp, brightness=brightness, gamma=gamma,
                          black_level=black)
    ndisp = f.number("ndisp", f"the disparity search range, an integer 2 .. {w - 1} (less "
                     "than image_width)", max(2, math.ceil(w / 10)), low=2, high=w - 1,
                     integer=True)
    near, far = f.array("working_range_m", 2, "[near, far] in metres, 0 < near < far",
                        (1.0, 3.0))
    if not 0 < near < far:
        f.fail("working_range_m", f"is [{near:g}, {far:g}]; write [near, far] in metres with "
               "0 < near < far")
    return {"left": left, "right": right, "projector": projector, "ndisp": ndisp,
            "working_range": (float(near), float(far))}
