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

__all__ = ["changed_mask", "moving_mask", "sideways_mask", "depth_band_masks", "region_scores",
           "score_regions", "score_maps", "score_dataset_maps"]


def gt_arrays(capture, frame: int) -> tuple[np.ndarray, np.ndarray]:
    """(left GT disparity float32, px, NaN = none; mask uint8, 255 = evaluated) of ``frame``."""
    g = capture.gt_left[frame]
    disp = np.where(np.isfinite(g.disparity), g.disparity, np.nan).astype(np.float32)
    return disp, g.mask()


def changed_mask(gt_of, frame: int, span: int) -> np.ndarray:
    """Mask (255 = scored) of evaluated pixels of ``frame`` whose GT disparity differs by more
    than 0.5 px (or appears / disappears) in any of the ``span`` frames ending at ``frame``:
    where a temporal window of that length sees the scene move. ``gt_of(f)`` -> (GT disparity
    float32 px, NaN = none; mask uint8, 255 = evaluated) of frame f."""
    gt, mask = gt_of(frame)
    changed = np.zeros(gt.shape, bool)
    for g in range(max(0, frame - span + 1), frame):
        other, _ = gt_of(g)
        both = np.isfinite(gt) & np.isfinite(other)
        changed |= (np.isfinite(gt) != np.isfinite(other))
        changed[both] |= np.abs(gt[both] - other[both]) > 0.5
    return np.where((mask == 255) & changed, 255, 0).astype(np.uint8)


def moving_mask(capture, frame: int, span: int) -> np.ndarray:
    """:func:`changed_mask` of ``capture``'s ground truth."""
    return changed_mask(lambda f: gt_arrays(capture, f), frame, span)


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


def score_regions(est: np.ndarray, gts: np.ndarray, masks: np.ndarray, calib: dict, *,
                  frames: list[int], wt: int = 1, gt_of=None, sideways: np.ndarray | None = None,
                  materials: tuple | None = None, depth: np.ndarray | None = None,
                  depth_bands=None) -> dict:
    """{region: scores} of the (F, H, W) estimates ``est`` of ``frames`` against their GT
    ``gts`` and masks (255 = evaluated), pooled over the frames (:func:`region_scores`):
    ``nonocc`` and ``all``; with ``gt_of`` (a scene that moves: frame -> (GT, mask)) the
    ``moving`` region, where the GT changes within the ``max(wt, first scored frame + 1)``
    frames ending at each scored frame (with the default ``score_from``, the frames its window
    sees; with a later one, the same span for every wt, as in ``reproduce``); ``sideways``
    (a uint8 mask stack, where any pixel is set); ``materials`` ((F, H, W) class ids, their
    names) one region per class where the evaluated pixels show more than one; ``depth``
    (F, H, W, metres) with ``depth_bands`` (edges) the :func:`depth_band_masks` regions."""
    from experiments.evaluation import metrics

    def over(mask):
        return region_scores(metrics.evaluate_frames(est, gts, mask, calib=calib)["nonocc"])

    pooled = metrics.evaluate_frames(est, gts, masks, calib=calib)
    regions = {"nonocc": region_scores(pooled["nonocc"]), "all": region_scores(pooled["all"])}
    if gt_of is not None:
        span = max(wt, frames[0] + 1)
        regions["moving"] = over(np.stack([changed_mask(gt_of, f, span) for f in frames]))
    if sideways is not None and sideways.any():
        regions["sideways"] = over(sideways)
    if materials is not None:
        ids, classes = materials
        present = sorted(set(np.unique(ids[masks == 255]).tolist()) - {0})
        if len(present) >= 2:
            for cid in present:
                regions[f"material:{classes[cid]}"] = over(
                    np.where((masks == 255) & (ids == cid), 255, 0).astype(np.uint8))
    if depth_bands is not None and depth is not None:
        for name, mask in depth_band_masks(depth, masks, depth_bands).items():
            regions[name] = over(mask)
    return regions


