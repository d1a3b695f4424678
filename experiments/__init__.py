"""The top floor: scoring (:mod:`experiments.evaluation`), the harness of points, sweeps and
benchmarks (:mod:`experiments.harness`), the paper's reproduction (:mod:`experiments.paper`),
calibration and the pipeline (:mod:`experiments.calibration`), the teaching labs
(:mod:`experiments.labs`) and the command line (:mod:`experiments.cli`)."""

from pathlib import Path

#: the shipped data the commands read (installed with the package): benchmark suites and
#: baselines, sweep files and their results, the reproduction's reference outputs
DATA = Path(__file__).resolve().parent
BENCHMARKS = DATA / "benchmarks"
SWEEPS = DATA / "sweeps"
REFERENCE = DATA / "reference"
