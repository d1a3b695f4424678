name: depth-cameras
description: >-
  What a depth camera's dot projector buys, on the D435-class preset (docs/presets.md): one
  frame of its dots against one frame of the single-shot SNB stripes and against passive
  stereo (projector off), each matched by the camera's own chain (engine depth-camera: census
  7x7, 4-path SGM, L/R check, median) and by OpenCV's SGBM on the same images; space-time
  stereo over a moving dot pattern (3 dot images, w_t = 3) beside space-time SNB; and the
  dots under rising ambient infrared (room light to sunlight), whose contrast falls. On
  `table`, `corner` and `materials` (path-traced: gloss, metal, glass). `activestereo plot
  DIR --analysis depth-cameras` tables correct %, coverage and depth RMS.
fixed:
  rig: "preset:d435-like"
  seed: 0
points:
  - {scene: table}
  - {scene: corner}
  - {scene: materials}
grid:
  setup:
    - {name: dots, pattern: dots, engine: depth-camera}
    - {name: dots-sgbm, pattern: dots, engine: opencv-sgbm, window: [7, 7]}
    - {name: single-shot, pattern: single-shot, engine: depth-camera}
    - {name: single-shot-sgbm, pattern: single-shot, engine: opencv-sgbm, window: [7, 7]}
    - {name: passive, pattern: none, engine: depth-camera}
    - {name: passive-sgbm, pattern: none, engine: opencv-sgbm, window: [7, 7]}
    - name: dots-spacetime
      pattern: dots
      pattern_options: {n_planes: 3}   # the preset's dots, three images of them
      engine: spacetime
      wt: 3
    - {name: snb-spacetime, pattern: snb, engine: spacetime, wt: 3}
    - {name: dots-ambient-40, pattern: dots, engine: depth-camera, ambient: 40}
    - {name: dots-ambient-100, pattern: dots, engine: depth-camera, ambient: 100}
    - {name: dots-ambient-200, pattern: dots, engine: depth-camera, ambient: 200}
