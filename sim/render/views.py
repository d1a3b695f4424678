"""Tracing the views of a frame: ground truth at pixel centres, then the light transport of
every sub-sample (per-triangle shortcuts where they hold, ray traced elsewhere).

Both views' rays are cast together: one Mitsuba call for the pixel centres, one for the traced
sub-samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenes.scene import Scene
from sim.capture import ViewGroundTruth
from sim.geometry import Camera, Rig
from sim.render.ground_truth import GroundTruthBuffers, view_ground_truth
from sim.render.mitsuba_scene import MitsubaScene, RayHits
from sim.render.optics import (
    camera_args,
    cell_jitters,
    jitter_key,
    projector_args,
    sub_offsets,
    view_cameras,
)
from sim.render.settings import RenderSettings, check_traced_samples, traced_fits
from sim.render.shortcuts import TRACED, Shortcuts, sample_shortcuts
from sim.render.transport import (
    LightTransport,
    LookupTables,
    sample_directions,
    sample_lookup,
    store_sample_means,
)

__all__ = ["ViewState", "trace_views", "trace_view"]


@dataclass
class ViewState:
    """One view between its pixel-centre cast and its finished light transport.

    cam: the view's camera; gt: its ground truth; spp: samples per pixel; shortcuts: the
    per-triangle shortcuts (:class:`~sim.render.shortcuts.Shortcuts`); sel int32 (K,) the
    pixels whose samples are traced, their lookups s_idx int32 / s_w float32 (S, K) filled by
    :func:`_finish_samples`; amb float32 (H*W,) albedo seen; dirs float64 / dirs32 float32
    (S*K, 3) the traced samples' unit directions (None when nothing is traced); finished: the
    view's transport when it needs no sub-samples (spp 1: the centre rays).
    """

    cam: Camera
    gt: ViewGroundTruth
    spp: int
    shortcuts: Shortcuts | None
    sel: np.ndarray
    amb: np.ndarray
    s_idx: np.ndarray
    s_w: np.ndarray
    dirs: np.ndarray | None = None
    dirs32: np.ndarray | None = None
    finished: LightTransport | None = None
    s_col: np.ndarray | None = None  # float32 (S, K): the samples' projector coordinates
    s_row: np.ndarray | None = None
    jitter_key: np.ndarray | None = None  # uint64 (1,): the samples' (optics.cell_jitter)

    def transport(self, rig: Rig) -> LightTransport:
        """The finished :class:`LightTransport` of the view."""
        if self.finished is not None:
            return self.finished
        h, w = self.cam.shape
        sc = self.shortcuts
        tables = LookupTables(sc.tri, sc.scale, sc.coef, projector_args(rig).intrinsics, sc.seam,
                              sc.seam_tri, sc.seam_scale, self.sel, self.s_idx, self.s_w,
                              self.s_col, self.s_row, self.jitter_key)
        return LightTransport(math.isqrt(self.spp), tables, self.amb.reshape(h, w), (h, w),
                              (rig.projector.height, rig.projector.width))


def _no_seams(spp: int) -> tuple:
    """(seam, seam_tri, seam_scale) of a view without seam pixels."""
    return np.zeros(0, np.int32), np.zeros((spp, 0), np.int32), np.zeros((spp, 0), np.float32)


def _centre_ray_transport(rig: Rig, cam: Camera, buf: GroundTruthBuffers) -> LightTransport:
    """The light transport of spp 1: each lit pixel's centre ray, from the GT kernel."""
    h, w = cam.shape
    n = h * w
    lit_px = np.flatnonzero(buf.lit).astype(np.int32)
    tables = LookupTables(np.full(n, -1, np.int32), np.zeros(n, np.float32), np.zeros((1, 13)),
                          projector_args(rig).intrinsics, *_no_seams(1), lit_px,
                          buf.pixel[lit_px][None], buf.weight[lit_px][None],
                          np.nan_to_num(buf.proj_col[lit_px][None]).astype(np.float32),
                          np.nan_to_num(buf.proj_row[lit_px][None]).astype(np.float32),
                          np.zeros(1, np.uint64))
    return LightTransport(1, tables, buf.ambient.reshape(h, w), (h, w),
                          (rig.projector.height, rig.projector.width))


