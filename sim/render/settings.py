"""How images are formed: :class:`RenderSettings`, and the render format version."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["RenderSettings", "METHODS", "RENDER_FORMAT"]

RENDER_FORMAT = 4  # bump when the renderer's output changes (invalidates cached renders)
METHODS = ("lookup", "mitsuba")


@dataclass(frozen=True)
class RenderSettings:
    """How images are formed (ground truth is always at exact pixel centres).

    spp: samples per pixel for the pattern and ambient images, a perfect square (n x n regular
        sub-pixel grid, box filter); 1 = the pixel-centre ray only. The default 4 integrates
        2.5-px stripes over the pixel like a sensor does.
    method: 'lookup' (traced light transport, fast) or 'mitsuba' (Mitsuba's direct integrator
        with the projector emitter, pattern swapped by parameter update).
    projector_blur: Gaussian sigma of projector defocus in projector px, applied to every
        pattern before projection (0 = in focus).
    """

    spp: int = 4
    method: str = "lookup"
    projector_blur: float = 0.0

    def __post_init__(self):
        n = math.isqrt(int(self.spp)) if isinstance(self.spp, (int, np.integer)) else 0
        if isinstance(self.spp, bool) or n < 1 or n * n != self.spp:
            raise ValueError(f"RenderSettings.spp must be a perfect square >= 1 (1, 4, 9, 16, "
                             f"...), got {self.spp!r}")
        if self.method not in METHODS:
            raise ValueError(f"RenderSettings.method must be one of {METHODS}, got "
                             f"{self.method!r}")
        if not (np.isfinite(self.projector_blur) and self.projector_blur >= 0):
            raise ValueError(f"RenderSettings.projector_blur must be >= 0 projector px, got "
                             f"{self.projector_blur!r}")

    def to_dict(self) -> dict:
        return asdict(self)
