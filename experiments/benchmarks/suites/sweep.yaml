name: sweep
description: >-
  Points per minute of activestereo sweep on local pools of 1 and 2 workers (one thread
  each): 16 points of equal cost, one per noise seed (table-moving, 13 frames, SNB, w_t = 3,
  scale 0.5), every point rendered afresh; target: 2 workers at least 1.6x faster than 1 on a
  2-core machine. About a minute. (Was python -m experiments.bench_sweep.)
kind: sweep
repeats: 1              # rounds; each runs the sweep once on every pool size
fixed:
  scene: table-moving
  pattern: snb
  wt: 3
  frames: 13
  scale: 0.5
grid:
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
settings:
  workers: [1, 2]
  threads_per_worker: 1
  target_ratio: 1.6
  render_cache: false
