"""Thin-lens optics of the cameras and the projector: defocus that grows away from the focal
plane, plus an optional Gaussian PSF.

The circle of confusion (CoC) of a thin lens of focal length F (m), f-number N (aperture
A = F / N) focused at s (m), for a point at depth z (m) along its axis, is the disk of diameter

    c = f_px * A * |1/z - 1/s| * s / (s - F)   px,   F = f_px * pitch

(f_px the focal length in px, pitch = sensor width / image width). The projector is the same
lens run backwards: a projector pixel lights a disk of diameter c projector px at depth z.
Mitsuba's ``thinlens`` sensor with ``aperture_radius = A s / (2 (s - F))`` and
``focus_distance = s`` has exactly this CoC.

How the renderer applies it (``docs/render-model.md``, "Optics"): the projector's defocus is
exact per depth level (each pattern convolved with the CoC disk and the projector PSF, a
small stack of levels, each camera pixel interpolating between the two levels around its
point's projector depth); the camera's samples its aperture once the frame's largest CoC
reaches :data:`APERTURE_MIN_COC` (one pinhole render per aperture point,
:func:`aperture_camera`: exact at depth edges too, where a lens sees around the occluder),
and below it blurs the image by each pixel's CoC (:func:`small_disk_blur`); then its PSF.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from sim.render.lens_kernels import (
    coc_kernel,
    level_pair_kernel,
    projector_depth_kernel,
    small_blur_kernel,
)

__all__ = ["Lens", "Optics", "coc_px", "check_defocus", "disk_kernel", "defocus_levels",
           "blur_images", "aperture_count", "aperture_points", "aperture_camera",
           "small_disk_blur"]

#: The camera's aperture is sampled (one pinhole render per aperture point) once the largest
#: camera CoC in the frame reaches this diameter (px); below it the image is blurred by
#: each pixel's CoC (:func:`small_disk_blur`).
APERTURE_MIN_COC = 0.5
#: Largest spacing (px) of the image shifts of neighbouring aperture points, and the most
#: points (past it the spacing grows).
APERTURE_SPACING_PX = 0.35
MAX_APERTURE_POINTS = 256

#: Diameter step (px) between the pre-blurred levels, and the most levels per image stack
#: (past it the step grows).
LEVEL_STEP = 0.5
MAX_LEVELS = 16


def _positive(value, name: str, allow_inf: bool = False) -> float:
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    v = float(value) if ok else math.nan
    if not (v > 0 and (allow_inf or math.isfinite(v))) or math.isnan(v):
        more = " (inf = pinhole)" if allow_inf else ""
        raise ValueError(f"{name} must be a number > 0{more}, got {value!r}")
    return v


@dataclass(frozen=True)
class Lens:
    """One device's lens. f_number: N (inf = pinhole, no defocus); focus_m: focus distance s in
    metres along the device axis; psf_px: Gaussian PSF sigma in the device's own px (0 = none);
    sensor_mm: width of the sensor (camera) or light modulator (projector) in mm, which with the
    image width gives the pixel pitch."""

    f_number: float = 4.0
    focus_m: float = 1.5
    psf_px: float = 0.0
    sensor_mm: float = 3.84

    def __post_init__(self):
        object.__setattr__(self, "f_number", _positive(self.f_number, "Lens.f_number", True))
        object.__setattr__(self, "focus_m", _positive(self.focus_m, "Lens.focus_m"))
        object.__setattr__(self, "sensor_mm", _positive(self.sensor_mm, "Lens.sensor_mm"))
        p = self.psf_px
        if isinstance(p, bool) or not isinstance(p, (int, float, np.integer, np.floating)) \
                or not (math.isfinite(p) and p >= 0):
            raise ValueError(f"Lens.psf_px must be a Gaussian sigma >= 0 px, got {p!r}")
        object.__setattr__(self, "psf_px", float(p))

    def focal_m(self, focal_px: float, width_px: int) -> float:
        """Focal length F in metres of a device of ``focal_px`` px and ``width_px`` px wide."""
        return focal_px * self.sensor_mm * 1e-3 / width_px

    def aperture_m(self, focal_px: float, width_px: int) -> float:
        """Aperture diameter A = F / N in metres (0 for a pinhole)."""
        return self.focal_m(focal_px, width_px) / self.f_number

    def check_focus(self, focal_px: float, width_px: int, what: str = "Lens",
                    device: str = "") -> float:
        """The focal length F (m) of the device (``device``: its name for the message);
        ValueError (one line, naming ``what``) when the focus distance lies inside it."""
        big_f = self.focal_m(focal_px, width_px)
        if not self.focus_m > big_f:
            whose = f"{device}'s " if device else ""
            raise ValueError(f"{what}.focus_m = {self.focus_m:g} m is inside the {whose}focal "
                             f"length {big_f * 1e3:.3g} mm; pass a focus distance > {big_f:g} m")
        return big_f

    def to_dict(self) -> dict:
        """JSON-able fields (f_number inf written as the string 'inf')."""
        d = asdict(self)
        if math.isinf(d["f_number"]):
            d["f_number"] = "inf"
        return d

    @classmethod
    def from_dict(cls, record: dict) -> Lens:
        """The lens of a :meth:`to_dict` record."""
        d = dict(record)
        if d.get("f_number") == "inf":
            d["f_number"] = math.inf
        return cls(**d)


@dataclass(frozen=True)
class Optics:
    """Lenses of the rig: ``camera`` (both cameras) and ``projector``. Defaults: cameras f/4
    focused at 1.5 m, Gaussian PSF sigma 0.5 camera px (a machine-vision lens: MTF50 near 0.3
    cycles/px), 3.84 mm sensor (6 um pixels at 640 px: f = 600 px is 3.6 mm); projector f/2
    focused at 1.5 m, PSF sigma 1 projector px, 7.78 mm modulator (7.6 um pixels at 1024 px:
    f = 960 px is 7.3 mm). See ``docs/render-model.md``."""

    camera: Lens = field(default_factory=lambda: Lens(psf_px=0.5))
    projector: Lens = field(default_factory=lambda: Lens(f_number=2.0, psf_px=1.0,
                                                         sensor_mm=7.78))

    def __post_init__(self):
        for name in ("camera", "projector"):
            if not isinstance(getattr(self, name), Lens):
                raise ValueError(f"Optics.{name} must be a sim.render.lens.Lens, got "
                                 f"{type(getattr(self, name)).__name__}")

    def to_dict(self) -> dict:
        """JSON-able record (part of the render settings and cache key)."""
        return {"camera": self.camera.to_dict(), "projector": self.projector.to_dict()}

    def check_for(self, rig) -> None:
        """Refuse (ValueError, one line) lenses ``rig`` cannot have: a focus distance inside
        a device's focal length, a PSF wider than the device's image (the image would be
        flat)."""
        for name, lens, focal, width, height in (
                ("camera", self.camera, rig.left.f, rig.left.width, rig.left.height),
                ("camera", self.camera, rig.right.f, rig.right.width, rig.right.height),
                ("projector", self.projector, rig.projector.focal, rig.projector.width,
                 rig.projector.height)):
            lens.check_focus(focal, width, f"Optics.{name}", name)
            if lens.psf_px > max(width, height):
                raise ValueError(f"Optics.{name}.psf_px (--{name}-psf) = {lens.psf_px:g} px is "
                                 f"wider than the {width} x {height} {name} image (it would be "
                                 f"flat); pass at most {max(width, height)}")

    def adjusted(self, **settings) -> Optics:
        """A copy with the :data:`LENS_SETTINGS` given (a None value keeps the lens's own);
        ValueError ``"<setting>: ..."`` (one line) for a value a lens cannot take."""
        lenses = {"camera": self.camera, "projector": self.projector}
        for name, value in settings.items():
            if name not in LENS_SETTINGS:
                raise TypeError(f"unknown lens setting {name!r}; known: "
                                f"{', '.join(LENS_SETTINGS)}")
            if value is None:
                continue
            devices, field_name = LENS_SETTINGS[name]
            try:
                for device in devices:
                    lenses[device] = replace(lenses[device], **{field_name: value})
            except ValueError as exc:
                raise ValueError(f"{name}: {exc}") from None
        return Optics(**lenses)

    @classmethod
    def from_dict(cls, record: dict) -> Optics:
        """The optics of a :meth:`to_dict` record."""
        return cls(camera=Lens.from_dict(record["camera"]),
                   projector=Lens.from_dict(record["projector"]))


#: the settings of :meth:`Optics.adjusted` (the lens options of the commands, the runner's lens
#: parameters): name -> (the lenses it sets, their :class:`Lens` field)
LENS_SETTINGS = {"camera_psf": (("camera",), "psf_px"),
                 "projector_psf": (("projector",), "psf_px"),
                 "camera_f_number": (("camera",), "f_number"),
                 "projector_f_number": (("projector",), "f_number"),
                 "focus_m": (("camera", "projector"), "focus_m")}


def coc_px(lens: Lens, focal_px: float, width_px: int, depth) -> np.ndarray:
    """float64 CoC diameter in px of points at ``depth`` (m, along the device axis; inf allowed)
    for ``lens`` on a device of ``focal_px`` px, ``width_px`` px wide; 0 at the focus distance,
    NaN where depth is not > 0."""
    z = np.asarray(depth, dtype=np.float64)
    big_f = lens.check_focus(focal_px, width_px)
    s = lens.focus_m
    a = lens.aperture_m(focal_px, width_px)
    out = np.empty(z.shape, np.float64)
    coc_kernel(np.ascontiguousarray(z).reshape(-1), focal_px * a, 1.0 / s, s, s - big_f,
               out.reshape(-1))
    return out if out.ndim else out[()]


def check_defocus(lens: Lens, diameters: np.ndarray, depths: np.ndarray, device: str,
                  width: int, height: int) -> None:
    """Refuse (ValueError, one line) a defocus whose circle of confusion (``diameters``, px,
    at the device-axis ``depths``, m) is wider than the device's ``width`` x ``height`` image:
    its image would be flat, and the blur kernels would not fit in memory."""
    d = np.where(np.isfinite(diameters), diameters, -1.0)
    if d.size == 0 or float(d.max()) <= max(width, height):
        return
    i = int(np.argmax(d))
    raise ValueError(
        f"the {device}'s circle of confusion reaches {float(d.flat[i]):.4g} px (a surface at "
        f"{float(np.asarray(depths).flat[i]):.3g} m; f/{lens.f_number:g} focused at "
        f"{lens.focus_m:g} m), wider than its {width} x {height} image, which would be flat; "
        f"pass a focus distance within the scene's depths (--focus-m, default 1.5) or a larger "
        f"--{device}-f-number")


def disk_kernel(diameter: float, sub: int = 16) -> np.ndarray:
    """float32 (k, k) kernel, sum 1: the area of a uniform disk of ``diameter`` px over each
    pixel (``sub`` x ``sub`` point samples per pixel); [[1]] for a disk that holds none of
    the samples (below about 1.4 / sub px). Counted one row of sub-samples at a time (memory
    k^2 sub, not (k sub)^2)."""
    r = 0.5 * float(diameter)
    if r * sub < 0.5:
        return np.ones((1, 1), np.float32)
    half = int(math.ceil(r + 0.5))
    n = 2 * half + 1
    o = (np.arange(sub) + 0.5) / sub - 0.5
    x = np.arange(-half, half + 1)[:, None] + o[None, :]  # (pixel, sub-sample)
    x2 = (x ** 2).reshape(-1)
    k = np.zeros((n, n), np.float64)
    for i in range(sub):
        inside = x[:, i, None] ** 2 + x2[None, :] <= r * r
        k += inside.reshape(n, n, sub).sum(axis=2)
    if not k.any():  # a disk between the point samples: smaller than they resolve
        return np.ones((1, 1), np.float32)
    return (k / k.sum()).astype(np.float32)


def defocus_levels(diameters: np.ndarray) -> np.ndarray:
    """float64 (K,) increasing CoC diameters (px) of the pre-blurred levels that cover the
    finite values of ``diameters``: from their smallest to their largest in equal steps of at
    most :data:`LEVEL_STEP` px (more when that would exceed :data:`MAX_LEVELS`); one level, the
    exact diameter, where they are all equal."""
    d = np.asarray(diameters, np.float64)
    d = d[np.isfinite(d)]
    if not d.size:
        return np.zeros(1)
    lo, hi = float(d.min()), float(d.max())
    n = min(int(math.ceil((hi - lo) / LEVEL_STEP - 1e-9)) + 1, MAX_LEVELS)
    return np.linspace(lo, hi, n) if n > 1 else np.array([lo])


def blur_images(images: np.ndarray, diameter: float, psf: float) -> np.ndarray:
    """float32 (T, H, W) ``images`` convolved with the CoC disk of ``diameter`` px and a
    Gaussian of sigma ``psf`` px (edges replicated); the input itself when both are 0."""
    import cv2

    k = disk_kernel(diameter)
    if k.shape == (1, 1) and psf <= 0:
        return images
    out = np.empty(images.shape, np.float32)  # written in place: no stack of copies
    for img, dst in zip(images, out, strict=True):
        if len(img) > STRIP_ROWS and _rows_equal(img):
            # stripes: every row alike, so is every row of the blur (edges replicated); a
            # strip of rows gives the same numbers, tap for tap
            dst[:] = _non_negative(_blur_one(cv2, img[:STRIP_ROWS], k, psf))[STRIP_ROWS // 2]
        else:
            _non_negative(_blur_one(cv2, img, k, psf, dst))
    return out


#: Rows of the strip that stands for an image whose rows are all alike
STRIP_ROWS = 16


def _rows_equal(img: np.ndarray) -> bool:
    """Whether every row of the (H, W) ``img`` equals its first."""
    return bool((img == img[:1]).all())


def _blur_one(cv2, img, k, psf, dst=None):
    """float32 ``img`` (H, W) convolved with the kernel ``k`` (skipped when (1, 1)), then a
    Gaussian of sigma ``psf`` (skipped at 0), edges replicated, into ``dst`` if given."""
    src = img
    if k.shape != (1, 1):  # into dst, or a scratch image when the Gaussian follows
        src = cv2.filter2D(src, -1, k, dst=None if psf > 0 else dst,
                           borderType=cv2.BORDER_REPLICATE)
    if psf > 0:
        src = cv2.GaussianBlur(src, (0, 0), dst=dst, sigmaX=psf, sigmaY=psf,
                               borderType=cv2.BORDER_REPLICATE)
    return src


def _non_negative(images: np.ndarray) -> np.ndarray:
    """``images`` with values below 0 set to 0, in place: a blur of light is never negative,
    but OpenCV convolves large kernels through the DFT, whose round-off leaves values near
    -1e-17 (a 3200 x 2400 render with the default lenses: 51 325 of them)."""
    np.maximum(images, np.float32(0.0), out=images)
    return images


def level_weights(diam: np.ndarray, levels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(index k (H, W) int, weight of level k + 1 (H, W) float32) interpolating linearly in
    diameter between the two levels around each pixel's ``diam`` (clamped to the ends; NaN ->
    level 0)."""
    d = np.ascontiguousarray(diam, np.float64)
    k, t = np.empty(d.shape, np.int64), np.empty(d.shape, np.float32)
    level_pair_kernel(d.reshape(-1), np.ascontiguousarray(levels, np.float64), k.reshape(-1),
                      t.reshape(-1))
    return k, t


def level_weight(k: np.ndarray, t: np.ndarray, j: int) -> np.ndarray:
    """float32 (H, W) weight of level ``j`` at each pixel of :func:`level_weights`' (k, t):
    1 - t where k == j, t where k == j - 1, else 0."""
    return (np.where(k == j, 1.0 - t, 0.0) + np.where(k == j - 1, t, 0.0)).astype(np.float32)


def camera_diameters(lens: Lens, cam, depth: np.ndarray) -> np.ndarray:
    """float64 (H, W) camera CoC diameter (px) of each pixel's GT ``depth`` (camera z, m)."""
    return coc_px(lens, cam.f, cam.width, depth)


def projector_depths(cam, projector, depth: np.ndarray) -> np.ndarray:
    """float64 (H, W) projector-axis depth (m) of the surface point seen at each pixel centre
    of ``cam`` (GT camera-z ``depth``; inf where none)."""
    h, w = depth.shape
    xn, yn = cam.normalized(np.arange(w, dtype=np.float64)[None, :],
                            np.arange(h, dtype=np.float64)[:, None])
    out = np.empty((h, w), np.float64)
    projector_depth_kernel(depth, np.broadcast_to(xn, (h, w)), np.broadcast_to(yn, (h, w)),
                           np.asarray(cam.t, np.float64), np.asarray(cam.R, np.float64),
                           np.ascontiguousarray(projector.R[2], np.float64),
                           float(projector.t[2]), out)
    return out


def aperture_count(max_coc: float) -> int:
    """Aperture points (one pinhole render each) for a largest camera CoC of ``max_coc`` px:
    enough that neighbouring points shift the image by at most :data:`APERTURE_SPACING_PX`
    (pi c^2 / (4 h^2): the disk's area over a cell of h x h), a multiple of 4 (the points'
    symmetry), at least 8, at most :data:`MAX_APERTURE_POINTS`."""
    n = math.ceil(math.pi * max_coc ** 2 / (4 * APERTURE_SPACING_PX ** 2))
    n = 4 * math.ceil(n / 4)
    return int(min(max(n, 8), MAX_APERTURE_POINTS))


def aperture_points(n: int) -> np.ndarray:
    """float64 (n, 2) points of the unit disk, each standing for an equal area, n a multiple
    of 4: Vogel's sunflower spiral of n / 4 points (radius sqrt((i + 1/2) / (n / 4)),
    golden-angle turns) and its turns by 90, 180 and 270 degrees, so that their mean is 0
    and their second moments are the disk's along x and y alike (E[x^2] = E[y^2] = 1/4)."""
    if n % 4 or n < 4:
        raise ValueError(f"aperture_points needs a multiple of 4 points, got {n}")
    m = n // 4
    i = np.arange(m) + 0.5
    r = np.sqrt(i / m)
    theta = np.arange(m) * math.pi * (3.0 - math.sqrt(5.0))
    base = np.stack([r * np.cos(theta), r * np.sin(theta)], axis=1)
    turns = [base, base @ np.array([[0.0, 1.0], [-1.0, 0.0]]), -base,
             base @ np.array([[0.0, -1.0], [1.0, 0.0]])]
    return np.concatenate(turns)


def aperture_radius_m(lens: Lens, focal_px: float, width_px: int, what: str = "Lens",
                      device: str = "") -> float:
    """Radius (m) of the pinhole-equivalent aperture of ``lens`` on a device of ``focal_px``
    px, ``width_px`` px wide: the one whose CoC is :func:`coc_px` (Mitsuba's ``thinlens``
    ``aperture_radius``); ``what``, ``device``: :meth:`Lens.check_focus`'s."""
    s = lens.focus_m
    big_f = lens.check_focus(focal_px, width_px, what, device)
    return 0.5 * lens.aperture_m(focal_px, width_px) * s / (s - big_f)


def aperture_camera(cam, lens: Lens, point):
    """The pinhole camera of one aperture point: ``cam`` moved by ``point`` (a unit-disk
    point, camera x and y) times :func:`aperture_radius_m`, its principal point shifted by
    f a / s px, so that it sees the focal plane (camera z = s) where ``cam`` does; averaged
    over the aperture, a point at depth z spreads over the CoC disk of :func:`coc_px`. With
    lens distortion the shift is applied in px, not before the distortion (an error of the
    distortion's slope times at most f a / s px)."""
    from sim.geometry import Camera

    a = aperture_radius_m(lens, cam.f, cam.width) * np.asarray(point, np.float64)
    shift = cam.f * a / lens.focus_m
    k = np.array(cam.K)
    k[0, 2] += shift[0]
    k[1, 2] += shift[1]
    return Camera(k, cam.width, cam.height, R=cam.R, t=cam.t - np.array([a[0], a[1], 0.0]),
                  dist=cam.dist, name=cam.name)


def small_disk_blur(images: np.ndarray, diam: np.ndarray) -> np.ndarray:
    """float32 (T, H, W) ``images`` (pixel-integrated) blurred by CoC disks of ``diam`` (H, W)
    px smaller than about 1 px: a separable 3-tap kernel [e, 1 - 2e, e] per axis at each
    pixel with e = c^2 / 32, whose variance c^2 / 16 per axis is the disk's (a uniform disk
    of radius r has E[x^2] = r^2 / 4); the pixel's own box is already in the image. Edges
    replicated; ``images`` itself where every diameter is 0."""
    d = np.nan_to_num(np.asarray(diam, np.float64), nan=0.0)
    if not d.any():
        return images
    e = (d * d / 32.0).astype(np.float32)
    src = np.ascontiguousarray(images, np.float32)
    out = np.empty(src.shape, np.float32)
    small_blur_kernel(src, e, out)  # x, then y, then clamped at 0
    return out