def score_maps(capture, maps: Mapping[int, np.ndarray], wt: int = 1,
               depth_bands=None) -> dict:
    """{region: scores} of the disparity maps ``maps`` ({frame: float32 (H, W), NaN = none})
    against ``capture``'s ground truth (:func:`score_regions`: nonocc, all, moving on a
    dynamic capture, sideways where surfaces face sideways, one region per material class,
    and the depth bands of ``depth_bands``)."""
    frames = sorted(maps)
    est = np.stack([maps[f] for f in frames])
    gts, masks = zip(*(gt_arrays(capture, f) for f in frames), strict=True)
    gts, masks = np.stack(gts), np.stack(masks)
    dynamic = capture.meta["scene"]["dynamic"]
    return score_regions(
        est, gts, masks, capture.rig.calib(), frames=frames, wt=wt,
        gt_of=(lambda f: gt_arrays(capture, f)) if dynamic else None,
        sideways=np.stack([sideways_mask(capture, f) for f in frames]),
        materials=_capture_materials(capture, frames),
        depth=(np.stack([capture.gt_left[f].depth for f in frames])
               if depth_bands is not None else None), depth_bands=depth_bands)


def score_dataset_maps(ds, maps: Mapping[int, np.ndarray], wt: int = 1,
                       depth_bands=None) -> dict:
    """{region: scores} of ``maps`` against a loaded dataset's ground truth
    (:func:`score_regions`): nonocc (the folder's mask; without one, every pixel with GT, as
    all) and all; moving where it holds GT per frame; a region per material class
    (material0.png and capture.json's classes); the depth bands of ``depth_bands`` on a
    static dataset with depth0GT.pfm."""
    frames = sorted(maps)
    est = np.stack([maps[f] for f in frames])

    def gt_of(f):
        gt, mask = ds.gt_for_frame(f)
        if mask is None:  # no mask file: every pixel with GT is evaluated
            mask = np.where(np.isfinite(gt), 255, 0).astype(np.uint8)
        return gt, mask

    gts, masks = (np.stack(a) for a in zip(*(gt_of(f) for f in frames), strict=True))
    dynamic = ds.gt_disparity_frames is not None
    classes = (ds.meta.get("materials") or {}).get("classes")
    ids = ds.material_frames if ds.material_frames is not None else (
        None if ds.material is None else np.broadcast_to(ds.material, (ds.n_frames,
                                                                        *ds.shape)))
    materials = (ids[frames], classes) if classes and ids is not None else None
    depth = None if dynamic or ds.depth is None else np.broadcast_to(ds.depth, est.shape)
    return score_regions(est, gts, masks, ds.calib, frames=frames, wt=wt,
                         gt_of=gt_of if dynamic else None, materials=materials, depth=depth,
                         depth_bands=depth_bands)


def depth_band_masks(depth: np.ndarray, masks: np.ndarray, edges) -> dict:
    """{"depth:<lo>-<hi>": uint8 mask (255 = scored)} of the evaluated pixels (``masks`` ==
    255) whose GT camera-z ``depth`` (metres, inf = none) lies in [lo, hi), for consecutive
    ``edges``."""
    out = {}
    for lo, hi in zip(edges, edges[1:], strict=False):
        inside = (masks == 255) & (depth >= lo) & (depth < hi)
        out[f"depth:{lo:g}-{hi:g}"] = np.where(inside, 255, 0).astype(np.uint8)
    return out


def _capture_materials(capture, frames) -> tuple | None:
    """((F, H, W) material class ids of ``frames``, the class names) of a capture with
    materials, else None."""
    from sim.dataset.writer import material_map

    classes = (capture.meta.get("materials") or {}).get("classes")
    if not classes:
        return None
    maps = [material_map(capture, capture.gt_left[f]) for f in frames]
    if any(m is None for m in maps):
        return None
    return np.stack(maps), classes
