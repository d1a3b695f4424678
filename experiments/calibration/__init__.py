"""Calibration and the stereo pipeline on an unrectified rig: targets rendered as scenes
(:mod:`~experiments.calibration.targets`), corner detection
(:mod:`~experiments.calibration.detection`), OpenCV calibration and its errors against the truth
(:mod:`~experiments.calibration.calibrate`), the pipeline (calibrate, rectify, match,
triangulate, score: :mod:`~experiments.calibration.pipeline`), its error budget
(:mod:`~experiments.calibration.budget`) and its folder (:mod:`~experiments.calibration.report`).
Rectification itself is geometry: :mod:`sim.geometry.rectification`."""

from experiments.calibration.budget import error_budget
from experiments.calibration.calibrate import calibrate_camera, calibrate_rig, calibration_errors
from experiments.calibration.detection import detect_charuco, detect_corners
from experiments.calibration.pipeline import (
    PipelineResult,
    rectified_truth,
    run_pipeline,
    score_depth,
)
from experiments.calibration.report import write_pipeline
from experiments.calibration.targets import (
    CALIBRATION_TARGETS,
    BoardPose,
    CharucoTarget,
    CheckerBoard,
    board_poses,
    render_board_views,
)
from sim.geometry.rectification import Rectification, rectify_pair, triangulate

__all__ = ["CALIBRATION_TARGETS", "BoardPose", "CharucoTarget", "CheckerBoard", "PipelineResult",
           "Rectification", "board_poses", "calibrate_camera", "calibrate_rig",
           "calibration_errors", "detect_charuco", "detect_corners", "error_budget",
           "rectified_truth", "rectify_pair", "render_board_views", "run_pipeline", "score_depth",
           "triangulate", "write_pipeline"]
