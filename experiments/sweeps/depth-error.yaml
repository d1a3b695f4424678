name: depth-error
description: >-
  Depth error against distance for the depth-camera presets (docs/presets.md): a fronto-parallel
  0.8-albedo wall at 0.3 to 3 m (0.5 to 3 m for the D415 class, its working range), the
  preset's dot pattern, lenses, sensor and matching chain (engine depth-camera). Each distance
  at the preset's fixed exposure and with the exposure grown as distance squared (what an
  auto-exposure does: about 140 DN dots at every distance). `activestereo plot DIR --analysis
  depth-error` fits the model users know for these cameras, RMS depth error = z^2 x
  sub-pixel error / (focal px x baseline), and tables measured against model.
fixed:
  scene: wall
  seed: 0
points:
  - {rig: "preset:d435-like", wall_distance_m: 0.3}
  - {rig: "preset:d435-like", wall_distance_m: 0.4}
  - {rig: "preset:d435-like", wall_distance_m: 0.5}
  - {rig: "preset:d435-like", wall_distance_m: 0.7}
  - {rig: "preset:d435-like", wall_distance_m: 1.0}
  - {rig: "preset:d435-like", wall_distance_m: 1.5}
  - {rig: "preset:d435-like", wall_distance_m: 2.0}
  - {rig: "preset:d435-like", wall_distance_m: 2.5}
  - {rig: "preset:d435-like", wall_distance_m: 3.0}
  - {rig: "preset:d435-like", wall_distance_m: 0.3, exposure: 16}
  - {rig: "preset:d435-like", wall_distance_m: 0.4, exposure: 28.444}
  - {rig: "preset:d435-like", wall_distance_m: 0.5, exposure: 44.444}
  - {rig: "preset:d435-like", wall_distance_m: 0.7, exposure: 87.111}
  - {rig: "preset:d435-like", wall_distance_m: 1.0, exposure: 177.778}
  - {rig: "preset:d435-like", wall_distance_m: 1.5, exposure: 400}
  - {rig: "preset:d435-like", wall_distance_m: 2.0, exposure: 711.111}
  - {rig: "preset:d435-like", wall_distance_m: 2.5, exposure: 1111.111}
  - {rig: "preset:d435-like", wall_distance_m: 3.0, exposure: 1600}
  - {rig: "preset:d415-like", wall_distance_m: 0.5}
  - {rig: "preset:d415-like", wall_distance_m: 0.7}
  - {rig: "preset:d415-like", wall_distance_m: 1.0}
  - {rig: "preset:d415-like", wall_distance_m: 1.5}
  - {rig: "preset:d415-like", wall_distance_m: 2.0}
  - {rig: "preset:d415-like", wall_distance_m: 2.5}
  - {rig: "preset:d415-like", wall_distance_m: 3.0}
  - {rig: "preset:d415-like", wall_distance_m: 0.5, exposure: 44.444}
  - {rig: "preset:d415-like", wall_distance_m: 0.7, exposure: 87.111}
  - {rig: "preset:d415-like", wall_distance_m: 1.0, exposure: 177.778}
  - {rig: "preset:d415-like", wall_distance_m: 1.5, exposure: 400}
  - {rig: "preset:d415-like", wall_distance_m: 2.0, exposure: 711.111}
  - {rig: "preset:d415-like", wall_distance_m: 2.5, exposure: 1111.111}
  - {rig: "preset:d415-like", wall_distance_m: 3.0, exposure: 1600}
