# two albedo-0.95 walls meeting at 90 degrees in a vertical line at 1.8 m, concave towards the cameras (1.13 m wide): the built-in corner's interreflection made stronger
# made for experiments/sweeps/interreflection.yaml (which names it relative to itself)
name: corner-90deg-albedo95
description: 'two albedo-0.95 walls meeting at 90 degrees in a vertical line at 1.8
  m, concave towards the cameras (1.13 m wide): the built-in corner''s interreflection
  made stronger'
objects:
- name: wall-left
  plane:
    size:
    - 1.132
    - 2.4
  albedo: 0.95
  pose:
    translation:
    - -0.348508225
    - 0.031
    - 1.401191775
    rotation_deg:
    - 0
    - -45.0
    - 0
- name: wall-right
  plane:
    size:
    - 1.132
    - 2.4
  albedo: 0.95
  pose:
    translation:
    - 0.449108225
    - 0.031
    - 1.401191775
    rotation_deg:
    - 0
    - 45.0
    - 0
