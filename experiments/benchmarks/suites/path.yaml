name: path
description: >-
  Path transport on the corner scene: the spp that leaves the Monte Carlo noise under 1 DN
  rms, then our exact direct lookup plus path-traced term against Mitsuba's path integrator
  (pattern swapped by parameter update) at that spp, for the 3-pattern SNB set (target 3x)
  and the 6 Gray codes (target 5x), with the speed-up at equal noise. About an hour at
  640 x 480 on a 2-core machine; scale 0.25 with timing_spp 256 and repeats 2 takes a few
  minutes. (Was python -m experiments.bench_path.)
kind: path
repeats: 3              # timed runs of each renderer, interleaved
fixed:
  scene: corner
  scale: 1.0
  max_depth: 5
grid:
  pattern: [snb, gray]
settings:
  target_dn: 1.0        # the noise target, DN rms
  spp: null             # null: search the spp for target_dn
  timing_spp: null      # null: time at the spp found
  pilot_spp: 16
  warm_up: true
  targets: {snb: 3.0, gray: 5.0}
