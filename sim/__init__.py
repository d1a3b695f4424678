"""Simulated active-stereo rig: projection patterns, calibrated cameras and projector,
Mitsuba 3 rendering with exact ground truth, and a seeded sensor model.

Mitsuba and drjit are used only by :mod:`sim.backend` and the render package (its adapter
:mod:`sim.render.mitsuba_scene` casts and renders; :mod:`sim.render.tuning` parks drjit's
worker pool); everything else here speaks numpy. numba's compile and threading policy
is :mod:`stereo.numba_policy`'s, shared with the stereo engines.
"""

from stereo.numba_policy import apply_policy

# libgomp's spinning workers would take a core from the Mitsuba ray casts that follow the
# renderer's numba kernels, and numba's cache must be versioned by the source: both before
# numba is imported
apply_policy()