def _view_state(mis: MitsubaScene, rig: Rig, view: str, spp: int, hits: RayHits,
                dirs: np.ndarray, seed: int | None) -> ViewState:
    """Ground truth of a view from its pixel-centre hits, and what its samples need (with
    spp 1 the finished transport of the centre rays; ``seed``: the sub-samples' jitter,
    :func:`~sim.render.optics.jitter_key`)."""
    cam, _ = view_cameras(rig, view)
    h, w = cam.shape
    n = h * w
    gt, buf = view_ground_truth(mis.triangles, rig, view, spp, hits, dirs)
    if spp == 1 and seed is None:  # the centre rays; a path render's one sample is jittered
        none = np.zeros((1, 0), np.int32)
        return ViewState(cam, gt, 1, None, none[0], buf.ambient, none, none.astype(np.float32),
                         finished=_centre_ray_transport(rig, cam, buf))
    key = jitter_key(seed, 0 if view == "left" else 1)
    if cam.dist is None:
        shortcuts = sample_shortcuts(mis.triangles, mis.textured, rig, cam, spp, hits,
                                     buf.ambient, key)
    else:  # distorted camera: every sample is traced
        shortcuts = Shortcuts(np.full(n, TRACED, np.int8), np.full(n, -1, np.int32),
                              np.zeros(n, np.float32), np.zeros((1, 13)), *_no_seams(spp))
    sel = np.flatnonzero(shortcuts.cls == TRACED).astype(np.int32)
    if seed is not None and traced_fits(len(sel)) < spp and cam.dist is None:
        # a path render's lookup (Monte Carlo) takes what its traced pixels can hold
        spp = traced_fits(len(sel))
        shortcuts = sample_shortcuts(mis.triangles, mis.textured, rig, cam, spp, hits,
                                     buf.ambient, key)
        sel = np.flatnonzero(shortcuts.cls == TRACED).astype(np.int32)
    check_traced_samples(spp, len(sel), (h, w))
    st = ViewState(cam, gt, spp, shortcuts, sel, buf.ambient,
                   np.zeros((spp, len(sel)), np.int32), np.zeros((spp, len(sel)), np.float32),
                   s_col=np.zeros((spp, len(sel)), np.float32),
                   s_row=np.zeros((spp, len(sel)), np.float32), jitter_key=key)
    if len(sel):
        offs = sub_offsets(spp)
        if cam.dist is None:
            d = np.empty((spp * len(sel), 3))
            d32 = np.empty((spp * len(sel), 3), np.float32)
            sample_directions(sel, offs, key, camera_args(cam).intrinsics, cam.R, d, d32)
        else:  # the arithmetic of optics.jittered_offset
            n_sub = np.sqrt(spp)
            jx, jy = cell_jitters(key, sel, spp)
            sx = (sel % w)[None, :] + (offs[:, :1] + jx / n_sub)
            sy = (sel // w)[None, :] + (offs[:, 1:] + jy / n_sub)
            d = np.ascontiguousarray(cam.ray_directions(sx, sy).reshape(-1, 3))
            d32 = np.ascontiguousarray(d.reshape(spp, len(sel), 3).transpose(1, 0, 2)
                                       .reshape(-1, 3), np.float32)
        st.dirs, st.dirs32 = d, d32
    return st


def _finish_samples(mis: MitsubaScene, rig: Rig, st: ViewState, hits: RayHits) -> None:
    """Projector lookup of a view's traced sub-samples (their ``hits``), into ``st``."""
    s_amb = np.empty(len(st.dirs), np.float32)
    sample_lookup(st.cam.center, st.dirs, st.spp, hits, mis.triangles, projector_args(rig),
                  st.s_idx.reshape(-1), st.s_w.reshape(-1), s_amb, st.s_col.reshape(-1),
                  st.s_row.reshape(-1))
    store_sample_means(s_amb, st.spp, st.sel, st.amb)


def trace_views(mis: MitsubaScene, rig: Rig, views, spp: int, seed: int | None = None) -> list:
    """[(LightTransport, ViewGroundTruth)] of ``views`` ('left' / 'right') of the scene frame
    ``mis`` holds; ``seed``: every sub-sample jittered at random in its grid cell
    (:func:`~sim.render.optics.cell_jitter`; None: the cell centres); their rays are cast
    together (one Mitsuba call for the pixel centres, one for the sub-samples)."""
    jobs, dirs_all = [], []
    for view in views:
        cam, other = view_cameras(rig, view)
        h, w = cam.shape
        targets = [rig.projector.center, other.center]
        if cam.dist is None:
            jobs.append((cam.center, targets, None, (w, h, cam.f, cam.cx, cam.cy, cam.R)))
            dirs_all.append(np.zeros((0, 3)))
        else:
            ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
            dirs = np.ascontiguousarray(cam.ray_directions(xs, ys).reshape(-1, 3))
            jobs.append((cam.center, targets, dirs.astype(np.float32), None))
            dirs_all.append(dirs)
    states = [_view_state(mis, rig, view, spp, hits, dirs, seed)
              for view, hits, dirs in zip(views, mis.trace_many(jobs), dirs_all, strict=True)]
    sampled = [st for st in states if st.dirs is not None]
    if sampled:
        sample_hits = mis.trace_many([(st.cam.center, [rig.projector.center], st.dirs32, None)
                                      for st in sampled])
        for st, hits in zip(sampled, sample_hits, strict=True):
            _finish_samples(mis, rig, st, hits)
    return [(st.transport(rig), st.gt) for st in states]


def trace_view(scene: Scene, rig: Rig, view: str = "left", *, frame: int = 0,
               spp: int = 4) -> tuple[LightTransport, ViewGroundTruth]:
    """Trace one camera view of ``scene`` at ``frame``.

    Returns (LightTransport, ViewGroundTruth): the pattern-independent lookup of the view and
    its exact ground truth. ``view`` is 'left' or 'right'; ``spp`` a perfect square.
    """
    RenderSettings(spp=spp, optics=None)  # checks spp (the lookup itself has no lens)
    view_cameras(rig, view)
    return trace_views(MitsubaScene(scene, frame), rig, (view,), spp)[0]
