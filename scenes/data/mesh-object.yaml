# A mesh file (a torus modelled in millimetres) standing in front of a wall, next to a box.
name: mesh-object
description: torus mesh file (PLY, millimetres -> scale 0.001) and a box before a wall at 2.0 m
objects:
  - name: wall
    plane: {size: [4.5, 3.5]}           # a plane faces -z (towards the cameras) unrotated
    albedo: 0.8
    pose: {translation: [0.137, 0.071, 2.0]}
  - name: torus
    mesh: {path: torus-mm.ply, scale: 0.001}   # path relative to this file
    albedo: 0.6
    pose:
      translation: [-0.12, 0.0, 1.45]
      axis: [1, 0, 0]                   # axis-angle form
      angle_deg: 70
  - name: dark-box
    box: {size: [0.15, 0.2, 0.1]}
    albedo: 0.15
    pose:
      matrix:                           # 4x4 rigid transform: 30 deg about y, at (0.2, 0.05, 1.7)
        - [0.8660254, 0.0, 0.5, 0.2]
        - [0.0, 1.0, 0.0, 0.05]
        - [-0.5, 0.0, 0.8660254, 1.7]
        - [0.0, 0.0, 0.0, 1.0]
