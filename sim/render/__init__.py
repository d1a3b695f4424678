"""Render pattern sets with exact ground truth: Mitsuba 3 ray casts + a light-transport lookup.

The public face of the renderer; ``docs/render-model.md`` gives the model. How a view is
rendered:

1. Ground truth (:mod:`sim.render.ground_truth`): one ray through every exact pixel centre is
   cast with Mitsuba; the hit is re-intersected in float64 with the plane of the triangle
   Mitsuba hit, giving depth, normal and disparity to ~1e-12. Shadow rays towards the projector
   and the other camera give the lit and non-occluded masks.
2. Light transport (:mod:`sim.render.shortcuts`, :mod:`sim.render.transport`): ``spp`` samples
   per pixel on a regular sub-pixel grid each get the projector pixel that lights them and a
   radiometric weight (:func:`sim.render.optics.surface_response` of the projector's
   brightness * cos_s / (z_p**2 cos_e)), the exact response of Mitsuba's ``projector``
   emitter with the ``direct`` integrator. Samples inside one triangle go through its exact
   camera -> projector map, samples at triangle seams through the neighbouring triangles, and
   only samples at object and shadow edges are traced.
3. Any pattern image is then a lookup (:class:`LightTransport`): radiance = mean over samples
   of weight * pattern at the nearest projector pixel.
4. Under ``RenderSettings(transport='path')`` a path-traced term (:mod:`sim.render.path`:
   interreflections, non-matte materials through Mitsuba's BSDFs) is added, traced once per
   view for all the patterns, and a caustic term (:mod:`sim.render.caustics`: the projector's
   light through glass, traced from the projector); ``transport='direct'`` (the default)
   refuses non-matte scenes.
5. The camera lens (:mod:`sim.render.lens`): a sampled aperture (one pinhole render per point
   of the lens) from a 0.5-px circle of confusion on, a small blur below it, then the PSF.

Rooms: :mod:`~sim.render.settings`, :mod:`~sim.render.pattern_input`,
:mod:`~sim.render.optics`, :mod:`~sim.render.mitsuba_scene` (the Mitsuba adapter),
:mod:`~sim.render.ground_truth`, :mod:`~sim.render.shortcuts`, :mod:`~sim.render.transport`,
:mod:`~sim.render.views`, :mod:`~sim.render.path` (the path-traced term),
:mod:`~sim.render.caustics` (the caustic term), :mod:`~sim.render.lens` (thin lenses),
:mod:`~sim.render.renderer` (one scene's frames), :mod:`~sim.render.frames` (public renders
and cache),
:mod:`~sim.render.tuning` (process tuning).

Units: radiance is Mitsuba's (projector brightness 1 = ``scale`` 1; a white pattern on a
fronto-parallel albedo-a surface at projector depth z_p gives a / z_p**2); the ambient image
is the albedo seen in each pixel. :mod:`sim.sensor` turns both into DN.
"""

from sim.render.frames import render_capture, render_clean, render_reference
from sim.render.pattern_input import pattern_images
from sim.render.settings import RENDER_FORMAT, RenderSettings
from sim.render.transport import LightTransport
from sim.render.views import trace_view

__all__ = [
    "RenderSettings",
    "LightTransport",
    "render_clean",
    "render_capture",
    "render_reference",
    "trace_view",
    "pattern_images",
    "RENDER_FORMAT",
]
