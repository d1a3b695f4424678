name: small
description: >-
  The regression suite CI runs: the paper's patterns on the static and moving table, the wall,
  and the single-shot SNB on the corridor's sideways wall, at half resolution (320 x 240
  cameras), every engine, with OpenCV StereoBM / StereoSGBM as the speed reference.
  Under 10 s on a 2-core machine with a warm render cache, under a minute cold.
kind: engines
repeats: 5
fixed:
  scale: 0.5
  seed: 0
grid:
  case:
    - {name: wall-snb, scene: wall, pattern: snb}
    - {name: table-snb, scene: table, pattern: snb}
    - {name: table-random, scene: table, pattern: random}
    - {name: table-gray-wt6, scene: table, pattern: gray, wt: 6}
    - {name: moving-snb, scene: table-moving, pattern: snb, frames: 10, score_from: 6}
    - {name: slanted-single-shot, scene: slanted, pattern: single-shot}
  engine:
    - {name: spacetime-sad-5x3, engine: spacetime, window: [5, 3], cost: sad}
    - {name: spacetime-sgm-5x3, engine: spacetime-sgm, window: [5, 3]}
    - {name: bm-sad-5x5, engine: bm, window: [5, 5], cost: sad}
    - {name: bm-census-7x7, engine: bm, window: [7, 7], cost: census}
    - {name: sgm-5x5, engine: sgm, window: [5, 5]}
    - {name: dp-5x5, engine: dp, window: [5, 5]}
    - {name: opencv-bm, engine: opencv-bm, window: [5, 5]}
    - {name: opencv-sgbm, engine: opencv-sgbm, window: [5, 5]}
