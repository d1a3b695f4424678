name: structured-light
description: >-
  Which code wins for how many frames? Every code at its own frame budget, scored with the
  engines' metrics (disparity within 1 px over the evaluated pixels) and, for the decoders,
  against the exact projector correspondences: space-time stereo (`spacetime`, SAD 5x3xw_t)
  with SNB (w_t = 1..3), RAND (1..7) and GRAY (1..6); complementary Gray decoding
  (`gray-complementary`: 7 planes with inverses, black, white: 16 frames at this scale), Gupta et al.'s XOR-02
  and XOR-04 (16 frames), the SNB stripes made decodable (`snb-complementary`: 3 planes with
  inverses, black, white: 8 frames; a stripe's neighbour names its place in the period, the
  working range its repetition), phase shifting with 3, 4 and 8 steps (period 32 projector px,
  complementary Gray unwrapping: 15, 16, 20 frames), each decoded two ways (`decode-stereo`:
  the two views' columns matched along rows; `decode-projector`: triangulated against the
  projector). On `table` (direct light), `corner` with path-traced light (interreflection)
  and with direct light only (the control), `materials` (gloss, glass; path-traced), with the
  default thin-lens optics; and, all of them again, on `table` across a projector defocus range (projector PSF
  sigma 1 (the default), 2, 3, 4 projector px). Scale 0.5 with 4-px stripes (2.5 camera px),
  every render at 64 samples per pixel (a path render's lookup takes as many as its 64 paths:
  the direct-light controls take the same).
  experiments.paper.analyses (`--analysis structured-light`) tabulates and decides Gupta et
  al.'s two claims.
fixed:
  scale: 0.5
  stripe_px: 4
  max_depth: 5
  spp: 64
  seed: 0
points:
  - {scene: table, transport: direct}
  - {scene: corner, transport: path}
  - {scene: corner, transport: direct}
  - {scene: materials, transport: path}
  - {scene: table, transport: direct, projector_psf: 2}
  - {scene: table, transport: direct, projector_psf: 3}
  - {scene: table, transport: direct, projector_psf: 4}
grid:
  - {pattern: [snb], wt: [1, 2, 3], engine: [spacetime]}
  - {pattern: [random], wt: [1, 2, 3, 4, 5, 6, 7], engine: [spacetime]}
  - {pattern: [gray], wt: [1, 2, 3, 4, 5, 6], engine: [spacetime]}
  - {pattern: [gray-complementary, xor-02, xor-04, snb-complementary],
     engine: [decode-stereo, decode-projector]}
  - code:
      - {name: phase-3, pattern: phase-shift, pattern_options: {steps: 3}}
      - {name: phase-4, pattern: phase-shift, pattern_options: {steps: 4}}
      - {name: phase-8, pattern: phase-shift, pattern_options: {steps: 8}}
    engine: [decode-stereo, decode-projector]
