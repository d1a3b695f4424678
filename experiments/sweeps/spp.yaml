name: spp
description: >-
  How many samples per pixel a render needs: space-time stereo (5 x 3 x 3) on the static
  `table` at full size (640 x 480, 4-px stripes) with SNB and RAND at w_t = 3, sharp optics
  (a stripe edge inside a pixel quantised by its n x n sub-samples) against the default thin
  lenses (a smooth pattern), at 4 (the default), 16 and 64 samples per pixel.
fixed:
  scene: table
  frames: 7
  scale: 1.0
  seed: 0
  wt: 3
grid:
  optics: [sharp, thin-lens]
  spp: [4, 16, 64]
  pattern: [snb, random]
