name: optics
description: >-
  Do the paper's claims survive real optics? Table I (SNB, RAND, GRAY at w_t = 1..7, static
  and dynamic, as claims.yaml) at full size (640 x 480, 4-px stripes) with thin-lens cameras
  and projector (the default lenses: cameras f/4, projector f/2, both focused at 1.5 m) and
  each pair of a projector PSF (Gaussian sigma, projector px; 1 projector px is 0.625 camera
  px) and a camera PSF (camera px); experiments.paper.analyses decides each claim per
  (projector_psf, camera_psf) with the thresholds of experiments/paper/claims.py. Sharp optics are
  the scale-1, stripe-4 group of claims.yaml.
fixed:
  optics: thin-lens
  scale: 1.0
  seed: 0
points:
  - {scene: table, frames: 7}
  - {scene: table-moving, frames: 13, score_from: 6}
grid:
  projector_psf: [0.0, 0.5, 1.0, 1.5, 2.0, 2.5]
  camera_psf: [0.0, 0.5]
  pattern: [snb, random, gray]
  wt: [1, 2, 3, 4, 5, 6, 7]
