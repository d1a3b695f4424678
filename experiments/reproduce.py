"""The paper's experiments in simulation: Table I, Fig. 1, Fig. 7, Fig. 8f, Fig. 9 and the
off-baseline observation, with exact rendered ground truth instead of a hand-made mask.

Every stage writes its numbers atomically to ``<out>/stages/<stage>.json`` together with a
hash of everything that made them; a rerun (or a run resumed after an interruption) skips
the stages whose hash matches and whose files exist. Renders are cached by :mod:`sim.cache`.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

import scenes
from experiments import metrics, report, visualize
from experiments.penalty_plot import write_penalty_plot
from experiments.pointcloud import disparity_to_ply, disparity_to_points, render_points
from experiments.visualize import write_figure
from sim import patterns as pattern_lib
from sim.capture import Capture, write_dataset
from sim.formats import atomic_write_text, read_pfm, read_png, write_json, write_pfm, write_png
from sim.render import render_capture
from sim.rig import Rig
from sim.sensor import SensorModel
from stereo import block_match, spacetime_match, spacetime_sequence

__all__ = ["ReproduceConfig", "reproduce"]

VERSION = 1  # bump when a stage's computation changes, so stale stage results are redone


@dataclass(frozen=True)
class ReproduceConfig:
    """Settings of the reproduction (defaults fit a 2-core machine in minutes).

    scale: rig resolution factor (1.0 = 640x480 cameras, 1024x768 projector).
    trials: noise realisations for the per-pixel standard deviation (the paper's "stddev").
    dynamic_frames: stop-motion frames; frames before ``max(wt_values) - 1`` only warm the
    temporal window, the rest are scored.
    window: spatial (wx, wy) of space-time stereo (the paper's 5 x 3); block_window: the
    square window of ordinary block stereo (Fig. 1, the paper's 5 x 5).
    """

    out: str = "results/paper"
    scale: float = 1.0
    scene_static: str = "table"
    scene_dynamic: str = "table-moving"
    scene_cloud: str = "hand"
    scene_offbaseline: str = "slanted"
    patterns: tuple[str, ...] = ("snb", "random", "gray")
    wt_values: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7)
    trials: int = 20
    dynamic_frames: int = 13
    window: tuple[int, int] = (5, 3)
    block_window: tuple[int, int] = (5, 5)
    lr_tolerance: float = 1.0
    projector_offset_off: tuple[float, float, float] = (0.0, -0.08, 0.0)
    offset_sweep_m: tuple[float, ...] = (0.16, 0.32)
    passive_ambient: float = 150.0
    seed: int = 0
    sensor: SensorModel = field(default_factory=SensorModel)

    def __post_init__(self):
        if self.trials < 2:
            raise ValueError(f"trials must be >= 2 for a standard deviation, got {self.trials}")
        if not self.wt_values or min(self.wt_values) < 1:
            raise ValueError(f"wt_values must be temporal window sizes >= 1, got "
                             f"{self.wt_values}")
        if self.dynamic_frames < max(self.wt_values):
            raise ValueError(f"dynamic_frames ({self.dynamic_frames}) must be >= the largest "
                             f"w_t ({max(self.wt_values)})")
        for name in ("snb", "random", "gray"):
            if name not in self.patterns:
                raise ValueError(f"patterns must include {name!r} (Table I compares snb, random "
                                 f"and gray), got {self.patterns}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["sensor"] = self.sensor.to_dict()
        return d


def _code_fingerprint() -> str:
    """Hash of the code a stage result depends on (scenes, sim, engines, metrics, this
    module), so a code change recomputes the stages instead of reusing stale numbers."""
    import sim
    import stereo

    h = hashlib.sha256()
    roots = [Path(scenes.__file__).parent, Path(sim.__file__).parent,
             Path(stereo.__file__).parent, Path(metrics.__file__), Path(__file__)]
    for root in roots:
        for path in sorted(root.rglob("*.py")) if root.is_dir() else [root]:
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _hash(obj) -> str:
    text = json.dumps(obj, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _to_float(images: np.ndarray) -> np.ndarray:
    """Sensor DN (uint8/uint16) -> float32 in [0, 1]."""
    scale = 255.0 if images.dtype == np.uint8 else 65535.0
    return images.astype(np.float32) / np.float32(scale)


class _Stages:
    """Resumable stages: results JSON + the files they list, keyed by a hash."""

    def __init__(self, out: Path, config: ReproduceConfig):
        self.out = out
        self.config = config
        self.dir = out / "stages"
        self.timings: dict[str, float] = {}
        self.code = _code_fingerprint()

    def run(self, name: str, inputs: dict, compute: Callable[[], dict]) -> dict:
        key = _hash({"stage": name, "version": VERSION, "code": self.code, "inputs": inputs,
                     "config": self.config.to_dict()})
        path = self.dir / f"{name}.json"
        if path.is_file():
            try:
                saved = json.loads(path.read_text())
                files = saved.get("files", [])
                if saved.get("key") == key and all((self.out / f).is_file() for f in files):
                    tqdm.write(f"[reproduce] {name}: up to date (reused)")
                    self.timings[name] = 0.0
                    return saved["result"]
            except (json.JSONDecodeError, KeyError, TypeError):
                pass  # damaged stage file: recompute
        tqdm.write(f"[reproduce] {name} ...")
        t0 = time.perf_counter()
        result, files = compute()
        self.timings[name] = time.perf_counter() - t0
        write_json(path, {"key": key, "result": result, "files": sorted(files)})
        tqdm.write(f"[reproduce] {name}: done in {self.timings[name]:.1f} s")
        return result


def _pattern_images(family: str, rig: Rig, seed: int) -> np.ndarray:
    """Projector images of ``family`` ("single-shot" = the one-image SNB of Fig. 6c) for
    ``rig``'s projector, with the default 4-px stripes and 2-px bands scaled to its size."""
    p = rig.projector
    stripe = max(1, round(4 * p.width / 1024))
    if family == "single-shot":
        return pattern_lib.single_shot_snb(width=p.width, height=p.height, stripe_px=stripe,
                                           band_px=max(1, round(2 * p.width / 1024))).images
    return pattern_lib.pattern_set(family, width=p.width, height=p.height, stripe_px=stripe,
                                   seed=seed).images


def _capture(scene_name: str, rig: Rig, images: np.ndarray, n_frames: int,
             config: ReproduceConfig, seed, sensor: SensorModel | None = None,
             frames: int | None = None) -> Capture:
    scene = scenes.load_scene(scene_name, frames=frames)
    return render_capture(scene, rig, images, n_frames=n_frames,
                          sensor=sensor or config.sensor, seed=seed)


def _scores(est: np.ndarray, gt_disp: np.ndarray, mask: np.ndarray, rig: Rig) -> dict:
    """The Table I cell: ETH3D/Middlebury numbers over the evaluated mask (mask == 255)."""
    res = metrics.evaluate_disparity(est, gt_disp, mask, calib=rig.calib())["nonocc"]
    keep = ("coverage", "rms", "avgerr", "bad_0_5", "bad_1_0", "bad_2_0", "bad_4_0",
            "invalid", "totbad_1_0", "a90", "d1", "depth_rms_m", "n_evaluated", "n_estimated")
    return {k: res[k] for k in keep if k in res}


def _gt_arrays(capture: Capture, frame: int) -> tuple[np.ndarray, np.ndarray]:
    g = capture.gt_left[frame]
    disp = np.where(np.isfinite(g.disparity), g.disparity, np.nan).astype(np.float32)
    return disp, g.mask()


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
    wt_max = max(config.wt_values)
    images = _pattern_images(family, rig, config.seed)
    cap = _capture(config.scene_static, rig, images, wt_max, config, seed=(config.seed, 0))
    gt, mask = _gt_arrays(cap, 0)
    ds = write_dataset(cap, out / "datasets" / f"static-{family}")
    files = [str(ds.relative_to(out) / "disp0GT.pfm")]
    maps = {wt: [] for wt in config.wt_values}
    for trial in tqdm(range(config.trials), desc=f"static {family}", unit="trial",
                      leave=False):
        c = cap if trial == 0 else cap.redraw(seed=(config.seed, trial))
        left, right = _to_float(c.left), _to_float(c.right)
        for wt in config.wt_values:
            maps[wt].append(_match_st(left[:wt], right[:wt], rig, config, wt))
    cells = {}
    for wt in config.wt_values:
        name = f"maps/static/{family}_wt{wt}.pfm"
        write_pfm(out / name, maps[wt][0])
        files.append(name)
        cell = _scores(maps[wt][0], gt, mask, rig)
        stack = np.stack(maps[wt])
        cell["stddev"] = metrics.disparity_std_over_trials(stack, mask == 255)
        cell["map"] = name
        cell["dataset"] = str(ds.relative_to(out))
        if wt == 3:
            err = f"figures/error_static_{family}_wt3.png"
            gt_eval = np.where(mask == 255, gt, np.nan)
            visualize.save_error_png(out / err, maps[wt][0], gt_eval, limit=2.0,
                                     title=f"static {report.PATTERN_LABELS[family]}, w_t = 3: "
                                           "estimate - GT (evaluated mask)")
            files.append(err)
            cell["error_map"] = err
        cells[str(wt)] = cell
    return cells, files


def _stage_dynamic(out: Path, rig: Rig, config: ReproduceConfig, family: str):
    """Dynamic scene: per w_t the pooled scores over the scored frames, and each frame's."""
    images = _pattern_images(family, rig, config.seed)
    n = config.dynamic_frames
    cap = _capture(config.scene_dynamic, rig, images, n, config, seed=(config.seed, 1000),
                   frames=n)
    ds = write_dataset(cap, out / "datasets" / f"dynamic-{family}")
    left, right = _to_float(cap.left), _to_float(cap.right)
    first = max(config.wt_values) - 1
    scored = list(range(first, n))
    moving = {f: _moving_mask(cap, f, first + 1) for f in scored}
    files = []
    cells = {}
    for wt in tqdm(config.wt_values, desc=f"dynamic {family}", unit="w_t", leave=False):
        wx, wy = config.window
        seq = spacetime_sequence(left, right, rig.ndisp, window=(wx, wy, wt), lr_check=True,
                                 lr_tolerance=config.lr_tolerance, subpixel=True)
        per_frame = {}
        ests, gts, masks = [], [], []
        for f in scored:
            gt, mask = _gt_arrays(cap, f)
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


def _moving_mask(cap: Capture, frame: int, span: int) -> np.ndarray:
    """Mask (255 = scored) of evaluated pixels of ``frame`` whose GT disparity differs by more
    than 0.5 px (or appears / disappears) in any of the ``span`` frames ending at ``frame``:
    where a temporal window of that length sees the scene move."""
    gt, mask = _gt_arrays(cap, frame)
    changed = np.zeros(gt.shape, bool)
    for g in range(max(0, frame - span + 1), frame):
        other, _ = _gt_arrays(cap, g)
        both = np.isfinite(gt) & np.isfinite(other)
        changed |= (np.isfinite(gt) != np.isfinite(other))
        changed[both] |= np.abs(gt[both] - other[both]) > 0.5
    return np.where((mask == 255) & changed, 255, 0).astype(np.uint8)


def _stage_fig1(out: Path, rig: Rig, config: ReproduceConfig):
    """Fig. 1: block stereo, passive (ambient only) vs the single-shot SNB pattern."""
    single = _pattern_images("single-shot", rig, config.seed)
    dark = np.zeros_like(single)
    passive_sensor = replace(config.sensor, ambient=config.passive_ambient)
    results, files = {}, []
    for name, images, sensor in (("passive", dark, passive_sensor),
                                 ("single_shot", single, config.sensor)):
        cap = _capture(config.scene_static, rig, images, 1, config, seed=(config.seed, 2000),
                       sensor=sensor)
        gt, mask = _gt_arrays(cap, 0)
        left, right = _to_float(cap.left[0]), _to_float(cap.right[0])
        disp = block_match(left, right, rig.ndisp, window=config.block_window, lr_check=True,
                           lr_tolerance=config.lr_tolerance, subpixel=True)
        ds = write_dataset(cap, out / "datasets" / f"fig1-{name}")
        pfm = f"maps/fig1/{name}.pfm"
        write_pfm(out / pfm, disp)
        png = f"figures/fig1_{name}.png"
        vmin, vmax = rig.disparity_range()
        visualize.save_disparity_png(out / png, disp, vmin=vmin, vmax=vmax,
                                     title=f"Fig. 1 {name.replace('_', '-')}: block stereo "
                                           f"{config.block_window[0]}x{config.block_window[1]}")
        cam = f"figures/fig1_{name}_left.png"
        write_png(out / cam, cap.left[0])
        files += [pfm, png, cam]
        results[name] = dict(_scores(disp, gt, mask, rig), map=pfm, figure=png, image=cam,
                             dataset=str(ds.relative_to(out)))
    return results, files


def _sideways_mask(cap: Capture) -> np.ndarray:
    """Mask (255 = evaluated) of the pixels on surfaces facing sideways (|n_x| > 0.8)."""
    g = cap.gt_left[0]
    side = np.abs(g.normals[..., 0]) > 0.8
    return np.where(g.evaluated & side, 255, 0).astype(np.uint8)


def _offbaseline_entry(out: Path, config: ReproduceConfig, tag: str, offset) -> tuple:
    """Single-shot SNB (block stereo) and space-time SNB (w_t = 3) with the projector moved by
    ``offset`` (metres), scored on the wall facing sideways; returns (entry, files)."""
    r = Rig.default(config.scale, projector_offset=offset)
    single = _pattern_images("single-shot", r, config.seed)
    entry, files = {"projector_offset_m": [float(v) for v in offset]}, []
    cap = _capture(config.scene_offbaseline, r, single, 1, config, seed=(config.seed, 3000))
    gt, _ = _gt_arrays(cap, 0)
    side = _sideways_mask(cap)
    disp = block_match(_to_float(cap.left[0]), _to_float(cap.right[0]), r.ndisp,
                       window=config.block_window, lr_check=True,
                       lr_tolerance=config.lr_tolerance, subpixel=True)
    name = f"maps/offbaseline/{tag}_single_shot.pfm"
    write_pfm(out / name, disp)
    files.append(name)
    entry["single_shot"] = dict(_scores(disp, gt, side, r), map=name)
    snb = _pattern_images("snb", r, config.seed)
    cap = _capture(config.scene_offbaseline, r, snb, 3, config, seed=(config.seed, 3001))
    disp = _match_st(_to_float(cap.left), _to_float(cap.right), r, config, 3)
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
    snb = _pattern_images("snb", rig, config.seed)
    cap = _capture(config.scene_cloud, rig, snb, 3, config, seed=(config.seed, 4000))
    gt, mask = _gt_arrays(cap, 0)
    disp = _match_st(_to_float(cap.left), _to_float(cap.right), rig, config, 3)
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
# Figures
# --------------------------------------------------------------------------------------------

def _fig9(out: Path, table: dict, rig: Rig) -> str:
    """Fig. 9: SNB / RAND / GRAY disparity at w_t = 3, static and dynamic, and the dynamic
    scene at the paper's windows (SNB 3, RAND 5, GRAY 7), each row beside its GT."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vmin, vmax = rig.disparity_range()
    rows = [("static", {"snb": 3, "random": 3, "gray": 3}),
            ("dynamic", {"snb": 3, "random": 3, "gray": 3}),
            ("dynamic", {"snb": 3, "random": 5, "gray": 7})]
    fig, axes = plt.subplots(len(rows), 4, figsize=(16, 3.2 * len(rows)),
                             constrained_layout=True)
    for row, (section, windows) in enumerate(rows):
        cells = table[section]
        first = cells["snb"]["3"]
        ds = out / first["dataset"]
        frame = None if section == "static" else max(int(f) for f in first["frames"])
        suffix = "" if frame is None else f"/{frame:04d}"
        gt = read_pfm(ds / (f"disp0GT{suffix}.pfm" if frame is not None else "disp0GT.pfm"))
        mask = read_png(ds / (f"mask0nocc{suffix}.png" if frame is not None else
                              "mask0nocc.png"))
        panels = [("GT, evaluated mask",
                   np.where(np.isfinite(gt) & (mask == 255), gt, np.nan))]
        for p, wt in windows.items():
            c = cells[p][str(wt)]
            path = c["map"] if frame is None else c["frames"][str(frame)]["map"]
            panels.append((f"{report.PATTERN_LABELS[p]}, w_t={wt}", read_pfm(out / path)))
        for ax, (title, d) in zip(axes[row], panels, strict=True):
            d = np.where(np.isfinite(d), d, np.nan)
            ax.imshow(visualize.colorize_disparity(d, vmin=vmin, vmax=vmax))
            ax.set_title(f"{section}" + ("" if frame is None else f" frame {frame}") + f": {title}")
            ax.axis("off")
    sm = plt.cm.ScalarMappable(cmap="turbo", norm=plt.Normalize(vmin, vmax))
    fig.colorbar(sm, ax=axes, shrink=0.8, label="disparity (px); black = no estimate")
    write_figure(fig, out / "figures/fig9.png", dpi=80)
    return "figures/fig9.png"


def _table1_plot(out: Path, table: dict) -> str:
    """Plot of Table I: RMS and correct share against w_t, static and dynamic."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), constrained_layout=True)
    wts = [int(w) for w in table["meta"]["wt_values"]]
    for p in table["meta"]["patterns"]:
        label = report.PATTERN_LABELS.get(p, p)
        s = [table["static"][p][str(w)] for w in wts]
        d = [table["dynamic"][p][str(w)] for w in wts]
        axes[0].plot(wts, [report.correct_fraction(c) * 100 for c in s], "o-", label=label)
        axes[1].plot(wts, [c["rms"] for c in s], "o-", label=label)
        axes[2].plot(wts, [report.correct_fraction(c) * 100 for c in d], "o-", label=label)
    axes[0].set_title("static: evaluated pixels within 1 px (%)")
    axes[1].set_title("static: RMS error of estimates (px)")
    axes[1].set_yscale("log")
    axes[2].set_title("dynamic: evaluated pixels within 1 px (%)")
    for ax in axes:
        ax.set_xlabel("temporal window w_t (frames)")
        ax.grid(alpha=0.3)
        ax.legend()
    write_figure(fig, out / "figures/table1.png", dpi=80)
    return "figures/table1.png"


# --------------------------------------------------------------------------------------------
# Driver
# --------------------------------------------------------------------------------------------

def reproduce(config: ReproduceConfig = ReproduceConfig()) -> dict:
    """Run every experiment; returns {"table": ..., "claims": ..., "paths": ...}.

    Writes into ``config.out``: table1.json, table1.md, claims.md, report.html, figures/,
    maps/ (every disparity map as PFM), datasets/ (the rendered captures as Middlebury-style
    folders, so ``activestereo eval`` can recompute any number), stages/ (resume state).
    """
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    rig = Rig.default(config.scale)
    stages = _Stages(out, config)

    static, dynamic = {}, {}
    for fam in config.patterns:
        static[fam] = stages.run(f"static-{fam}", {},
                                 lambda fam=fam: _stage_static(out, rig, config, fam))
    for fam in config.patterns:
        dynamic[fam] = stages.run(f"dynamic-{fam}", {},
                                  lambda fam=fam: _stage_dynamic(out, rig, config, fam))
    fig1 = stages.run("fig1", {}, lambda: _stage_fig1(out, rig, config))
    offb = stages.run("offbaseline", {}, lambda: _stage_offbaseline(out, rig, config))
    cloud = stages.run("fig8f", {}, lambda: _stage_cloud(out, rig, config))

    from sim.backend import variant

    wx, wy = config.window
    meta = {
        "scene_static": config.scene_static, "scene_dynamic": config.scene_dynamic,
        "resolution": f"{rig.left.width}x{rig.left.height}",
        "mask": "evaluated = non-occluded and lit by the projector (mask0nocc.png == 255)",
        "thresholds": [0.5, 1.0, 2.0, 4.0],
        "aggregation": (f"static: the trial-0 map of each cell (stddev over {config.trials} "
                        "noise trials); dynamic: pooled over the pixels of the scored frames"),
        "engine": (f"space-time SAD {wx}x{wy}xw_t, {rig.ndisp} disparities, L/R check "
                   f"(tolerance {config.lr_tolerance:g} px), sub-pixel"),
        "patterns": list(config.patterns), "wt_values": list(config.wt_values),
        "trials": config.trials, "dynamic_frames": config.dynamic_frames,
        "mitsuba_variant": variant(), "config": config.to_dict(),
    }
    table = {"meta": meta, "static": static, "dynamic": dynamic}
    claims = report.compute_claims(table, fig1=fig1, offbaseline=offb)

    penalty = write_penalty_plot(out / "figures")
    fig9 = _fig9(out, table, rig)
    t1plot = _table1_plot(out, table)
    write_json(out / "table1.json", {**table, "fig1": fig1, "offbaseline": offb,
                                     "fig8f": cloud, "claims": claims})
    md = report.table1_markdown(table)
    atomic_write_text(out / "table1.md", md)
    atomic_write_text(out / "claims.md", report.claims_markdown(claims))

    pct, num = report.format_percent, report.format_number
    fig1_rows = [[k, pct(v["coverage"]), num(v["rms"]), pct(v["bad_1_0"]),
                  pct(report.correct_fraction(v))] for k, v in fig1.items()]
    entries = [("on_baseline", offb["on_baseline"]), ("off_baseline", offb["off_baseline"])]
    entries += [("sweep", e) for e in offb["sweep"]]
    off_rows = [[tag, f"{abs(e['projector_offset_m'][1]) * 100:.0f} cm above", kind,
                 pct(e[kind]["coverage"]), num(e[kind]["rms"]),
                 pct(report.correct_fraction(e[kind])), str(e["sideways_pixels"])]
                for tag, e in entries for kind in ("single_shot", "spacetime")]
    figures = [
        (fig9, "Fig. 9: disparity at w_t = 3, static (top) and dynamic (middle); bottom: "
               "dynamic at the paper's windows (SNB 3, RAND 5, GRAY 7); GT on the left"),
        (t1plot, "Table I as curves"),
        *[(static[p]["3"]["error_map"], f"Signed error, static {report.PATTERN_LABELS[p]}, "
                                        "w_t = 3") for p in ("snb", "random", "gray")],
        (fig1["passive"]["figure"], "Fig. 1a: passive block stereo (ambient light only)"),
        (fig1["single_shot"]["figure"], "Fig. 1b: block stereo with the single-shot SNB"),
        (fig1["single_shot"]["image"], "Left camera image with the single-shot SNB"),
        (str(Path(penalty["png"]).relative_to(out)), "Fig. 7: penalty of each coding"),
        (cloud["figure"], f"Fig. 8: {config.scene_cloud}, SNB w_t=3, disparity"),
        (cloud["view"], f"Fig. 8f: its point cloud, seen from the side ({cloud['ply']})"),
    ]
    elapsed = time.perf_counter() - t_start
    notes = ["Stage times (s): " + ", ".join(f"{k} {v:.1f}" for k, v in
                                              stages.timings.items()),
             f"Total {elapsed:.1f} s. Mitsuba variant {meta['mitsuba_variant']}.",
             "Every number recomputes with `activestereo eval DATASET MAP.pfm` from the "
             "files named in table1.json (dynamic: add --frame N)."]
    extra_tables = {
        "Fig. 1: block stereo on the static scene": (
            ["capture", "coverage %", "RMS px", "bad1 %", "correct %"], fig1_rows),
        "Projector on / off the baseline (sideways wall pixels only)": (
            ["rig", "projector", "engine", "coverage %", "RMS px", "correct %", "pixels"],
            off_rows),
    }
    report.write_report_html(out / "report.html", table, claims, figures,
                             extra_tables=extra_tables, notes=notes)
    tqdm.write(f"[reproduce] wrote {out / 'report.html'}, table1.md, table1.json "
               f"({elapsed:.1f} s)")
    return {"table": table, "claims": claims, "elapsed_s": elapsed,
            "timings": stages.timings}
