"""The paper's experiments in simulation: Table I, Fig. 1, Fig. 7, Fig. 8f, Fig. 9 and the
off-baseline observation, with exact rendered ground truth instead of a hand-made mask.

This module computes; :mod:`experiments.paper.report` presents (claims, Table I, figures through
:mod:`experiments.paper.figures`, report.html). Every setting is checked before any work
(:func:`check_inputs`). Every stage writes its numbers atomically to
``<out>/stages/<stage>.json`` together with a hash of everything that made them (not the
output folder, so a copied folder resumes); a rerun (or a run resumed after an interruption)
skips the stages whose hash matches and whose files exist. A stage that fails does not stop
the others: the report is written for what finished and names what is missing. Renders are
cached by :mod:`sim.cache`.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

import scenes
from experiments.evaluation import metrics, visualize
from experiments.evaluation.pointcloud import disparity_to_ply, disparity_to_points, render_points
from experiments.evaluation.regions import gt_arrays, moving_mask, sideways_mask
from experiments.harness.point import patterns_for_rig, to_float
from experiments.harness.stages import StageStore, code_fingerprint
from experiments.paper import claims as paper_claims
from experiments.paper import report
from experiments.paper.config import ReproduceConfig, check_inputs, first_scored_frame
from experiments.paper.figures import pattern_label
from sim.capture import Capture
from sim.dataset import dataset_files, write_dataset
from sim.geometry import Rig
from sim.io import link_identical_files, write_pfm, write_png
from sim.patterns import PatternSet
from sim.render import RenderSettings, render_capture
from sim.sensor import SensorModel
from stereo import block_match, spacetime_match, spacetime_sequence

__all__ = ["ReproduceIncomplete", "reproduce"]

VERSION = 1  # bump when a stage's computation changes, so stale stage results are redone


def _capture(scene_name: str, rig: Rig, images: PatternSet | None, n_frames: int,
             config: ReproduceConfig, seed, sensor: SensorModel | None = None,
             frames: int | None = None) -> Capture:
    scene = scenes.load_scene(scene_name, frames=frames)
    return render_capture(scene, rig, images, n_frames=n_frames,
                          sensor=sensor or config.sensor, seed=seed, cache=config.cache,
                          settings=RenderSettings(optics=config.optics))


def _scores(est: np.ndarray, gt_disp: np.ndarray, mask: np.ndarray, rig: Rig) -> dict:
    """The Table I cell: ETH3D/Middlebury numbers over the evaluated mask (mask == 255)."""
    res = metrics.evaluate_disparity(est, gt_disp, mask, calib=rig.calib())["nonocc"]
    keep = ("coverage", "rms", "avgerr", "bad_0_5", "bad_1_0", "bad_2_0", "bad_4_0",
            "invalid", "totbad_1_0", "a90", "d1", "depth_rms_m", "n_evaluated", "n_estimated")
    return {k: res[k] for k in keep if k in res}


def _dataset_files(out: Path, dataset: Path) -> list[str]:
    """Every file of the dataset folder ``dataset``, relative to ``out`` (a stage lists them,
    so a damaged dataset recomputes the stage that wrote it)."""
    rel = dataset.relative_to(out)
    return [str(rel / name) for name in dataset_files(dataset)]


def _match_st(left: np.ndarray, right: np.ndarray, rig: Rig, config: ReproduceConfig,
              wt: int) -> np.ndarray:
    wx, wy = config.window
    return spacetime_match(left, right, rig.ndisp, window=(wx, wy, wt), lr_check=True,
                           lr_tolerance=config.lr_tolerance, subpixel=True)


# --------------------------------------------------------------------------------------------
# Stages
# --------------------------------------------------------------------------------------------

def _stage_static(out: Path, rig: Rig, config: ReproduceConfig, family: str):
    """Static scene: per w_t the trial-0 map's scores, and the stddev over trials."""
    wt_max = max(config.wt)
    images = patterns_for_rig(family, rig, stripe_px=config.stripe_px, seed=config.seed)
    cap = _capture(config.scene, rig, images, wt_max, config, seed=(config.seed, 0))
    gt, mask = gt_arrays(cap, 0)
    ds = write_dataset(cap, out / "datasets" / f"static-{family}", projector_gt=False)
    files = _dataset_files(out, ds)
    # the trial-0 maps are scored; the spread over trials is streamed (memory does not grow
    # with the trials)
    first_maps, spread = {}, {wt: metrics.RunningDisparityStats() for wt in config.wt}
    for trial in tqdm(range(config.trials), desc=f"static {family}", unit="trial",
                      leave=False):
        c = cap if trial == 0 else cap.redraw(seed=(config.seed, trial))
        left, right = to_float(c.left), to_float(c.right)
        for wt in config.wt:
            disp = _match_st(left[:wt], right[:wt], rig, config, wt)
            spread[wt].add(disp)
            first_maps.setdefault(wt, disp)
    cells = {}
    for wt in config.wt:
        name = f"maps/static/{family}_wt{wt}.pfm"
        write_pfm(out / name, first_maps[wt])
        files.append(name)
        cell = _scores(first_maps[wt], gt, mask, rig)
        cell["stddev"] = spread[wt].std_over_trials(mask == 255)
        cell["map"] = name
        cell["dataset"] = str(ds.relative_to(out))
        if wt == 3:
            err = f"figures/error_static_{family}_wt3.png"
            gt_eval = np.where(mask == 255, gt, np.nan)
            visualize.save_error_png(out / err, first_maps[wt], gt_eval, limit=2.0,
                                     title=f"static {pattern_label(family)}, w_t = 3: "
                                           "estimate - GT (evaluated mask)")
            files.append(err)
            cell["error_map"] = err
        cells[str(wt)] = cell
    return cells, files


