name: materials
description: >-
  Which failures come from interreflection, gloss and transmission? SNB (w_t = 3), RAND
  (w_t = 7) and GRAY (w_t = 6), each at its full window, matched by space-time SAD
  (`spacetime`, 5x3xw_t) and space-time SGM (`spacetime-sgm`), on `materials` (matte box and
  walls, glossy plastic sphere, rough aluminium cylinder, glass cube; scored per material
  class) and on `corner` (two albedo-0.8 walls at 90 degrees, the corner line at 1.8 m;
  scored per depth band, camera z) with path-traced light (max_depth 5, 512 paths per pixel:
  about 1.6 DN of Monte Carlo noise at scale 0.5), and `corner` again with direct light only
  (no interreflection) as the control, every render at 256 samples per pixel (a path render's
  lookup takes as many as its paths, up to 256: the control takes the same). Scale 0.5 with 4-px stripes (2.5 camera px, as the
  full-size rig's defaults). experiments.paper.analyses (`--analysis materials`) tabulates and
  decides.
  Sharp optics (ideal pinholes): the shipped results were computed so, before thin-lens
  optics became the default.
fixed:
  optics: sharp
  scale: 0.5
  stripe_px: 4
  max_depth: 5
  path_spp: 512
  spp: 256
  seed: 0
points:
  - {scene: materials, transport: path}
  - {scene: corner, transport: path, depth_bands: &bands [1.2, 1.4, 1.6, 1.7, 1.75, 1.8]}
  - {scene: corner, transport: direct, depth_bands: *bands}
grid:
  - {pattern: [snb], wt: [3], engine: [spacetime, spacetime-sgm]}
  - {pattern: [random], wt: [7], engine: [spacetime, spacetime-sgm]}
  - {pattern: [gray], wt: [6], engine: [spacetime, spacetime-sgm]}
