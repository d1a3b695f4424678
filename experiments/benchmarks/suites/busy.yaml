name: busy
description: >-
  The engines on a machine that another job shares: the cases of `real` (Motorcycle, the table
  under a random pattern) matched beside one process that spins, each engine also timed on one
  numba thread in the same rounds (its ratio to one-thread should stay at or below 1), and
  with the spinning process stopped (the same rounds quiet: how much each ratio to OpenCV
  worsens beside it; issue 23 asks at most 1.5x, reported here, not checked), with OpenCV in
  the same rounds.
kind: engines
repeats: 7
settings: {busy: 1, one_thread: true, quiet_rounds: true}
grid:
  case:
    - {name: motorcycle, dataset: "real:motorcycle"}
    - {name: table-random, scene: table, pattern: random, scale: 1.0, seed: 0}
  engine:
    - {name: bm-sad-5x5, engine: bm, window: [5, 5], cost: sad}
    - {name: sgm5-sad-5x5, engine: sgm, window: [5, 5], cost: sad, engine_options: {paths: 5}}
    - {name: sgm8-sad-5x5, engine: sgm, window: [5, 5], cost: sad, engine_options: {paths: 8}}
    - {name: dp-sad-5x5, engine: dp, window: [5, 5], cost: sad}
    - {name: opencv-bm, engine: opencv-bm, window: [5, 5]}
    - {name: opencv-sgbm, engine: opencv-sgbm, window: [5, 5]}
    - {name: opencv-sgbm-hh, engine: opencv-sgbm, window: [5, 5], engine_options: {mode: hh}}
