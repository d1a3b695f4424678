"""The regions of a capture a disparity map is scored over, and the scores of each.

``nonocc`` (the evaluated mask: non-occluded and lit, docs/evaluation.md), ``all`` (every pixel
with GT), ``moving`` (dynamic scenes: where the GT changes within the max(wt, score_from + 1)
frames ending at a scored frame, :func:`score_maps`), ``sideways`` (surfaces facing sideways,
|n_x| > 0.8, where the scene has some), ``material:<class>`` (each material class, where the
scene shows more than one) and, with ``depth_bands``, ``depth:<lo>-<hi>`` (the evaluated pixels
whose GT camera-z depth lies in [lo, hi) metres).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

__all__ = ["moving_mask", "sideways_mask", "depth_band_masks", "region_scores", "score_maps"]


def gt_arrays(capture, frame: int) -> tuple[np.ndarray, np.ndarray]:
    """(left GT disparity float32, px, NaN = none; mask uint8, 255 = evaluated) of ``frame``."""
    g = capture.gt_left[frame]
    disp = np.where(np.isfinite(g.disparity), g.disparity, np.nan).astype(np.float32)
    return disp, g.mask()


def moving_mask(capture, frame: int, span: int) -> np.ndarray:
    """Mask (255 = scored) of evaluated pixels of ``frame`` whose GT disparity differs by more
    than 0.5 px (or appears / disappears) in any of the ``span`` frames ending at ``frame``:
    where a temporal window of that length sees the scene move."""
    gt, mask = gt_arrays(capture, frame)
    changed = np.zeros(gt.shape, bool)
    for g in range(max(0, frame - span + 1), frame):
        other, _ = gt_arrays(capture, g)
        both = np.isfinite(gt) & np.isfinite(other)
        changed |= (np.isfinite(gt) != np.isfinite(other))
        changed[both] |= np.abs(gt[both] - other[both]) > 0.5
    return np.where((mask == 255) & changed, 255, 0).astype(np.uint8)


def sideways_mask(capture, frame: int = 0) -> np.ndarray:
    """Mask (255 = evaluated) of the pixels on surfaces facing sideways (|n_x| > 0.8)."""
    g = capture.gt_left[frame]
    side = np.abs(g.normals[..., 0]) > 0.8
    return np.where(g.evaluated & side, 255, 0).astype(np.uint8)


def region_scores(result: Mapping) -> dict:
    """The metrics a point's row keeps of one mask's result: those registered with
    ``region=True`` (:func:`experiments.evaluation.registry.region_keys`)."""
    from experiments.evaluation.registry import region_keys

    return {k: result[k] for k in region_keys() if k in result}


def score_maps(capture, maps: Mapping[int, np.ndarray], wt: int = 1,
               depth_bands=None) -> dict:
    """{region: scores} of the disparity maps ``maps`` ({frame: float32 (H, W), NaN = none})
    against ``capture``'s ground truth, pooled over the frames (:func:`region_scores`). The
    ``moving`` region of a dynamic capture: where the GT changes within the ``max(wt, first
    scored frame + 1)`` frames ending at each scored frame (with the default ``score_from``,
    the frames its window sees; with a later one, the same span for every wt, as in
    ``reproduce``). ``depth_bands`` (edges in metres) adds the :func:`depth_band_masks`
    regions."""
    from experiments.evaluation import metrics

    frames = sorted(maps)
    est = np.stack([maps[f] for f in frames])
    gts, masks = zip(*(gt_arrays(capture, f) for f in frames), strict=True)
    gts, masks = np.stack(gts), np.stack(masks)
    calib = capture.rig.calib()
    pooled = metrics.evaluate_frames(est, gts, masks, calib=calib)
    regions = {"nonocc": region_scores(pooled["nonocc"]), "all": region_scores(pooled["all"])}
    if capture.meta["scene"]["dynamic"]:
        span = max(wt, frames[0] + 1)
        moving = np.stack([moving_mask(capture, f, span) for f in frames])
        regions["moving"] = region_scores(
            metrics.evaluate_frames(est, gts, moving, calib=calib)["nonocc"])
    side = np.stack([sideways_mask(capture, f) for f in frames])
    if side.any():
        regions["sideways"] = region_scores(
            metrics.evaluate_frames(est, gts, side, calib=calib)["nonocc"])
    regions.update(_material_regions(capture, frames, est, gts, masks, calib))
    if depth_bands is not None:
        depth = np.stack([capture.gt_left[f].depth for f in frames])
        for name, mask in depth_band_masks(depth, masks, depth_bands).items():
            regions[name] = region_scores(
                metrics.evaluate_frames(est, gts, mask, calib=calib)["nonocc"])
    return regions


def depth_band_masks(depth: np.ndarray, masks: np.ndarray, edges) -> dict:
    """{"depth:<lo>-<hi>": uint8 mask (255 = scored)} of the evaluated pixels (``masks`` ==
    255) whose GT camera-z ``depth`` (metres, inf = none) lies in [lo, hi), for consecutive
    ``edges``."""
    out = {}
    for lo, hi in zip(edges, edges[1:], strict=False):
        inside = (masks == 255) & (depth >= lo) & (depth < hi)
        out[f"depth:{lo:g}-{hi:g}"] = np.where(inside, 255, 0).astype(np.uint8)
    return out


def _material_regions(capture, frames, est, gts, masks, calib) -> dict:
    """{"material:<class>": scores} over the evaluated pixels of each material class, for a
    capture whose evaluated pixels show more than one class (else {})."""
    from experiments.evaluation import metrics
    from sim.dataset.writer import material_map

    classes = (capture.meta.get("materials") or {}).get("classes")
    if not classes:
        return {}
    maps = [material_map(capture, capture.gt_left[f]) for f in frames]
    if any(m is None for m in maps):
        return {}
    ids = np.stack(maps)
    present = sorted(set(np.unique(ids[masks == 255]).tolist()) - {0})
    if len(present) < 2:
        return {}
    out = {}
    for cid in present:
        mask = np.where((masks == 255) & (ids == cid), 255, 0).astype(np.uint8)
        out[f"material:{classes[cid]}"] = region_scores(
            metrics.evaluate_frames(est, gts, mask, calib=calib)["nonocc"])
    return out
