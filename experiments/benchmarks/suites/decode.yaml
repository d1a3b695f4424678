name: decode
description: >-
  The structured-light decoder against OpenCV contrib's GrayCodePattern.decode in the same run:
  a synthetic 640 x 480 pair of a 1024 x 768 projector's complementary Gray set (10 column and
  10 row planes with their inverses, black, white; 42 frames a view), interleaved rounds, the
  first call excluded; target: ours at most as slow (ratio <= 1, medians and minima). Seconds.
kind: decode
repeats: 9              # rounds; each decodes the pair once with each decoder
settings:
  width: 640
  height: 480
  projector_width: 1024
  projector_height: 768
  noise_dn: 2.0
  seed: 0
