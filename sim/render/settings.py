"""How images are formed: :class:`RenderSettings`, and the render format version."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from scenes.limits import check_memory, memory_limit

__all__ = ["RenderSettings", "METHODS", "RENDER_FORMAT", "SAMPLE_BYTES", "SPP_ALWAYS_ALLOWED"]

RENDER_FORMAT = 4  # bump when the renderer's output changes (invalidates cached renders)
METHODS = ("lookup", "mitsuba")
#: Bytes per traced sub-sample of one view: its float64 and float32 directions, projector
#: index, weight and ambient, and Mitsuba's ray and hit (about 90 measured on a textured scene,
#: where every sample is traced).
SAMPLE_BYTES = 96
#: spp that :meth:`RenderSettings.check_for` always lets through: most scenes trace few
#: sub-samples (an untextured one about a tenth of them), so the worst case would refuse the
#: default spp at 2560 x 1920.
SPP_ALWAYS_ALLOWED = 16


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

    def check_for(self, rig) -> None:
        """Refuse (ValueError, one line) what ``rig`` cannot render: ``spp`` above
        SPP_ALWAYS_ALLOWED whose sub-samples of both views, all traced (the worst case, a
        textured scene), need more memory than :func:`scenes.limits.memory_limit`, and a
        ``projector_blur`` wider than the projector (its image would be flat; OpenCV's kernel
        is 8 sigma + 1 wide)."""
        height, width = rig.left.height, rig.left.width
        per_spp = SAMPLE_BYTES * 2 * height * width
        fits = math.isqrt(int(min(memory_limit(), 2.0**62) // per_spp)) ** 2
        if self.spp > SPP_ALWAYS_ALLOWED:
            check_memory(per_spp * self.spp,
                         f"RenderSettings.spp (--spp) = {self.spp} samples per pixel at {width} "
                         f"x {height} px (both views, every sample traced)",
                         f"pass spp <= {max(fits, SPP_ALWAYS_ALLOWED)}")
        projector = rig.projector
        widest = max(projector.width, projector.height)
        if self.projector_blur > widest:
            raise ValueError(f"RenderSettings.projector_blur (--blur) = {self.projector_blur:g} "
                             f"projector px is wider than the {projector.width} x "
                             f"{projector.height} projector (the pattern would be flat); pass "
                             f"at most {widest}")

    def to_dict(self) -> dict:
        return asdict(self)
