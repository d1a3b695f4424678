# Stop motion: a sphere rolling right with per-frame steps, a box following explicit poses.
# Frame k places an object at its frame-0 pose moved by k steps; rotations turn about the
# object's own origin (its pose translation). `poses` lists give every frame's full pose.
name: moving-object
description: sphere moving 1 cm/frame right, box on explicit per-frame poses, wall at 1.8 m
frames: 6
objects:
  - name: wall
    plane: {size: [4.5, 3.5]}
    albedo: 0.8
    pose: {translation: [0.137, 0.071, 1.8]}
  - name: ball
    sphere: {radius: 0.06, subdivisions: 4}
    albedo: 0.7
    pose: {translation: [-0.15, 0.05, 1.3]}
    motion: {translate_per_frame: [0.01, 0.0, 0.0], rotate_per_frame_deg: [0, 0, 5]}
  - name: box
    box: {size: [0.1, 0.1, 0.1]}
    albedo: 0.2
    motion:
      poses:                            # one per frame (frames: 6); the first is frame 0
        - {translation: [0.20, -0.10, 1.50]}
        - {translation: [0.20, -0.10, 1.49], rotation_deg: [0, 3, 0]}
        - {translation: [0.20, -0.10, 1.48], rotation_deg: [0, 6, 0]}
        - {translation: [0.20, -0.10, 1.47], rotation_deg: [0, 9, 0]}
        - {translation: [0.20, -0.10, 1.46], rotation_deg: [0, 12, 0]}
        - {translation: [0.20, -0.10, 1.45], rotation_deg: [0, 15, 0]}
