# Tolerances of the CI comparison (.ci/run): the accuracy defaults of `activestereo compare`,
# and a speed tolerance of x1.75 on the ratio to OpenCV SGBM of the same rounds, judged after
# each case's shared shift is taken out and beyond the measured noise (docs/benchmarks.md).
# Measured on this 2-core machine: ten pairs of back-to-back `bench small` runs gave no speed
# verdict at x1.75 (at x1.5 one pair in four called SGM, whose two threads meet three times a
# row, 1.56x slower); a deliberate 2x slowdown (ACTIVESTEREO_BENCH_SLOWDOWN) of sgm-5x5 was
# caught in 6 of 6 cases, of bm-sad-5x5 in 5 of 6. CI re-times a case with a speed verdict twice
# (compare --recheck 2) and keeps the verdict only when both re-timings repeat it.
speed: {ratio: 0.75, references: [opencv-sgbm]}