def _stage_dynamic(out: Path, rig: Rig, config: ReproduceConfig, family: str):
    """Dynamic scene: per w_t the pooled scores over the scored frames, and each frame's."""
    images = patterns_for_rig(family, rig, stripe_px=config.stripe_px, seed=config.seed)
    n = config.frames
    cap = _capture(config.dynamic_scene, rig, images, n, config, seed=(config.seed, 1000),
                   frames=n)
    ds = write_dataset(cap, out / "datasets" / f"dynamic-{family}", projector_gt=False)
    left, right = to_float(cap.left), to_float(cap.right)
    first = first_scored_frame(config.wt)
    scored = list(range(first, n))
    moving = {f: moving_mask(cap, f, first + 1) for f in scored}
    files = _dataset_files(out, ds)
    cells = {}
    for wt in tqdm(config.wt, desc=f"dynamic {family}", unit="w_t", leave=False):
        wx, wy = config.window
        seq = spacetime_sequence(left, right, rig.ndisp, window=(wx, wy, wt), lr_check=True,
                                 lr_tolerance=config.lr_tolerance, subpixel=True)
        per_frame = {}
        ests, gts, masks = [], [], []
        for f in scored:
            gt, mask = gt_arrays(cap, f)
            name = f"maps/dynamic/{family}_wt{wt}/{f:04d}.pfm"
            write_pfm(out / name, seq[f])
            files.append(name)
            per_frame[str(f)] = dict(_scores(seq[f], gt, mask, rig), map=name)
            ests.append(seq[f])
            gts.append(gt)
            masks.append(mask)
        keys = ("coverage", "rms", "avgerr", "bad_1_0", "totbad_1_0", "invalid", "n_evaluated",
                "n_estimated")
        pooled = metrics.evaluate_frames(np.stack(ests), np.stack(gts), np.stack(masks),
                                         calib=rig.calib())["nonocc"]
        cell = {k: pooled[k] for k in keys}
        region = metrics.evaluate_frames(np.stack(ests), np.stack(gts),
                                         np.stack([moving[f] for f in scored]),
                                         calib=rig.calib())["nonocc"]
        cell["moving_region"] = {k: region[k] for k in keys}
        cell.update(frames=per_frame, dataset=str(ds.relative_to(out)),
                    aggregation=f"pooled over the pixels of frames {scored[0]}..{scored[-1]}")
        cells[str(wt)] = cell
    return cells, files


def _stage_fig1(out: Path, rig: Rig, config: ReproduceConfig):
    """Fig. 1: block stereo, passive (ambient only) vs the single-shot SNB pattern."""
    single = patterns_for_rig("single-shot", rig, stripe_px=config.stripe_px, seed=config.seed)
    dark = None  # the projector off
    passive_sensor = replace(config.sensor, ambient=config.passive_ambient)
    results, files = {}, []
    for name, images, sensor in (("passive", dark, passive_sensor),
                                 ("single_shot", single, config.sensor)):
        cap = _capture(config.scene, rig, images, 1, config, seed=(config.seed, 2000),
                       sensor=sensor)
        gt, mask = gt_arrays(cap, 0)
        left, right = to_float(cap.left[0]), to_float(cap.right[0])
        disp = block_match(left, right, rig.ndisp, window=config.block_window, lr_check=True,
                           lr_tolerance=config.lr_tolerance, subpixel=True)
        ds = write_dataset(cap, out / "datasets" / f"fig1-{name}", projector_gt=False)
        pfm = f"maps/fig1/{name}.pfm"
        write_pfm(out / pfm, disp)
        png = f"figures/fig1_{name}.png"
        vmin, vmax = rig.disparity_range()
        visualize.save_disparity_png(out / png, disp, vmin=vmin, vmax=vmax,
                                     title=f"Fig. 1 {name.replace('_', '-')}: block stereo "
                                           f"{config.block_window[0]}x{config.block_window[1]}")
        cam = f"figures/fig1_{name}_left.png"
        write_png(out / cam, cap.left[0])
        files += [pfm, png, cam, *_dataset_files(out, ds)]
        results[name] = dict(_scores(disp, gt, mask, rig), map=pfm, figure=png, image=cam,
                             dataset=str(ds.relative_to(out)))
    return results, files


