# Passive-stereo lab: procedural albedo textures (the built-in scenes are textureless).
name: textured-stereo
description: noise-textured wall at 2.2 m, checker box, striped cylinder, noisy tilted plane
objects:
  - name: wall
    plane: {size: [5.0, 3.8]}
    albedo: 0.8
    texture: {type: noise, scale: 200, seed: 1, contrast: 0.8, resolution: [1280, 972]}
    pose: {translation: [0.137, 0.071, 2.2]}
  - name: checker-box
    box: {size: [0.3, 0.3, 0.3]}
    albedo: 0.7
    texture: {type: checker, scale: 6, contrast: 0.7, resolution: 256}   # projected along z
    pose: {translation: [-0.3, 0.1, 1.6], rotation_deg: [0, 20, 0]}
  - name: striped-post
    cylinder: {radius: 0.05, height: 0.6, segments: 48}
    albedo: 0.7
    texture: {type: stripes, scale: 12, contrast: 1.0, resolution: 256}
    pose: {translation: [0.25, 0.0, 1.3], rotation_deg: [90, 0, 0]}     # axis along y
  - name: tilted-plane
    plane: {size: [0.5, 0.4]}
    albedo: 0.6
    texture: {type: noise, scale: 40, seed: 2, contrast: 0.6, resolution: 512}
    pose: {translation: [0.05, -0.3, 1.9], rotation_deg: [-20, 30, 0]}
