name: interreflection
description: >-
  Where does long-range interreflection break the binary codes? Gupta et al.'s first claim
  (CVPR 2011: conventional Gray codes fail under long-range interreflection where XOR codes
  hold) mapped over how strong the interreflection is: the built-in `corner` (two albedo-0.8
  walls at 90 degrees) and three stronger ones (scene-files/: albedo 0.95 at 90
  degrees, albedo 0.8 and 0.95 at 60 degrees), each path-traced (max_depth 5) and with direct
  light only (the control). Complementary Gray, XOR-02, XOR-04 and 4-step phase shifting
  decoded and matched across the cameras (`decode-stereo`), space-time SNB (w_t = 3) as the
  stereo reference. Every render at 64 samples per pixel (a path render's lookup takes as many
  as its 64 paths: the control takes the same). Scale 0.5 with 4-px stripes. `activestereo plot DIR --analysis
  structured-light` decides the claim per scene.
fixed:
  scale: 0.5
  stripe_px: 4
  max_depth: 5
  spp: 64
  seed: 0
points:
  - {scene: corner, transport: path}
  - {scene: corner, transport: direct}
  - {scene: scene-files/corner-90deg-albedo95.yaml, transport: path}
  - {scene: scene-files/corner-90deg-albedo95.yaml, transport: direct}
  - {scene: scene-files/corner-60deg-albedo80.yaml, transport: path}
  - {scene: scene-files/corner-60deg-albedo80.yaml, transport: direct}
  - {scene: scene-files/corner-60deg-albedo95.yaml, transport: path}
  - {scene: scene-files/corner-60deg-albedo95.yaml, transport: direct}
grid:
  - {pattern: [snb], wt: [3], engine: [spacetime]}
  - {pattern: [gray-complementary, xor-02, xor-04], engine: [decode-stereo]}
  - code:
      - {name: phase-4, pattern: phase-shift, pattern_options: {steps: 4}}
    engine: [decode-stereo]
