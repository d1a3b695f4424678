name: real
description: >-
  A real pair beside a render: Middlebury 2014 Motorcycle at quarter size (741 x 500, 64
  disparities, the copy scikit-image ships, ground truth included) and the table under one
  random pattern at full size (640 x 480, one frame), every spatial engine with SAD (the paper's cost)
  and zncc (the default on a foreign dataset), against OpenCV StereoBM and StereoSGBM (5 paths
  and 8 paths, HH) timed in the same rounds. About a minute on a 2-core machine.
kind: engines
repeats: 7
grid:
  case:
    - {name: motorcycle, dataset: "real:motorcycle"}
    - {name: table-random, scene: table, pattern: random, scale: 1.0, seed: 0}
  engine:
    - {name: bm-sad-5x5, engine: bm, window: [5, 5], cost: sad}
    - {name: bm-zncc-5x5, engine: bm, window: [5, 5], cost: zncc}
    - {name: sgm5-sad-5x5, engine: sgm, window: [5, 5], cost: sad, engine_options: {paths: 5}}
    - {name: sgm5-zncc-5x5, engine: sgm, window: [5, 5], cost: zncc, engine_options: {paths: 5}}
    - {name: sgm8-sad-5x5, engine: sgm, window: [5, 5], cost: sad, engine_options: {paths: 8}}
    - {name: sgm8-zncc-5x5, engine: sgm, window: [5, 5], cost: zncc, engine_options: {paths: 8}}
    - {name: dp-sad-5x5, engine: dp, window: [5, 5], cost: sad}
    - {name: dp-zncc-5x5, engine: dp, window: [5, 5], cost: zncc}
    - {name: opencv-bm, engine: opencv-bm, window: [5, 5]}
    - {name: opencv-sgbm, engine: opencv-sgbm, window: [5, 5]}
    - {name: opencv-sgbm-hh, engine: opencv-sgbm, window: [5, 5], engine_options: {mode: hh}}