def _offbaseline_entry(out: Path, config: ReproduceConfig, tag: str, offset) -> tuple:
    """Single-shot SNB (block stereo) and space-time SNB (w_t = 3) with the projector moved by
    ``offset`` (metres), scored on the wall facing sideways; returns (entry, files)."""
    r = Rig.default(config.scale, projector_offset=offset)
    single = patterns_for_rig("single-shot", r, stripe_px=config.stripe_px, seed=config.seed)
    entry, files = {"projector_offset_m": [float(v) for v in offset]}, []
    cap = _capture(config.scene_offbaseline, r, single, 1, config, seed=(config.seed, 3000))
    gt, _ = gt_arrays(cap, 0)
    side = sideways_mask(cap)
    disp = block_match(to_float(cap.left[0]), to_float(cap.right[0]), r.ndisp,
                       window=config.block_window, lr_check=True,
                       lr_tolerance=config.lr_tolerance, subpixel=True)
    name = f"maps/offbaseline/{tag}_single_shot.pfm"
    write_pfm(out / name, disp)
    files.append(name)
    entry["single_shot"] = dict(_scores(disp, gt, side, r), map=name)
    snb = patterns_for_rig("snb", r, stripe_px=config.stripe_px, seed=config.seed)
    cap = _capture(config.scene_offbaseline, r, snb, 3, config, seed=(config.seed, 3001))
    disp = _match_st(to_float(cap.left), to_float(cap.right), r, config, 3)
    name = f"maps/offbaseline/{tag}_spacetime_snb_wt3.pfm"
    write_pfm(out / name, disp)
    files.append(name)
    entry["spacetime"] = dict(_scores(disp, gt, side, r), map=name)
    entry["sideways_pixels"] = int((side == 255).sum())
    return entry, files


def _stage_offbaseline(out: Path, rig: Rig, config: ReproduceConfig):
    """The projector on and off the baseline (the claim), and a sweep of vertical offsets
    (informative only: the claim is decided at ``config.projector_offset_off``)."""
    results, files = {}, []
    for tag, offset in (("on_baseline", (0.0, 0.0, 0.0)),
                        ("off_baseline", config.projector_offset_off)):
        results[tag], f = _offbaseline_entry(out, config, tag, offset)
        files += f
    sweep = []
    for dy in config.offset_sweep_m:
        entry, f = _offbaseline_entry(out, config, f"sweep_dy{dy:+.2f}", (0.0, -dy, 0.0))
        sweep.append(entry)
        files += f
    results["sweep"] = sweep
    return results, files


def _stage_cloud(out: Path, rig: Rig, config: ReproduceConfig):
    """Fig. 8f: a point cloud of thin structures reconstructed with SNB, w_t = 3."""
    snb = patterns_for_rig("snb", rig, stripe_px=config.stripe_px, seed=config.seed)
    cap = _capture(config.scene_cloud, rig, snb, 3, config, seed=(config.seed, 4000))
    gt, mask = gt_arrays(cap, 0)
    disp = _match_st(to_float(cap.left), to_float(cap.right), rig, config, 3)
    pfm, ply, png = "maps/fig8f_snb_wt3.pfm", "figures/fig8f_points.ply", "figures/fig8f.png"
    write_pfm(out / pfm, disp)
    disparity_to_ply(out / ply, disp, rig.calib(), image=cap.left[0])
    vmin, vmax = rig.disparity_range()
    visualize.save_disparity_png(out / png, disp, vmin=vmin, vmax=vmax,
                                 title=f"Fig. 8: {config.scene_cloud}, SNB, w_t = 3")
    points, _ = disparity_to_points(disp, rig.calib())
    view = "figures/fig8f_points.png"
    write_png(out / view, render_points(points, splat=max(1, round(2 * config.scale))))
    return (dict(_scores(disp, gt, mask, rig), map=pfm, ply=ply, figure=png, view=view),
            [pfm, ply, png, view])


