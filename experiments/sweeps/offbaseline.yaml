name: offbaseline
description: >-
  When does the single-shot pattern break off the baseline? The one-image SNB pattern (block
  stereo, 5x5 window) with the projector moved along (dx) and off (dy; negative = above) the
  baseline, turned about its axis (roll, up to 90 degrees: stripes along the rows), with bands
  of 1 to 4 projector px, on the corridor `slanted` (its wall facing sideways) and on the
  `wall` turned 0, 45 and 70 degrees; space-time SNB (w_t = 3) at the same placements as the
  control. Scale 0.5 with 4-px stripes: stripes and bands have the camera-pixel sizes of the
  full-size rig's defaults (2.5 and 1.25 camera px at stripe_px 4 and band_px 2).
  experiments.paper.analyses scores the sideways-facing surfaces.
  Sharp optics (ideal pinholes): the shipped results were computed so, before thin-lens
  optics became the default.
fixed:
  optics: sharp
  scale: 0.5
  stripe_px: 4
  seed: 0
points:
  - {scene: slanted}
  - {scene: wall, wall_slant_deg: 0}
  - {scene: wall, wall_slant_deg: 45}
  - {scene: wall, wall_slant_deg: 70}
grid:
  - pattern: [single-shot]
    engine: [bm]
    band_px: [1, 2, 3, 4]
    projector_roll_deg: [0, 2, 5, 10, 20, 30, 45, 60, 90]
    # (dx, dy, dz) in m from the baseline's midpoint; dy < 0 is above the baseline
    projector_offset: &placements [
      [-0.1, 0.16, 0], [-0.1, 0, 0], [-0.1, -0.04, 0], [-0.1, -0.08, 0],
      [-0.1, -0.16, 0], [-0.1, -0.32, 0], [-0.1, -0.5, 0],
      [0, 0.16, 0], [0, 0, 0], [0, -0.04, 0], [0, -0.08, 0],
      [0, -0.16, 0], [0, -0.32, 0], [0, -0.5, 0],
      [0.1, 0.16, 0], [0.1, 0, 0], [0.1, -0.04, 0], [0.1, -0.08, 0],
      [0.1, -0.16, 0], [0.1, -0.32, 0], [0.1, -0.5, 0]]
  - pattern: [snb]
    engine: [spacetime]
    wt: [3]
    projector_roll_deg: [0, 10, 30, 90]
    projector_offset: *placements
