# Tolerances of the CI comparison (.ci/run): the accuracy defaults of `activestereo compare`,
# and a looser speed tolerance. On a shared 2-core VM one core is sometimes taken for a second
# or more; numba's parallel loops (static schedule) then run at one thread's speed while
# OpenCV's (dynamic schedule) do not, so an engine's time ratio to OpenCV SGBM can double with
# no change in the code (measured: 1.47x -> 2.51x for sgm 5x5 on table-snb, two runs a minute
# apart). 1.5 fails a ratio 2.5x the baseline's: a real slowdown, not a busy core.
# The ratio to OpenCV SGBM only, as before the bench kinds (StereoBM is timed too).
speed: {ratio: 1.5, references: [opencv-sgbm]}
