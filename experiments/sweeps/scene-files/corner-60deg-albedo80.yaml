# two albedo-0.8 walls meeting at 60 degrees in a vertical line at 1.8 m, concave towards the cameras (0.8 m wide): the built-in corner's interreflection made stronger
# made for experiments/sweeps/interreflection.yaml (which names it relative to itself)
name: corner-60deg-albedo80
description: 'two albedo-0.8 walls meeting at 60 degrees in a vertical line at 1.8
  m, concave towards the cameras (0.8 m wide): the built-in corner''s interreflection
  made stronger'
objects:
- name: wall-left
  plane:
    size:
    - 0.802
    - 2.4
  albedo: 0.8
  pose:
    translation:
    - -0.1492
    - 0.031
    - 1.454455864
    rotation_deg:
    - 0
    - -60.0
    - 0
- name: wall-right
  plane:
    size:
    - 0.802
    - 2.4
  albedo: 0.8
  pose:
    translation:
    - 0.2498
    - 0.031
    - 1.454455864
    rotation_deg:
    - 0
    - 60.0
    - 0
