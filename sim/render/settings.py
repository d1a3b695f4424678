"""How images are formed: :class:`RenderSettings`, and the render format version."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from scenes.limits import check_memory, memory_limit

__all__ = ["RenderSettings", "METHODS", "TRANSPORTS", "RENDER_FORMAT", "SAMPLE_BYTES",
           "SEAM_SAMPLE_BYTES", "check_traced_samples"]

#: what ``RenderSettings.optics`` left out means: ``Optics()`` for 'lookup', None for 'mitsuba'
DEFAULT_OPTICS = "default"
#: the optics by name, as every command and point file spells them: the rig's thin lenses
#: (``Optics()``) or ideal pinholes (None)
OPTICS = ("thin-lens", "sharp")
RENDER_FORMAT = 8  # bump when the renderer's output changes (invalidates cached renders)
METHODS = ("lookup", "mitsuba")
TRANSPORTS = ("direct", "path")
#: the fields that only ``transport='path'`` uses (absent from ``to_dict`` under ``direct``,
#: so that a direct render's record and cache key are those of before ``path`` existed)
PATH_FIELDS = ("max_depth", "path_spp", "path_seed", "caustic_paths")
MAX_PATH_DEPTH = 64
MAX_PATH_SPP = 1 << 16
#: Bytes per traced sub-sample of one view: its float64 and float32 directions, projector
#: index, coordinates, weight and ambient, and Mitsuba's ray and hit (about 98 measured on a
#: textured scene, where every sample is traced). :func:`check_traced_samples` bounds them
#: once the number of traced pixels is known.
SAMPLE_BYTES = 104
#: Bytes per sub-sample that every pixel may hold whatever is traced (a seam pixel's triangle
#: and weight scale, both views): the bound :meth:`RenderSettings.check_for` applies up front.
SEAM_SAMPLE_BYTES = 16


#: the most sub-samples per pixel the lookup of a 'path' render takes (16 x 16: past it the
#: lookup's noise at an edge is below the paths'; RenderSettings.lookup_spp), memory allowing
PATH_GRID_MAX = 256


def seam_fits(shape: tuple[int, int]) -> int:
    """The most sub-samples per pixel (a square) whose seam tables every pixel of both views
    of ``shape`` (H, W) may hold within :func:`scenes.limits.memory_limit`."""
    per_spp = SEAM_SAMPLE_BYTES * 2 * shape[0] * shape[1]
    return math.isqrt(int(min(memory_limit(), 2.0**62) // per_spp)) ** 2


def traced_fits(n_pixels: int) -> int:
    """The most sub-samples per pixel (a square, at least 1) that ``n_pixels`` traced pixels
    of each of two views may hold within :func:`scenes.limits.memory_limit`."""
    per_spp = max(2.0 * SAMPLE_BYTES * n_pixels, 1.0)
    return max(math.isqrt(int(min(memory_limit(), 2.0**62) // per_spp)), 1) ** 2


def check_traced_samples(spp: int, n_pixels: int, shape: tuple[int, int]) -> None:
    """Refuse (ValueError, one line) tracing ``spp`` sub-samples of ``n_pixels`` pixels of a
    view of ``shape`` (H, W) (object and shadow edges, textures) when both views' samples would
    need more than :func:`scenes.limits.memory_limit`."""
    need = 2.0 * SAMPLE_BYTES * spp * n_pixels
    check_memory(need, f"RenderSettings.spp (--spp) = {spp} samples per pixel, traced at "
                       f"{n_pixels} of the {shape[1]} x {shape[0]} px of each view (object and "
                       "shadow edges, textures)", f"pass spp <= {traced_fits(n_pixels)}")


@dataclass(frozen=True)
class RenderSettings:
    """How images are formed (ground truth is always at exact pixel centres).

    spp: samples per pixel for the pattern and ambient images, a perfect square (n x n regular
        sub-pixel grid, box filter); 1 = the pixel-centre ray only. The default 4 integrates
        2.5-px stripes over the pixel like a sensor does. Under 'path' the lookup takes at
        least as many as the paths, each jittered in its cell (:meth:`lookup_spp`).
    method: 'lookup' (traced light transport, fast) or 'mitsuba' (Mitsuba's own integrator
        with the projector emitter, pattern swapped by parameter update).
    projector_blur: Gaussian sigma of projector defocus in projector px, applied to every
        pattern before projection (0 = in focus).
    transport: 'direct' (one bounce, projector -> surface -> camera, matte scenes only: the
        exact lookup) or 'path' (global illumination: interreflections, glossy reflection,
        refraction; Monte Carlo, seeded). With method 'lookup', 'path' is the exact direct
        lookup plus a path-traced term recorded once per view for all patterns
        (:mod:`sim.render.path`); with 'mitsuba' it is Mitsuba's ``path`` integrator per
        pattern.
    max_depth: longest path in segments, Mitsuba's convention (2 = direct light only, 5 = up
        to three interreflections); 'path' only.
    path_spp: Monte Carlo samples per pixel of the path-traced term (any integer >= 1); noise
        falls as 1 / sqrt(path_spp). 'path' only.
    path_seed: seed of the path tracer's samples (same inputs, same bytes). 'path' only.
    caustic_paths: light paths per projector pixel of the caustic term (the projector's light
        through smooth glass or off a mirror, traced from the projector,
        :mod:`sim.render.caustics`; only pixels whose light meets such a surface first send
        any); 0 = none. 'path' with method 'lookup' only.
    optics: "thin-lens" (the rig's lenses, ``Optics()``), "sharp" (ideal pinhole optics,
        sharp at every depth, ``--optics sharp``; stored as None) or a
        :class:`sim.render.lens.Optics` of thin-lens defocus and PSF of the cameras and the
        projector. Left out it
        is ``Optics()`` (the default rig's lenses, docs/render-model.md "Optics") for method
        'lookup' and None for 'mitsuba', whose projector is a pinhole: compare the two with
        ``optics=None``. A :meth:`to_dict` record's ``optics`` dict is read back; a record
        without one is sharp, so rebuild records with :meth:`from_dict` (``RenderSettings(
        **record)`` would give a sharp record the default lenses).
    """

    spp: int = 4
    method: str = "lookup"
    projector_blur: float = 0.0
    transport: str = "direct"
    max_depth: int = 5
    path_spp: int = 64
    path_seed: int = 0
    caustic_paths: int = 64
    optics: object = DEFAULT_OPTICS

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
        if self.transport not in TRANSPORTS:
            raise ValueError(f"RenderSettings.transport must be one of {TRANSPORTS}, got "
                             f"{self.transport!r}")
        for name, lo, hi in (("max_depth", 2, MAX_PATH_DEPTH), ("path_spp", 1, MAX_PATH_SPP),
                             ("path_seed", 0, 2**32 - 1), ("caustic_paths", 0, MAX_PATH_SPP)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
                raise ValueError(f"RenderSettings.{name} must be an integer in {lo}..{hi}, got "
                                 f"{v!r}")
            object.__setattr__(self, name, int(v))
        if isinstance(self.optics, str) and self.optics in (DEFAULT_OPTICS, *OPTICS):
            from sim.render.lens import Optics

            thin = self.optics == "thin-lens" or (self.optics == DEFAULT_OPTICS
                                                  and self.method == "lookup")
            object.__setattr__(self, "optics", Optics() if thin else None)
        elif isinstance(self.optics, dict):  # a to_dict() record's
            from sim.render.lens import Optics

            try:
                object.__setattr__(self, "optics", Optics.from_dict(self.optics))
            except (KeyError, TypeError) as exc:
                raise ValueError(f"RenderSettings.optics: not an Optics record ({exc}); pass "
                                 "sim.render.lens.Optics(...) or None") from None
        if self.optics is not None:
            from sim.render.lens import Optics

            if not isinstance(self.optics, Optics):
                raise ValueError(f"RenderSettings.optics must be 'thin-lens', 'sharp' or a "
                                 f"sim.render.lens.Optics, got {self.optics!r}"[:200])
            if self.method != "lookup":
                raise ValueError("RenderSettings.optics (thin-lens defocus, PSF) applies to "
                                 "method 'lookup' only; pass optics='sharp' (--optics sharp) "
                                 "with method 'mitsuba'")
        if self.transport == "direct":
            changed = [f for f in PATH_FIELDS if getattr(self, f) != _PATH_DEFAULTS[f]]
            if changed:
                raise ValueError(f"RenderSettings.{changed[0]} applies to transport='path' "
                                 f"only; pass transport='path' or leave it at its default")

    def lookup_spp(self, path_spp: int | None = None, shape: tuple | None = None) -> int:
        """Sub-samples per pixel of the lookup (the direct light of matte surfaces): ``spp``
        under 'direct' (the cell centres of its grid); under 'path', a Monte Carlo render, the
        smallest square >= max(spp, min(path_spp, :data:`PATH_GRID_MAX`)) (``path_spp``:
        default the settings'), and for views of ``shape`` (H, W) no more than every pixel's
        seam tables may hold (:func:`seam_fits`; never fewer than ``spp``), each sample
        jittered at random in its grid cell, seeded by the path seed
        (:func:`~sim.render.optics.cell_jitter`): unbiased where an edge cuts a pixel, its
        noise falling with the count like the paths'. A view whose traced pixels could not
        hold them takes fewer (:func:`sim.render.views.trace_views`)."""
        if self.transport != "path":
            return self.spp
        paths = self.path_spp if path_spp is None else path_spp
        n = math.isqrt(max(self.spp, min(int(paths), PATH_GRID_MAX)) - 1) + 1
        if shape is not None:
            n = max(min(n, math.isqrt(seam_fits(shape))), math.isqrt(self.spp))
        return n * n

    def check_for(self, rig) -> None:
        """Refuse (ValueError, one line) what ``rig`` cannot render, before any work: an
        ``spp`` whose sub-samples every pixel may hold need more memory than
        :func:`scenes.limits.memory_limit` (the traced ones are checked once known:
        :func:`check_traced_samples`), and a ``projector_blur`` wider than the projector (its
        image would be flat; OpenCV's kernel is 8 sigma + 1 wide)."""
        height, width = rig.left.height, rig.left.width
        per_spp = SEAM_SAMPLE_BYTES * 2 * height * width  # a path lookup takes what fits
        check_memory(per_spp * self.spp,
                     f"RenderSettings.spp (--spp) = {self.spp} samples per pixel at {width} x "
                     f"{height} px (both views)", f"pass spp <= {seam_fits((height, width))}")
        if self.optics is not None:
            self.optics.check_for(rig)
        if self.transport == "path":
            for cam in (rig.left, rig.right):
                if cam.dist is not None:
                    raise ValueError(f"the {cam.name} camera has lens distortion, which "
                                     "transport 'path' does not trace; pass a rig without "
                                     "distortion or transport='direct'")
        projector = rig.projector
        widest = max(projector.width, projector.height)
        if self.projector_blur > widest:
            raise ValueError(f"RenderSettings.projector_blur (--projector-psf with --optics "
                             f"sharp) = {self.projector_blur:g} "
                             f"projector px is wider than the {projector.width} x "
                             f"{projector.height} projector (the pattern would be flat); pass "
                             f"at most {widest}")

    def check_scene(self, scene) -> None:
        """Refuse (ValueError, one line) a scene this transport would render wrong: under
        'direct' every object must be matte (a non-diffuse material needs 'path'); 'path'
        needs pinhole cameras (checked in :meth:`check_for`)."""
        if self.transport == "direct" and not scene.is_matte:
            odd = [f"{o.name} ({o.material.type})" for o in scene.objects if not o.is_matte]
            more = f" and {len(odd) - 2} more" if len(odd) > 2 else ""
            raise ValueError(f"scene {scene.name!r} has non-diffuse materials ({', '.join(odd[:2])}"
                             f"{more}) that transport 'direct' cannot render (its lookup is "
                             f"matte); pass transport='path' (--transport path)")

    @classmethod
    def from_dict(cls, record: dict) -> RenderSettings:
        """The settings of a :meth:`to_dict` record (one with no ``optics`` is sharp, as it was
        written)."""
        from sim.render.lens import Optics

        d = dict(record)
        d.setdefault("transport", "direct")
        d["optics"] = Optics.from_dict(d["optics"]) if d.get("optics") is not None else None
        return cls(**d)

    def to_dict(self) -> dict:
        """The settings as a JSON-able dict: under 'direct' without the path-only fields, and
        without ``optics`` when sharp (as written before 'path' and optics existed: the same
        record and cache key for the same images)."""
        d = asdict(self)
        del d["optics"]
        if self.optics is not None:  # absent when sharp: the record of before optics existed
            d["optics"] = self.optics.to_dict()
        if self.transport == "direct":
            for f in ("transport", *PATH_FIELDS):
                del d[f]
        return d


_PATH_DEFAULTS = {f: RenderSettings.__dataclass_fields__[f].default for f in PATH_FIELDS}
