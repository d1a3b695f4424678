"""Simulated active-stereo rig: projection patterns, calibrated cameras and projector,
Mitsuba 3 rendering with exact ground truth, and a seeded sensor model.

Mitsuba and drjit are imported only by :mod:`sim.render` (and :mod:`sim.backend`);
everything else here speaks numpy.
"""
