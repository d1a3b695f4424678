name: render
description: >-
  Our lookup renderer against Mitsuba: each pattern set (the 3-pattern SNB set, the 6 Gray
  codes) on the table and the wall, both cameras, 640 x 480, clean radiance and ground truth,
  warm, render cache off; the lookup with sharp optics (the images Mitsuba renders) and with
  the default lenses, Mitsuba with the scene reloaded per pattern and with the pattern swapped
  by parameter update, the lookup alone, and OpenCV StereoBM as a machine-speed reference. A
  few minutes on a 2-core machine. (Was python -m experiments.bench_render.)
kind: render
repeats: 9              # timed runs of each renderer, interleaved
fixed:
  scale: 1.0
grid:
  scene: [table, wall]
  pattern: [snb, gray]
