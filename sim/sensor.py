"""Seeded camera sensor model: clean radiance -> noisy, quantised digital numbers (DN).

Units: the renderer's radiance is Mitsuba's (a white projector pixel at brightness 1 on a
fronto-parallel albedo-a surface at projector depth z_p gives ``a / z_p**2``); the ambient
image is the albedo seen in each pixel (uniform ambient light). At gain 1 the expected signal
in DN is::

    signal = exposure * radiance + ambient * ambient_image

Photon noise: the signal is converted to ``signal * electrons_per_dn`` electrons, drawn from
a Poisson distribution and converted back; read noise: Gaussian with ``read_noise`` DN rms.
Then ``gain`` multiplies everything, and the ADC rounds to integers and clips to
[0, 2**bits - 1] (saturation). So the variance before quantisation is
``gain**2 * (signal / electrons_per_dn + read_noise**2)``.

Defaults: a 0.8-albedo wall at 1.5 m in front of the default rig gives bright stripes at about
178 + 14 = 192 DN and dark stripes at the ambient 14 DN; a 3 m wall 44 + 14 DN; a 0.15-albedo
object at 2.5 m 12 + 3 DN (faint, as the paper observes for dark and far surfaces).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from scenes.limits import check_memory

__all__ = ["SensorModel", "apply_sensor", "check_frames_memory", "expected_dn",
           "noise_variance"]

#: Peak bytes per pixel of :func:`apply_sensor` beyond its input: two float64 arrays and the
#: output.
SENSOR_BYTES_PER_PIXEL = 18


@dataclass(frozen=True)
class SensorModel:
    """Sensor settings (see the module docstring for the model and units).

    exposure: DN per unit radiance at gain 1. ambient: DN per unit albedo from uniform ambient
    light at gain 1. gain: analogue gain (multiplies signal and noise). electrons_per_dn:
    photon-transfer factor at gain 1 (full well = electrons_per_dn * (2**bits - 1)).
    read_noise: DN rms at gain 1. bits: ADC depth (8 -> uint8 images, up to 16 -> uint16).
    noise: False gives the expected signal, quantised, with no noise.
    """

    exposure: float = 500.0
    ambient: float = 18.0
    gain: float = 1.0
    electrons_per_dn: float = 20.0
    read_noise: float = 0.5
    bits: int = 8
    noise: bool = True

    def __post_init__(self):
        for name in ("exposure", "ambient", "read_noise"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"SensorModel.{name} must be a finite number >= 0, got {v!r}")
        for name in ("gain", "electrons_per_dn"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"SensorModel.{name} must be a finite number > 0, got {v!r}")
        if isinstance(self.bits, bool) or int(self.bits) != self.bits or not 1 <= self.bits <= 16:
            raise ValueError(f"SensorModel.bits must be an integer 1..16, got {self.bits!r}")

    @property
    def max_dn(self) -> int:
        """Saturation level 2**bits - 1."""
        return (1 << int(self.bits)) - 1

    @property
    def dtype(self):
        return np.uint8 if self.bits <= 8 else np.uint16

    def to_dict(self) -> dict:
        return asdict(self)


def _check(radiance, ambient):
    rad = np.asarray(radiance, dtype=np.float32)
    if rad.ndim not in (2, 3):
        raise ValueError(f"radiance must be (H, W) or (T, H, W), got shape {rad.shape}")
    if ambient is None:
        amb = np.zeros(rad.shape[-2:], np.float32)
    else:
        amb = np.asarray(ambient, dtype=np.float32)
        try:
            if np.broadcast_shapes(amb.shape, rad.shape) != rad.shape:
                raise ValueError
        except ValueError:
            raise ValueError(f"ambient image of shape {amb.shape} does not broadcast to the "
                             f"radiance's {rad.shape}; pass (H, W) or the radiance's "
                             "shape") from None
    if not (np.all(np.isfinite(rad)) and np.all(rad >= 0)):
        raise ValueError("radiance must be finite and >= 0")
    return rad, amb


def expected_dn(radiance, ambient, model: SensorModel = SensorModel()) -> np.ndarray:
    """Expected DN before noise, quantisation and clipping (float64, same shape as radiance)."""
    rad, amb = _check(radiance, ambient)
    return model.gain * (model.exposure * rad.astype(np.float64)
                         + model.ambient * amb.astype(np.float64))


def noise_variance(radiance, ambient, model: SensorModel = SensorModel()) -> np.ndarray:
    """Noise variance in DN**2 before quantisation (photon + read), same shape as radiance."""
    signal = expected_dn(radiance, ambient, model) / model.gain
    return model.gain ** 2 * (signal / model.electrons_per_dn + model.read_noise ** 2)


def apply_sensor(radiance, ambient=None, model: SensorModel = SensorModel(),
                 seed=0) -> np.ndarray:
    """Simulate the sensor on a clean render.

    Parameters
    ----------
    radiance : (H, W) or (T, H, W) float, clean projector radiance (>= 0).
    ambient : albedo image broadcastable to ``radiance`` (the renderer's ambient image), or
        None for no ambient light.
    model : SensorModel.
    seed : int, sequence of ints or numpy Generator; same seed -> same bytes.

    Returns
    -------
    uint8 (bits <= 8) or uint16 array, radiance's shape, DN in [0, 2**bits - 1].
    """
    rad, amb = _check(radiance, ambient)
    check_memory(SENSOR_BYTES_PER_PIXEL * rad.size,
                 f"the sensor model on {' x '.join(map(str, rad.shape))} px",
                 "pass fewer frames or a smaller image")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    # in place where the arithmetic is the same: two float64 arrays alive at most
    signal = rad.astype(np.float64)
    signal *= model.exposure
    signal += model.ambient * amb
    if model.noise:
        signal *= model.electrons_per_dn
        peak = float(signal.max()) if signal.size else 0.0
        if not peak < _POISSON_MAX:  # numpy's Poisson draw refuses larger means
            raise ValueError(f"the sensor's brightest pixel would collect {peak:.3g} electrons, "
                             f"more than the {_POISSON_MAX:.3g} a photon-noise draw can take; "
                             "pass a smaller exposure (--exposure), ambient (--ambient) or "
                             "electrons_per_dn")
        electrons = rng.poisson(signal)
        del signal
        dn = electrons / model.electrons_per_dn
        del electrons
        if model.read_noise > 0:
            dn += rng.normal(0.0, model.read_noise, size=dn.shape)
    else:
        dn = signal  # already radiance's shape: the ambient broadcasts to it
    dn *= model.gain
    np.rint(dn, out=dn)
    np.clip(dn, 0, model.max_dn, out=dn)
    return dn.astype(model.dtype)


# Bytes per camera pixel of one frame's ground truth and albedo image, both views, which a
# dynamic capture holds for every frame (depth, disparity, projector column and row 4 each,
# normals 12, masks 2, object id 2, albedo 4)
DYNAMIC_GT_BYTES_PER_PIXEL = 2 * (4 * 4 + 12 + 2 + 2 + 4)


_POISSON_MAX = 1e18  # numpy's Generator.poisson: lam must be below about 9.2e18


def check_frames_memory(n_frames: int, height: int, width: int,
                        model: SensorModel = SensorModel(), *, dynamic: bool = False) -> None:
    """Refuse (ValueError, one line) a capture of ``n_frames`` frames of ``width`` x ``height``
    px per camera whose radiance, sensor images (both views), sensor model (one view at a
    time) and, for a ``dynamic`` scene, per-frame ground truth need more than
    :func:`scenes.limits.memory_limit`; a lower bound of what a capture holds."""
    per_pixel = 2 * (4 + np.dtype(model.dtype).itemsize) + SENSOR_BYTES_PER_PIXEL
    per_pixel += DYNAMIC_GT_BYTES_PER_PIXEL if dynamic else 0
    check_memory(per_pixel * n_frames * height * width,
                 f"a capture of {n_frames} frames of {width} x {height} px",
                 "pass fewer frames (--frames) or a smaller image (--scale)")
