name: full
description: >-
  The full-size suite (640 x 480 cameras, 1024 x 768 projector): every pattern family of the
  paper on the static and moving table, the hand (thin structures), the wall and the slanted
  corridor, passive stereo on the textured wall, every engine, with OpenCV StereoBM /
  StereoSGBM as the speed reference. About 15 minutes on a 2-core machine with a cold cache.
kind: engines
repeats: 5
fixed:
  scale: 1.0
  seed: 0
grid:
  case:
    - {name: wall-snb, scene: wall, pattern: snb}
    - {name: wall-textured-passive, scene: wall-textured, pattern: none, ambient: 150}
    - {name: table-snb, scene: table, pattern: snb}
    - {name: table-random, scene: table, pattern: random}
    - {name: table-gray-wt3, scene: table, pattern: gray}
    - {name: table-gray-wt6, scene: table, pattern: gray, wt: 6}
    - {name: table-single-shot, scene: table, pattern: single-shot}
    - {name: hand-snb, scene: hand, pattern: snb}
    - {name: moving-snb, scene: table-moving, pattern: snb, frames: 13, score_from: 6}
    - {name: moving-random, scene: table-moving, pattern: random, frames: 13, score_from: 6}
    - {name: slanted-snb, scene: slanted, pattern: snb}
    - {name: slanted-single-shot, scene: slanted, pattern: single-shot}
    - {name: slanted-single-shot-off-baseline, scene: slanted, pattern: single-shot,
       projector_offset: [0.0, -0.08, 0.0]}
  engine:
    - {name: spacetime-sad-5x3, engine: spacetime, window: [5, 3], cost: sad}
    - {name: spacetime-zncc-5x3, engine: spacetime, window: [5, 3], cost: zncc}
    - {name: spacetime-sgm-5x3, engine: spacetime-sgm, window: [5, 3]}
    - {name: bm-sad-5x5, engine: bm, window: [5, 5], cost: sad}
    - {name: bm-census-7x7, engine: bm, window: [7, 7], cost: census}
    - {name: sgm-5x5, engine: sgm, window: [5, 5]}
    - {name: dp-5x5, engine: dp, window: [5, 5]}
    - {name: opencv-bm, engine: opencv-bm, window: [5, 5]}
    - {name: opencv-sgbm, engine: opencv-sgbm, window: [5, 5]}
