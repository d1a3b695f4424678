"""Plain data of a render: ground truth per view, clean renders, captures.

Frames and GT are in each camera's own pixel grid. Units: depth metres (camera z), disparity
px, radiance as in :mod:`sim.sensor`. Dataset folders: :mod:`sim.dataset`
(``docs/dataset.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from sim.geometry import Rig
from sim.sensor import SensorModel, apply_sensor

__all__ = ["ViewGroundTruth", "CleanRender", "Capture", "sensor_frames", "MASK_EVALUATED",
           "MASK_EXCLUDED", "MASK_NONE"]

MASK_EVALUATED, MASK_EXCLUDED, MASK_NONE = 255, 128, 0

_GT_FIELDS = ("depth", "disparity", "nonoccluded", "lit", "proj_col", "proj_row", "normals",
              "object_id")


@dataclass(frozen=True, eq=False)
class ViewGroundTruth:
    """Exact ground truth of one camera view at pixel centres.

    depth: float32 (H, W) camera-z depth in metres, inf where no surface.
    disparity: float32 (H, W) px, inf where no surface. Left view: d = x_left - x_right of the
        surface point (= f B / z - doffs on a rectified rig); right view: positive, with
        x_right + d = x_left.
    nonoccluded: bool (H, W) the surface point is seen by the other camera (inside its image,
        facing it, nothing in between).
    lit: bool (H, W) the projector lights the point (inside its frustum, facing it, not in
        its shadow, and the camera sees the lit side).
    proj_col, proj_row: float64 (H, W) sub-pixel projector coordinates of the point (OpenCV
        convention: the lit pattern pixel is floor(proj_col + 0.5)), from the float64 hit
        that gives depth; NaN where not lit (shadowed, outside the projector's frame, facing
        away, no surface).
    normals: float32 (H, W, 3) unit geometric normal, world frame; 0 where no surface.
    object_id: int16 (H, W) index into ``scene.objects``, -1 where no surface.
    """

    depth: np.ndarray
    disparity: np.ndarray
    nonoccluded: np.ndarray
    lit: np.ndarray
    proj_col: np.ndarray
    proj_row: np.ndarray
    normals: np.ndarray
    object_id: np.ndarray

    def __post_init__(self):
        for name in ("proj_col", "proj_row"):  # float64 (a cache of an older version: float32)
            object.__setattr__(self, name, np.asarray(getattr(self, name), np.float64))

    @property
    def valid(self) -> np.ndarray:
        """bool (H, W): a surface is seen in the pixel."""
        return np.isfinite(self.depth)

    @property
    def evaluated(self) -> np.ndarray:
        """bool (H, W): surface, non-occluded and lit (mask value 255)."""
        return self.valid & self.nonoccluded & self.lit

    def mask(self) -> np.ndarray:
        """uint8 (H, W) Middlebury-style mask: 255 evaluated, 128 occluded or unlit, 0 none."""
        m = np.where(self.valid, MASK_EXCLUDED, MASK_NONE).astype(np.uint8)
        m[self.evaluated] = MASK_EVALUATED
        return m

    def points(self, camera) -> np.ndarray:
        """(N, 3) world points of the valid pixels (row-major order), metres."""
        ys, xs = np.nonzero(self.valid)
        return camera.backproject(xs, ys, self.depth[ys, xs].astype(np.float64))

    def to_arrays(self, prefix: str) -> dict:
        return {f"{prefix}{k}": getattr(self, k) for k in _GT_FIELDS}

    @classmethod
    def from_arrays(cls, arrays: dict, prefix: str) -> ViewGroundTruth:
        return cls(**{k: arrays[f"{prefix}{k}"] for k in _GT_FIELDS})


@dataclass(frozen=True, eq=False)
class CleanRender:
    """Noise-free render of one scene frame under T patterns.

    left, right: float32 (T, H, W) radiance, one image per pattern (order of the patterns
    given). ambient_left, ambient_right: float32 (H, W) albedo seen in each pixel (for the
    sensor's ambient light). gt_left, gt_right: ViewGroundTruth. frame: the scene frame.
    """

    left: np.ndarray
    right: np.ndarray
    ambient_left: np.ndarray
    ambient_right: np.ndarray
    gt_left: ViewGroundTruth
    gt_right: ViewGroundTruth
    frame: int = 0

    def to_arrays(self) -> dict:
        return {"left": self.left, "right": self.right, "ambient_left": self.ambient_left,
                "ambient_right": self.ambient_right, "frame": np.array(self.frame),
                **self.gt_left.to_arrays("gtl_"), **self.gt_right.to_arrays("gtr_")}

    @classmethod
    def from_arrays(cls, a: dict) -> CleanRender:
        return cls(left=a["left"], right=a["right"], ambient_left=a["ambient_left"],
                   ambient_right=a["ambient_right"], frame=int(a["frame"]),
                   gt_left=ViewGroundTruth.from_arrays(a, "gtl_"),
                   gt_right=ViewGroundTruth.from_arrays(a, "gtr_"))


@dataclass(frozen=True, eq=False)
class Capture:
    """A rendered capture: N sensor frames per camera with their ground truth.

    left, right: uint8 (N, H, W) sensor images (uint16 when the sensor has > 8 bits).
    radiance_left, radiance_right: float32 (N, H, W) clean radiance of each frame.
    ambient_left, ambient_right: float32 (N, H, W) albedo images (read-only broadcast views
        for static scenes).
    gt_left, gt_right: tuple of N ViewGroundTruth (the same object repeated for static scenes).
    pattern_index: int (N,) pattern of each frame (f % T).
    rig, sensor, seed: what made it; meta: the JSON-able record of the capture
    (written to the dataset's capture.json by :func:`sim.dataset.write_dataset`).
    """

    left: np.ndarray
    right: np.ndarray
    radiance_left: np.ndarray
    radiance_right: np.ndarray
    ambient_left: np.ndarray
    ambient_right: np.ndarray
    gt_left: tuple
    gt_right: tuple
    pattern_index: np.ndarray
    rig: Rig
    sensor: SensorModel = field(default_factory=SensorModel)
    seed: int | tuple = 0
    meta: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.left.shape[0])

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) in px."""
        return int(self.left.shape[1]), int(self.left.shape[2])

    def redraw(self, seed=None, sensor: SensorModel | None = None) -> Capture:
        """The same clean render with a new noise realisation and/or sensor model."""
        seed = self.seed if seed is None else seed
        sensor = self.sensor if sensor is None else sensor
        left, right = sensor_frames(self.radiance_left, self.radiance_right, self.ambient_left,
                                    self.ambient_right, sensor, seed)
        meta = dict(self.meta, seed=seed, sensor=sensor.to_dict())
        return replace(self, left=left, right=right, sensor=sensor, seed=seed, meta=meta)


def _seed_list(seed) -> list:
    if isinstance(seed, (int, np.integer)):
        return [int(seed)]
    return [int(s) for s in seed]


def sensor_frames(rad_l, rad_r, amb_l, amb_r, sensor: SensorModel, seed):
    """(left, right) uint8 / uint16 (T, H, W) DN of the sensor on both views, frame by frame:
    frame f of view v (0 left, 1 right) draws its noise from the stream (seed, v, f) alone, so
    a frame's noise does not depend on how many frames the capture holds (render format 6;
    before it, one stream per view covered the whole stack)."""
    base = _seed_list(seed)
    return (_view_frames(rad_l, amb_l, sensor, base + [0]),
            _view_frames(rad_r, amb_r, sensor, base + [1]))


def _view_frames(rad, amb, sensor: SensorModel, base: list) -> np.ndarray:
    """(T, H, W) sensor images of one view's radiance (T, H, W) (or one (H, W) frame) under
    its ambient image (H, W) or (T, H, W); frame f from the stream base + [f]."""
    rad = np.asarray(rad)
    if rad.ndim == 2:
        return apply_sensor(rad, amb, sensor, base + [0])
    amb = None if amb is None else np.asarray(amb)
    out = np.empty(rad.shape, sensor.dtype)
    for f in range(len(rad)):
        a = amb if amb is None or amb.ndim == 2 else amb[f]
        out[f] = apply_sensor(rad[f], a, sensor, base + [f])
    return out
