"""The pipeline's folder: calibration.yaml (OpenCV FileStorage), rig_true.yaml, the board images,
rectified/ (a dataset folder with its true disparity), the disparity, the point cloud and
report.md / report.json."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from experiments.calibration.pipeline import PipelineResult
from sim.dataset.names import CALIB, DISP_LEFT, LEFT_FRAMES, RIGHT_FRAMES

__all__ = ["write_pipeline"]


def calibration_yaml(result: PipelineResult) -> str:
    """OpenCV FileStorage YAML of the estimate: image size, K1 D1 K2 D2 R T E F (as
    ``cv2.stereoCalibrate``), R1 R2 P1 P2 Q (``cv2.stereoRectify``), the rms errors, the
    views used and the mode."""
    import cv2

    c, r = result.calibration, result.rectification
    t = c.T.reshape(3)
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    e = tx @ c.R
    f = np.linalg.inv(c.right.K).T @ e @ np.linalg.inv(c.left.K)
    fs = cv2.FileStorage(".yaml", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    fs.write("image_width", c.image_size[0])
    fs.write("image_height", c.image_size[1])
    for key, value in (("K1", c.left.K), ("D1", c.left.dist.reshape(1, -1)), ("K2", c.right.K),
                       ("D2", c.right.dist.reshape(1, -1)), ("R", c.R), ("T", t.reshape(3, 1)),
                       ("E", e), ("F", f / f[2, 2]), ("R1", r.R1), ("R2", r.R2), ("P1", r.P1),
                       ("P2", r.P2), ("Q", r.Q)):
        fs.write(key, np.asarray(value, dtype=np.float64))
    fs.write("rms_left_px", c.left.rms)
    fs.write("rms_right_px", c.right.rms)
    fs.write("rms_stereo_px", c.rms)
    fs.write("baseline_m", c.baseline)
    fs.write("alpha", r.alpha)
    fs.write("n_views", len(c.views))
    fs.write("mode", c.mode)
    return fs.releaseAndGetString()


def _fmt(v, digits=3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}f}"


def projector_markdown(stage: dict) -> list[str]:
    """The projector section: its calibration against the truth and the depth through it."""
    e, s = stage["errors"], stage["settings"]
    lines = ["", "## The projector, calibrated from Gray-coded board views", "",
             f"The board at the same poses under the complementary Gray code of columns and rows "
             f"(stripes of {s['stripe_px']} projector px), decoded in the left view; each corner "
             f"put in projector px by the homography of the decoded pixels within "
             f"{s['window_px']} px (Moreno & Taubin 2012); cv2.calibrateCamera (one focal "
             "length, principal point at the centre, no distortion) and cv2.stereoCalibrate "
             f"(intrinsics fixed) over {e['views']} views: rms {e['rms_px']:.3f} px "
             f"(projector), {e['stereo_rms_px']:.3f} px (stereo).", "",
             "| parameter | true | estimated | error |", "|---|---:|---:|---:|",
             f"| focal (px) | {e['focal_true_px']:.3f} | {e['focal_px']:.3f} | "
             f"{100 * e['focal_rel']:+.3f} % |",
             f"| rotation, left camera -> projector (deg) | | | {e['rotation_deg']:.4f} |",
             f"| translation (mm) | {e['translation_true_mm']:.2f} long | | "
             f"{e['translation_mm']:.2f} |",
             f"| direction of T (deg) | | | {e['direction_deg']:.3f} |", "",
             f"Depth of the scene under {s['scene_pattern']}, its decoded left columns "
             "triangulated against the projector, over the left pixels that are lit and seen "
             "by both cameras:", "",
             "| through | coverage % | median abs relative | mean (mm) | rms (mm) |",
             "|---|---:|---:|---:|---:|"]
    for name, label in (("calibrated", "the calibrated camera and projector"),
                        ("exact", "the true rig")):
        d = stage["depth"][name]
        mean = None if d["mean_m"] is None else 1000 * d["mean_m"]
        rms = None if d["rms_m"] is None else 1000 * d["rms_m"]
        lines.append(f"| {label} | {100 * d['coverage']:.1f} | {_fmt(d['median_rel'], 5)} | "
                     f"{_fmt(mean, 2)} | {_fmt(rms, 2)} |")
    return lines


def report_markdown(result: PipelineResult) -> str:
    """The Markdown report: targets, calibration vs truth, error budget, depth bands."""
    e, s, d = result.errors, result.settings, result.depth
    lines = [f"# Stereo pipeline on an unrectified rig: {s['scene']}", ""]
    solve = ("with CALIB_FIX_INTRINSIC" if s["mode"] == "fix-intrinsic"
             else "refining intrinsics, distortion, R and T together")
    b = s["board"]
    kind = (f"ChArUco board ({b['dictionary']}, {1000 * b['marker_m']:g} mm markers) "
            if "dictionary" in b else "Board ")
    few = s.get("views_too_few_corners", 0)
    lines += [f"{kind}{b['cols']} x {b['rows']} inner corners, "
              f"{1000 * b['square_m']:g} mm squares, {s['n_poses']} seeded poses "
              f"(seed {s['seed']}), found in both images in {s['views_found']}"
              + (f" ({few} more with too few corners in both)" if few else "")
              + f", {s['views_rejected']} of them dropped as outliers; calibration "
              f"mode `{s['mode']}` (calibrateCamera: fx = fy, k1 k2 p1 p2, k3 = 0; then "
              f"stereoCalibrate {solve}); rectified with alpha {s['alpha']:g}; "
              f"{s['pattern']} patterns, "
              f"{s['engine']} engine, w_t = {s['wt']}, disparities 0..{s['max_disp'] - 1}.", ""]
    lines += ["## Targets", "", "| target | value | limit | met |", "|---|---:|---:|---|"]
    t = result.targets
    for cam in ("left", "right"):
        x = t[f"focal_{cam}"]
        lines.append(f"| focal length, {cam} | {x['value_percent']:+.3f} % | "
                     f"{x['limit_percent']:g} % | {'yes' if x['met'] else 'NO'} |")
    x = t["baseline"]
    lines.append(f"| baseline | {x['value_percent']:+.3f} % | {x['limit_percent']:g} % | "
                 f"{'yes' if x['met'] else 'NO'} |")
    x = t["depth"]
    lines.append(f"| depth rms / predicted, worst band | {_fmt(x['worst_band_ratio'], 2)} | "
                 f"{x['limit_ratio']:g} | {'yes' if x['met'] else 'NO'} |")
    lines += ["", "## Calibration against the truth", "",
              f"Reprojection rms: left {e['left']['rms_px']:.3f} px, right "
              f"{e['right']['rms_px']:.3f} px, stereo {e['rms_stereo_px']:.3f} px.", "",
              "| parameter | true | estimated | error |", "|---|---:|---:|---:|"]
    for cam in ("left", "right"):
        c = e[cam]
        lines.append(f"| {cam} focal (px) | {c['focal_px']['true']:.3f} | "
                     f"{c['focal_px']['estimated']:.3f} | {c['focal_error_percent']:+.3f} % |")
        pp = c["principal_point_px"]
        lines.append(f"| {cam} principal point (px) | ({pp['true'][0]:.2f}, {pp['true'][1]:.2f})"
                     f" | ({pp['estimated'][0]:.2f}, {pp['estimated'][1]:.2f}) | "
                     f"{c['principal_point_error_px']:.2f} px |")
        for k, v in c["distortion"].items():
            lines.append(f"| {cam} {k} | {v['true']:+.5f} | {v['estimated']:+.5f} | "
                         f"{v['error']:+.5f} |")
        lines.append(f"| {cam} distortion, largest shift over the image | | | "
                     f"{c['distortion_shift_px']:.3f} px |")
    b = e["baseline_m"]
    lines.append(f"| baseline (m) | {b['true']:.5f} | {b['estimated']:.5f} | "
                 f"{e['baseline_error_percent']:+.3f} % |")
    rx, ry, rz = e["rotation_error_xyz_deg"]
    lines.append(f"| rotation R (deg) | | | {e['rotation_error_deg']:.4f} (x {rx:+.4f}, "
                 f"y {ry:+.4f}, z {rz:+.4f}) |")
    lines.append(f"| direction of T (deg) | | | {e['translation_direction_error_deg']:.3f} |")
    zs = list(result.budget[0]["depth_rms_m"])
    lines += ["", "## What each calibration error does to depth", "",
              "True points at each depth (a grid over the left image), projected through the "
              "true cameras, rectified and triangulated with the truth except the one group "
              "taken from the estimate: rms depth error in mm (perfect matching), and the rms "
              "row error y_l - y_r of the true correspondences.", "",
              "| error | " + " | ".join(f"Z = {z} m" for z in zs) + " | rows (px) |",
              "|---|" + "---:|" * (len(zs) + 1)]
    for row in result.budget:
        lines.append(f"| {row['group']} | " + " | ".join(
            _fmt(1000 * row["depth_rms_m"][z], 2) for z in zs)
                     + f" | {_fmt(row['vertical_rms_px'], 3)} |")
    o = d["overall"]
    lines += ["", "## Depth: measured against what the disparity accuracy predicts", "",
              f"Scored pixels: {o['n_scored']} (the rectified left pixels whose true surface "
              f"both cameras see, lit); estimated {100 * o['coverage']:.1f} %; outliers "
              f"(|d_est - d_true| > {d['outlier_px']:g} px) {100 * o['outlier_share']:.2f} % "
              f"(left out below). Rectified f = {d['focal_px']:.2f} px, B = "
              f"{1000 * d['baseline_m']:.2f} mm. Predicted = rms of Z^2 / (f B) x (d_est - "
              "d_true); calibration mean and rms = of Z^2 / (f B) x (d_ideal - d_true), the "
              "error a perfect matcher would make (d_ideal = f B / Z).", "",
              "| depth band (m) | n | disparity rms (px) | predicted (mm) | measured rms (mm) "
              "| measured mean (mm) | calibration mean (mm) | calibration rms (mm) | rows rms "
              "(px) | measured / predicted |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for bnd in [*d["bands"], {"band_m": None, **o}]:
        band = bnd["band_m"]
        name = "all" if band is None else f"{band[0]:.2f} - {band[1]:.2f}"
        lines.append(f"| {name} | {bnd['n']} | {_fmt(bnd['disparity_rms_px'], 3)} | "
                     f"{_fmt(1000 * bnd['predicted_depth_rms_m'], 2)} | "
                     f"{_fmt(1000 * bnd['measured_depth_rms_m'], 2)} | "
                     f"{_fmt(1000 * bnd['measured_depth_mean_m'], 2)} | "
                     f"{_fmt(1000 * bnd['calibration_bias_m'], 2)} | "
                     f"{_fmt(1000 * bnd['calibration_rms_m'], 2)} | "
                     f"{_fmt(bnd['vertical_rms_px'], 3)} | {_fmt(bnd['ratio'], 2)} |")
    if result.projector is not None:
        lines += projector_markdown(result.projector)
    lines += ["", "## Files", "",
              "`calibration.yaml` (the estimate, OpenCV FileStorage), `rig_true.yaml` (the "
              "truth, a rig file), `board/im0|im1/NNNN.png` (calibration images), "
              "`rectified/im0|im1/NNNN.png` + `rectified/calib.txt` (the rectified pattern "
              "frames, a folder `activestereo match` reads) + `rectified/disp0GT.pfm` (the "
              "true rectified disparity: `activestereo eval rectified disparity.pfm` scores "
              "a map), `disparity.pfm` / "
              "`disparity.png`, `points.ply` (rectified left frame, m), `report.json`.", ""]
    return "\n".join(lines)


def write_pipeline(result: PipelineResult, out: str | Path) -> Path:
    """Write the pipeline folder (``docs/rig.md``, "The pipeline"); returns ``out``. Every
    file is written atomically; the folder is written file by file."""
    from experiments.evaluation.visualize import save_disparity_png
    from sim.io import (
        atomic_write_text,
        write_calib_txt,
        write_json,
        write_pfm,
        write_ply,
        write_png,
    )

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    counts = {"board": len(result.board_views), "rectified": len(result.rectified[0])}
    for folder, n in counts.items():  # frames of an earlier, longer run would be stale
        for view in (LEFT_FRAMES, RIGHT_FRAMES):
            for old in (out / folder / view).glob("[0-9][0-9][0-9][0-9].png"):
                if int(old.stem) >= n:
                    old.unlink()
    atomic_write_text(out / "calibration.yaml", calibration_yaml(result))
    result.rig.write_opencv_yaml(out / "rig_true.yaml")
    for k, (a, b) in enumerate(result.board_views):
        write_png(out / "board" / LEFT_FRAMES / f"{k:04d}.png", a)
        write_png(out / "board" / RIGHT_FRAMES / f"{k:04d}.png", b)
    for view, stack in zip((LEFT_FRAMES, RIGHT_FRAMES), result.rectified, strict=True):
        for k, img in enumerate(stack):
            write_png(out / "rectified" / view / f"{k:04d}.png",
                      np.clip(np.round(img * 255), 0, 255).astype(np.uint8))
    write_calib_txt(out / "rectified" / CALIB,
                    result.rectification.calib(result.settings["max_disp"]))
    # the true rectified correspondence x_l - x_r (pipeline.rectified_truth), INF where the
    # surface point is not seen by both cameras: `eval rectified disparity.pfm` scores a map
    truth = np.where(result.truth["valid"], result.truth["disparity"], np.inf)
    write_pfm(out / "rectified" / DISP_LEFT, truth.astype(np.float32))
    write_pfm(out / "disparity.pfm", result.disparity)
    save_disparity_png(out / "disparity.png", result.disparity, vmin=0,
                       vmax=result.settings["max_disp"], title="rectified disparity [px]")
    ok = np.isfinite(result.points).all(-1)
    grey = np.clip(np.round(result.rectified[0][0] * 255), 0, 255).astype(np.uint8)[ok]
    write_ply(out / "points.ply", result.points[ok], np.repeat(grey[:, None], 3, 1),
                     comment="rectified left camera frame of the estimated calibration, metres")
    write_json(out / "report.json", result.report())
    atomic_write_text(out / "report.md", report_markdown(result))
    return out