# --------------------------------------------------------------------------------------------
# Checks before any work
# --------------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------------
# Driver
# --------------------------------------------------------------------------------------------

class ReproduceIncomplete(RuntimeError):
    """Some stages (or figures) did not finish; the partial report is written.

    ``result``: what :func:`reproduce` returns for a full run, for the finished parts;
    ``missing``: {"what", "reason"} of every missing part; ``report``: report.html's path.
    (A run stopped with Ctrl-C raises KeyboardInterrupt instead, and writes no report.)
    """

    def __init__(self, message: str, *, result: dict, missing: list[dict], report: Path):
        super().__init__(message)
        self.result = result
        self.missing = missing
        self.report = report


def stripe_setup(config: ReproduceConfig, rig: Rig) -> dict:
    """{"stripe_px" (projector px), "stripe_camera_px", "warning" (None where the claims sweep
    found the claims stable: :func:`experiments.paper.claims.setup_warning`)} of the run."""
    stripe = patterns_for_rig("snb", rig, stripe_px=config.stripe_px).stripe_px
    camera = stripe * rig.left.f / rig.projector.focal
    return {"stripe_px": int(stripe), "stripe_camera_px": float(camera),
            "warning": paper_claims.setup_warning(config.scale, camera,
                                                  rig.left.f / rig.projector.focal)}


def _table_meta(config: ReproduceConfig, rig: Rig) -> dict:
    """Table I's ``meta``: scenes, resolution, mask, aggregation, engine and the config."""
    from sim.backend import variant

    wx, wy = config.window
    return {
        "scene": config.scene, "dynamic_scene": config.dynamic_scene,
        "resolution": f"{rig.left.width}x{rig.left.height}",
        "mask": "evaluated = non-occluded and lit by the projector (mask0nocc.png == 255)",
        "thresholds": [0.5, 1.0, 2.0, 4.0],
        "aggregation": (f"static: the trial-0 map of each cell (stddev over {config.trials} "
                        "noise trials); dynamic: pooled over the pixels of the scored frames"),
        "engine": (f"space-time SAD {wx}x{wy}xw_t, {rig.ndisp} disparities, L/R check "
                   f"(tolerance {config.lr_tolerance:g} px), sub-pixel"),
        "patterns": list(config.patterns), "wt": list(config.wt),
        "trials": config.trials, "frames": config.frames,
        "mitsuba_variant": variant(), "config": config.to_dict(),
    }


PAIRS_FILE = "pairs.txt"


def write_pairs_file(out: Path, static: dict, dynamic: dict, fig1: dict | None) -> Path:
    """Write ``out/pairs.txt``: each dataset of the run with its maps, relative to ``out``,
    so ``activestereo eval --pairs out/pairs.txt`` rescores them (docs/evaluation.md)."""
    from sim.io import atomic_write_text

    lines = ["# activestereo eval --pairs pairs.txt --region nonocc: each dataset, then its maps"]
    for kind, cells in (("static", static), ("dynamic", dynamic)):
        for family in cells:
            maps = (f"maps/static/{family}_wt*.pfm" if kind == "static"
                    else f"maps/dynamic/{family}_wt*")
            lines.append(f"datasets/{kind}-{family} {maps}")
    for name in (fig1 or {}):
        lines.append(f"datasets/fig1-{name} maps/fig1/{name}.pfm")
    return atomic_write_text(out / PAIRS_FILE, "\n".join(lines) + "\n")


SHARP_FOLDER = "sharp"


def _link_identical_datasets(out: Path) -> None:
    """The ground truth every capture of one scene shares (each pattern's dataset, and the
    sharp twin's) kept once on disk: each dataset folder stays complete, its identical files
    hard links of one another."""
    linked, saved = link_identical_files([out / "datasets", out / SHARP_FOLDER / "datasets"])
    if linked:
        tqdm.write(f"[reproduce] {linked} dataset files are byte-identical to another "
                   f"dataset's (the same scene's ground truth): hard-linked, "
                   f"{saved / 2**20:.0f} MiB saved")


def _sharp_comparison(out: Path, config: ReproduceConfig, stages: StageStore) -> dict | None:
    """The same reproduction with sharp optics in ``out/sharp/`` (its own stages, reused when
    done): {"label", "folder", "table", "claims"} for the report, or None (noted among the
    missing parts of ``stages``) when it did not finish."""
    tqdm.write(f"[reproduce] the same run with sharp optics, for comparison: "
               f"{out / SHARP_FOLDER}")
    sharp = replace(config, out=str(out / SHARP_FOLDER), optics=None, sharp_comparison=False)
    try:
        result = reproduce(sharp)
    except ReproduceIncomplete as exc:
        stages.missing.append({"stage": SHARP_FOLDER, "what": "the comparison with sharp optics",
                               "reason": f"incomplete: {exc}"})
        return None
    return {"label": "sharp optics", "folder": SHARP_FOLDER, "table": result["table"],
            "claims": result["claims"]}


