name: claims
description: >-
  Where do the paper's claims hold? Table I (SNB, RAND, GRAY at w_t = 1..7, static and
  dynamic) at every stripe width (projector px) and camera scale; experiments.paper.analyses
  decides each claim per (stripe_px, scale) with the thresholds of experiments/paper/claims.py.
  Static: the first w_t frames of one 7-frame capture of `table` (as reproduce). Dynamic:
  `table-moving`, 13 frames, frames 6..12 scored, pooled (as reproduce); the moving region is
  where the GT changes within 7 frames.
  Sharp optics (ideal pinholes): the shipped results were computed so, before thin-lens
  optics became the default.
fixed:
  optics: sharp
  seed: 0
points:
  - {scene: table, frames: 7}
  - {scene: table-moving, frames: 13, score_from: 6}
grid:
  scale: [0.25, 0.5, 0.75, 1.0]
  stripe_px: [1, 2, 3, 4, 6, 8]
  pattern: [snb, random, gray]
  wt: [1, 2, 3, 4, 5, 6, 7]
