name: stereo
description: >-
  The stereo engines against OpenCV (StereoBM and the three StereoSGBM modes) in the same run,
  on a synthetic textured pair (random 8-bit texture, piecewise-planar disparity 8..58 px) at
  640 x 480 with 64 disparities: interleaved rounds, the first call excluded, the speed targets
  of block_match, spacetime_match and sgm; peak memory at 640 x 480 x 128, each engine in a
  fresh interpreter. About a minute on a 2-core machine. (Was python -m
  experiments.bench_stereo.)
kind: stereo
repeats: 7              # rounds; every engine runs once per round
settings:
  width: 640
  height: 480
  ndisp: 64
  frames: 16            # of the spacetime_sequence runs
  engines: null         # every engine of experiments.harness.benchmarks.stereo
  memory: true
  memory_width: 640
  memory_height: 480
  memory_ndisp: 128