def reproduce(config: ReproduceConfig | None = None) -> dict:
    """Run every experiment; returns {"table", "claims", "elapsed_s" (s), "timings" (s per
    stage in this run, 0 when reused), "computed_s" (s per stage when it was computed, also
    for a reused one), "report" (report.html's path)}.

    Checks ``config`` first (:func:`check_inputs`, InputError before any work). Writes into
    ``config.out``: table1.json, table1.md, claims.md, report.html, figures/, maps/ (every
    disparity map as PFM), datasets/ (the rendered captures as Middlebury-style folders, so
    ``activestereo eval`` can recompute any number; pairs.txt lists them with their maps for
    ``eval --pairs``), stages/ (resume state). A stage that
    fails does not stop the others; the report is then written for what finished, names what
    is missing and why, and :class:`ReproduceIncomplete` is raised.
    """
    config = config or ReproduceConfig()
    check_inputs(config)
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    rig = Rig.default(config.scale)
    import experiments.evaluation
    import experiments.harness
    import sim
    import stereo

    code = code_fingerprint([Path(scenes.__file__).parent, Path(sim.__file__).parent,
                             Path(stereo.__file__).parent,
                             Path(experiments.evaluation.__file__).parent,
                             Path(experiments.harness.__file__).parent, Path(__file__).parent])
    # the output folder is not a setting: a copied or moved results folder resumes
    settings = {k: v for k, v in config.to_dict().items() if k != "out"}
    stages = StageStore(out, settings, version=VERSION, code=code, label="reproduce")

    static, dynamic = {}, {}
    for kind, cells, stage in (("static", static, _stage_static),
                               ("dynamic", dynamic, _stage_dynamic)):
        for fam in config.patterns:
            label = pattern_label(fam)
            result = stages.attempt(f"{kind}-{fam}", f"Table I {kind} {label} columns",
                                    lambda fam=fam, stage=stage: stage(out, rig, config, fam))
            if result is not None:
                cells[fam] = result
    fig1 = stages.attempt("fig1", "Fig. 1 and its table", lambda: _stage_fig1(out, rig, config))
    offb = stages.attempt("offbaseline", "the projector on / off the baseline table",
                          lambda: _stage_offbaseline(out, rig, config))
    cloud = stages.attempt("fig8f", "Fig. 8f (point cloud)",
                           lambda: _stage_cloud(out, rig, config))

    if stages.interrupted:  # Ctrl-C: out at once (the finished stages are kept, and a
        raise KeyboardInterrupt  # rerun reuses them and writes the report)
    table = {"meta": _table_meta(config, rig), "static": static, "dynamic": dynamic}
    write_pairs_file(out, static, dynamic, fig1)
    comparison = None
    if config.optics is not None and config.sharp_comparison:
        comparison = _sharp_comparison(out, config, stages)
    _link_identical_datasets(out)
    setup = stripe_setup(config, rig)
    written = report.write_reproduction_report(
        out, table, fig1=fig1, offbaseline=offb, cloud=cloud,
        disparity_range=rig.disparity_range(), timings=stages.timings, started_s=t_start,
        computed_s=stages.computed_s, comparison=comparison, setup=setup,
        missing=[{"what": m["what"], "reason": m["reason"]} for m in stages.missing])
    result = {"table": table, "claims": written["claims"], "elapsed_s": written["elapsed_s"],
              "timings": stages.timings, "computed_s": stages.computed_s,
              "report": written["report"], "setup": setup}
    missing = written["missing"]
    if missing:
        tqdm.write(f"[reproduce] wrote a PARTIAL report {written['report']}: "
                   f"{len(missing)} part(s) missing ({written['elapsed_s']:.1f} s)")
        first = missing[0]
        more = f" (and {len(missing) - 1} more missing parts)" if len(missing) > 1 else ""
        raise ReproduceIncomplete(
            f"{first['what']}: {first['reason']}{more}; wrote a partial report naming what is "
            f"missing: {written['report']}", result=result, missing=missing,
            report=written["report"])
    tqdm.write(f"[reproduce] wrote {out / 'report.html'}, table1.md, table1.json "
               f"({written['elapsed_s']:.1f} s)")
    return result
