"""Simulated active-stereo rig: projection patterns, calibrated cameras and projector,
Mitsuba 3 rendering with exact ground truth, and a seeded sensor model.

Mitsuba and drjit are imported only by :mod:`sim.render` (and :mod:`sim.backend`);
everything else here speaks numpy.
"""

import os

# libgomp's workers (numba's 'omp' threading layer) spin 300 000 pause instructions (several ms
# on recent x86) after each parallel loop, taking a core from the Mitsuba ray casts that follow
# the renderer's numba kernels. 30 000 (about 1 ms) keeps the stereo kernels' back-to-back loops
# as fast. Read when numba first starts its threads; a value the user set is kept.
os.environ.setdefault("GOMP_SPINCOUNT", "30000")
