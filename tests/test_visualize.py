"""experiments.evaluation.visualize (colour maps, PNG figures) and experiments.evaluation.pointcloud (PLY)."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest

from experiments.evaluation.pointcloud import disparity_to_ply, disparity_to_points
from experiments.evaluation.visualize import (
    HOLE_RGB,
    NO_GT_RGB,
    colorize,
    colorize_disparity,
    colorize_error,
    save_disparity_png,
    save_error_png,
)
from sim.io import read_png, write_ply


def mpl_rgb(cmap, x):
    """What matplotlib's imshow/colourbar shows for normalised value x."""
    return np.round(np.asarray(matplotlib.colormaps[cmap](float(x))[:3]) * 255).astype(int)


def test_colorize_matches_matplotlib_and_marks_nan():
    v = np.array([[0.0, 10.0, 5.0, np.nan, 99.0, -3.0]])
    rgb = colorize(v, vmin=0, vmax=10, cmap="viridis")
    assert rgb.dtype == np.uint8 and rgb.shape == (1, 6, 3)
    np.testing.assert_allclose(rgb[0, 0], mpl_rgb("viridis", 0.0), atol=1)
    np.testing.assert_allclose(rgb[0, 1], mpl_rgb("viridis", 1.0), atol=1)
    np.testing.assert_allclose(rgb[0, 2], mpl_rgb("viridis", 0.5), atol=1)
    assert tuple(rgb[0, 3]) == HOLE_RGB
    # clipped to the range
    np.testing.assert_array_equal(rgb[0, 4], rgb[0, 1])
    np.testing.assert_array_equal(rgb[0, 5], rgb[0, 0])


def test_fixed_range_makes_maps_comparable():
    row = np.full((1, 40), 5.0)  # width 40, so every value is an estimate
    a = colorize_disparity(np.hstack([[[3.0, 20.0]], row]), vmin=0, vmax=32)
    b = colorize_disparity(np.hstack([[[3.0, 31.0]], row]), vmin=0, vmax=32)
    np.testing.assert_array_equal(a[0, 0], b[0, 0])
    # default range: each map's own min/max, so the same value changes colour
    c = colorize_disparity(np.hstack([[[3.0, 20.0]], row]))
    d = colorize_disparity(np.hstack([[[1.0, 3.0]], row]))
    assert not np.array_equal(c[0, 0], d[0, 1])


def test_colorize_disparity_holes_beyond_width():
    d = np.array([[1.0, 2.0, 50.0, np.inf]])  # width 4: 50 is a hole
    rgb = colorize_disparity(d, vmin=0, vmax=4)
    assert tuple(rgb[0, 2]) == HOLE_RGB and tuple(rgb[0, 3]) == HOLE_RGB
    assert tuple(rgb[0, 0]) != HOLE_RGB


def test_colorize_error_signs_holes_and_no_gt():
    gt = np.array([[2.0, 2.0, 2.0, np.inf, 2.0, 2.0]])
    est = np.array([[2.0, 4.0, np.nan, 2.0, -1.0, 3.0]])
    rgb = colorize_error(est, gt, limit=2.0, cmap="RdBu_r")
    np.testing.assert_allclose(rgb[0, 0], mpl_rgb("RdBu_r", 0.5), atol=1)  # zero error
    np.testing.assert_allclose(rgb[0, 1], mpl_rgb("RdBu_r", 1.0), atol=1)  # +2 px
    np.testing.assert_allclose(rgb[0, 4], mpl_rgb("RdBu_r", 0.0), atol=1)  # -3 clipped
    np.testing.assert_allclose(rgb[0, 5], mpl_rgb("RdBu_r", 0.75), atol=1)  # +1 px
    assert tuple(rgb[0, 2]) == HOLE_RGB and tuple(rgb[0, 3]) == NO_GT_RGB
    with pytest.raises(ValueError, match="limit"):
        colorize_error(est, gt, limit=0)
    with pytest.raises(ValueError, match="same"):
        colorize_error(est, gt[:, :3])


def test_figures_are_png_with_a_legend(tmp_path):
    rng = np.random.default_rng(0)
    d = rng.uniform(0, 30, (40, 60))
    d[:5, :5] = np.nan
    p = save_disparity_png(tmp_path / "d.png", d, vmin=0, vmax=32, title="test")
    img = read_png(p)
    # wider than the map itself: colourbar beside it
    assert img.ndim == 3 and img.shape[1] > 60 and img.shape[0] >= 40
    gt = d + rng.normal(0, 1, d.shape)
    gt[-3:] = np.inf
    p = save_error_png(tmp_path / "e.png", d, gt, limit=2.0)
    img = read_png(p)
    assert img.ndim == 3 and img.shape[1] > 60
    # both special colours appear in the figure
    px = img[..., :3].reshape(-1, 3)
    assert (px == NO_GT_RGB).all(axis=1).any() and (px == HOLE_RGB).all(axis=1).any()
    assert sorted(f.name for f in tmp_path.iterdir()) == ["d.png", "e.png"]


# ------------------------------------------------------------------------------ point cloud

CALIB = {"cam0": np.array([[600.0, 0, 3.5], [0, 500.0, 2.0], [0, 0, 1]]),
         "baseline": 100.0, "doffs": 0.0}


def test_points_by_hand():
    d = np.full((5, 8), np.nan)
    d[1, 6] = 4.0
    d[4, 0] = 30.0
    d[2, 2] = -1.0  # behind the camera: skipped
    pts, cols = disparity_to_points(d, CALIB)
    assert cols is None and pts.shape == (2, 3)
    z = 600 * 0.1 / 4.0  # 15 m
    np.testing.assert_allclose(pts[0], [(6 - 3.5) * z / 600, (1 - 2.0) * z / 500, z])
    z = 600 * 0.1 / 30.0
    np.testing.assert_allclose(pts[1], [(0 - 3.5) * z / 600, (4 - 2.0) * z / 500, z])
    # doffs adds to the disparity
    pts, _ = disparity_to_points(d, {**CALIB, "doffs": 2.0}, max_depth=5.0)
    np.testing.assert_allclose(pts[:, 2], [600 * 0.1 / 32.0])


def test_ply_round_trip_with_colours(tmp_path):
    import trimesh

    rng = np.random.default_rng(2)
    d = rng.uniform(5, 40, (5, 8))
    d[0, :3] = np.nan
    grey = rng.random((5, 8)).astype(np.float32)
    path = disparity_to_ply(tmp_path / "c.ply", d, CALIB, image=grey)
    cloud = trimesh.load(path)
    pts, cols = disparity_to_points(d, CALIB, image=grey)
    assert len(cloud.vertices) == 37 == len(pts)
    np.testing.assert_allclose(cloud.vertices, pts, rtol=1e-6)
    expected = np.round(grey[np.isfinite(d)] * 255).astype(np.uint8)
    np.testing.assert_array_equal(cloud.colors[:, 0], expected)
    np.testing.assert_array_equal(cloud.colors[:, 0], cloud.colors[:, 2])
    # empty cloud still writes a valid file
    p = write_ply(tmp_path / "empty.ply", np.zeros((0, 3)))
    assert p.read_bytes().startswith(b"ply\n") and b"element vertex 0" in p.read_bytes()
    with pytest.raises(ValueError, match="image shape"):
        disparity_to_points(d, CALIB, image=grey[:3])
    with pytest.raises(ValueError, match="calib"):
        disparity_to_points(d, {"baseline": 1.0})
