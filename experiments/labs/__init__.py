"""Teaching labs: one notebook per lab kept as a jupytext percent-format script, and the
window / temporal sweeps.

``LABS`` lists them; ``activestereo lab list | run N | export N`` is the command line
(:mod:`experiments.cli.lab`), :mod:`experiments.labs.source` makes the teacher and
student versions from the one source, :mod:`experiments.labs.common` is what every lab
script shares and :mod:`experiments.labs.sweeps` holds the sweeps
(``activestereo lab sweep window|temporal``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["LabInfo", "LABS", "get_lab"]

HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class LabInfo:
    """One lab: ``number``, ``slug`` (its script's name without .py), ``title``, ``teaches``
    (one line for ``lab list``), ``figures`` (the PNG files it writes into its output
    folder) and ``needs`` (None when available, else what it waits for)."""

    number: int
    slug: str
    title: str
    teaches: str
    figures: tuple[str, ...] = ()
    needs: str | None = None

    @property
    def path(self) -> Path:
        """The lab's percent-format source."""
        return HERE / f"{self.slug}.py"

    @property
    def available(self) -> bool:
        return self.needs is None


LABS: tuple[LabInfo, ...] = (
    LabInfo(1, "lab01_windows", "Pixel vs window matching",
            "one pixel vs a window; window 3 vs 21 side by side; error and coverage against "
            "the window",
            ("lab01_pair.png", "lab01_window_3_vs_21.png", "lab01_window_sweep.png")),
    LabInfo(2, "lab02_costs", "Matching costs",
            "SAD, SSD, ZNCC and census when the right camera has another gain and offset",
            ("lab02_gain_offset.png", "lab02_cost_maps.png", "lab02_cost_scores.png")),
    LabInfo(3, "lab03_dsi", "The disparity-space image",
            "the DSI of one scanline and cost curves at chosen pixels; why ambiguity happens",
            ("lab03_illuminations.png", "lab03_dsi.png", "lab03_cost_curves.png")),
    LabInfo(4, "lab04_energy", "Energy minimisation",
            "winner-take-all, scanline DP (Potts, L1) and SGM; DP's streaks",
            ("lab04_maps.png", "lab04_energy.png")),
    LabInfo(5, "lab05_active", "Active vs passive",
            "textureless surfaces with and without a projected pattern",
            ("lab05_images.png", "lab05_maps.png", "lab05_contrast.png")),
    LabInfo(6, "lab06_patterns", "Pattern design",
            "De Bruijn, non-recurring and symmetric sequences; the uniqueness analysis; SNB vs "
            "Gray vs random with space-time stereo",
            ("lab06_patterns.png", "lab06_uniqueness.png", "lab06_spacetime_maps.png",
             "lab06_spacetime_sweep.png")),
    LabInfo(7, "lab07_motion", "Motion",
            "space-time windows on a moving object: where a longer window goes wrong",
            ("lab07_frames.png", "lab07_maps.png", "lab07_moving_vs_static.png")),
    LabInfo(8, "lab08_depth", "Depth from disparity",
            "Z = fB/d, the depth error against Z and the baseline, point clouds",
            ("lab08_depth_error.png", "lab08_baseline.png", "lab08_points.png")),
    LabInfo(9, "lab09_pipeline", "The pipeline",
            "corners vs their true projection, calibration vs the truth, rectified rows, "
            "triangulation from Q; what calibration errors cost in depth",
            ("lab09_board.png", "lab09_rectified.png", "lab09_depth.png", "lab09_budget.png")),
    LabInfo(10, "lab10_decoding", "Structured-light decoding",
            "a Gray code with inverse planes decoded into projector columns and triangulated, "
            "against the exact correspondences; frames against accuracy: Gray, phase shift, "
            "space-time SNB",
            ("lab10_frames.png", "lab10_columns.png", "lab10_frames_accuracy.png")),
)


def get_lab(number: int) -> LabInfo:
    """The lab numbered ``number``; ValueError naming the numbers there are."""
    for info in LABS:
        if info.number == number:
            return info
    raise ValueError(f"there is no lab {number}; pass one of "
                     f"{', '.join(str(i.number) for i in LABS)} (activestereo lab list)")
