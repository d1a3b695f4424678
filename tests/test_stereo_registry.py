"""The cost and engine registries (stereo.COSTS, stereo.ENGINES) and the numba policy."""

import itertools
import os
import subprocess
import sys

import numpy as np
import pytest
from test_stereo_local import as_map, planar_pair, reference_costs, reference_wta
from test_stereo_optim import reference_sgm_sum

import stereo
from stereo import COSTS, ENGINES, block_match, cost_catalog, scanline_dp, sgm
from stereo import engines as engines_module
from stereo.costs import prepare
from stereo.validation import check_problem

# ---------------------------------------------------------------------------------------------
# Costs
# ---------------------------------------------------------------------------------------------


def test_costs_are_one_ordered_registry():
    assert list(COSTS) == ["sad", "ssd", "zncc", "census"]
    assert stereo.COSTS is cost_catalog.COSTS and stereo.validation.COSTS is COSTS
    assert all(spec.name == name for name, spec in COSTS.items())
    kinds = [spec.kind for spec in COSTS.values()]
    assert kinds == [cost_catalog.SAD, cost_catalog.SSD, cost_catalog.ZNCC, cost_catalog.CENSUS]
    assert len(set(kinds)) == len(kinds)
    assert all(spec.summary for spec in COSTS.values())


@pytest.mark.parametrize("cost", list(COSTS))
def test_every_cost_runs_through_block_match_and_sgm_like_brute_force(cost):
    left, right, _ = planar_pair(21, h=14, w=28)
    ref = reference_costs(left, right, 0, 8, 3, 3, cost)
    dl, _ = reference_wta(ref, 0)
    got = block_match(left[0], right[0], 8, (3, 3), cost=cost, lr_check=False, subpixel=False)
    np.testing.assert_array_equal(got, as_map(dl))

    p1, p2 = COSTS[cost].penalties(3, 3, 1)
    for paths in (4, 8):
        total, valid = reference_sgm_sum(ref, paths, p1, p2)
        d = sgm(left[0], right[0], 8, (3, 3), cost=cost, paths=paths, lr_check=False,
                subpixel=False)  # the cost's default penalties
        assert np.array_equal(np.isfinite(d), valid)
        ys, xs = np.nonzero(valid)
        chosen = total[ys, xs, d[ys, xs].astype(int)]
        best = total[ys, xs].min(axis=1)
        # exact for integer sums; float32 rounding of non-integer ones (zncc, census
        # penalties) may pick a hypothesis within a few ulps of the minimum
        np.testing.assert_allclose(chosen, best, rtol=1e-5, atol=1e-5)
        assert np.any(d[valid] != got[valid])  # the penalties were applied


def binary_windows(wx, wy, wt, grey_max):
    """Every (wt, wy, wx) window of grey levels 0 and grey_max, as (N, wt, wy, wx) float64."""
    n = wx * wy * wt
    bits = np.array(list(itertools.product((0.0, float(grey_max)), repeat=n)))
    return bits.reshape(-1, wt, wy, wx)


def pairwise_window_costs(windows, cost):
    """(N, N) brute-force costs (:func:`reference_costs`) of every left window against every
    right window: the left row holds the windows side by side in blocks N .. 2N - 1, the right
    row in blocks 0 .. N - 1, so left block N + i meets right block j at d = (N + i - j) wx."""
    n, wt, wy, wx = windows.shape
    row = windows.transpose(1, 2, 0, 3).reshape(wt, wy, n * wx) / 255.0
    left = np.concatenate([np.zeros_like(row), row], axis=2)
    right = np.concatenate([row, np.zeros_like(row)], axis=2)
    c = reference_costs(left, right, 0, 2 * n * wx, wx, wy, cost)[wy // 2]
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    return c[(n + i) * wx + wx // 2, (n + i - j) * wx]


@pytest.mark.parametrize("cost", list(COSTS))
@pytest.mark.parametrize("grey_max", [255, 7])
def test_worst_is_the_largest_window_cost(cost, grey_max):
    """Brute force over every window pair of grey levels 0 and grey_max: SAD and SSD are
    convex in each grey level and census only compares them, so their maxima lie there."""
    spec = COSTS[cost]
    if spec.worst(3, 3, 1, grey_max) is None:
        # not integer-valued: packing disparities into key bits would corrupt the costs
        left, right, _ = planar_pair(20, h=12, w=32)
        c = reference_costs(left, right, 0, 8, 3, 3, cost)
        c = c[np.isfinite(c)]
        assert c.size and not np.all(c == np.rint(c))
        return
    for wx, wy, wt in ((3, 1, 2), (1, 3, 2), (5, 1, 1), (1, 1, 3)):
        windows = binary_windows(wx, wy, wt, grey_max)
        c = pairwise_window_costs(windows, cost)
        if cost == "sad":  # the pairs are the ones meant
            sad = np.abs(windows[:, None] - windows[None, :]).sum(axis=(2, 3, 4))
            np.testing.assert_array_equal(c, sad)
        assert np.all(np.isfinite(c)) and np.all(c == np.rint(c))
        assert spec.worst(wx, wy, wt, grey_max) == c.max(), (wx, wy, wt)


def test_default_penalties_and_fits():
    assert COSTS["sad"].penalties(5, 5, 1) == (200.0, 800.0)  # OpenCV's 8 n, 32 n
    assert COSTS["sad"].penalties(5, 3, 3) == (360.0, 1440.0)
    assert COSTS["ssd"].penalties(5, 5, 1) == (25500.0, 102000.0)
    np.testing.assert_allclose(COSTS["census"].penalties(5, 5, 1),
                               (8 / 85 * 12, 32 / 85 * 12))
    np.testing.assert_allclose(COSTS["zncc"].penalties(5, 5, 3), (8 / 85, 32 / 85))
    assert cost_catalog.default_penalties("ssd", 3, 3, 2) == COSTS["ssd"].penalties(3, 3, 2)
    assert {c: s.subpixel for c, s in COSTS.items()} == {
        "sad": "equiangular", "ssd": "parabola", "zncc": "parabola", "census": "equiangular"}


@pytest.mark.parametrize("cost", list(COSTS))
def test_engines_use_the_registry_defaults(cost):
    left, right, _ = planar_pair(22, h=24, w=48)
    spec = COSTS[cost]
    other = {"equiangular": "parabola", "parabola": "equiangular"}[spec.subpixel]
    a = block_match(left[0], right[0], 16, (5, 5), cost=cost)
    np.testing.assert_array_equal(a, block_match(left[0], right[0], 16, (5, 5), cost=cost,
                                                 subpixel=spec.subpixel))
    assert not np.array_equal(a, block_match(left[0], right[0], 16, (5, 5), cost=cost,
                                             subpixel=other), equal_nan=True)
    p1, p2 = spec.penalties(5, 5, 1)
    d = sgm(left[0], right[0], 16, (5, 5), cost=cost, paths=5)
    np.testing.assert_array_equal(d, sgm(left[0], right[0], 16, (5, 5), cost=cost, paths=5,
                                         P1=p1, P2=p2))
    assert not np.array_equal(d, sgm(left[0], right[0], 16, (5, 5), cost=cost, paths=5,
                                     P1=0, P2=0), equal_nan=True)
    np.testing.assert_array_equal(
        scanline_dp(left[0], right[0], 16, (5, 5), cost=cost, smoothness="potts"),
        scanline_dp(left[0], right[0], 16, (5, 5), cost=cost, smoothness="potts", lam=p2))


@pytest.mark.parametrize("cost", list(COSTS))
def test_prepare_builds_what_the_cost_needs(cost):
    left, right, _ = planar_pair(23, h=12, w=32)
    spec = COSTS[cost]
    p = prepare(check_problem(left[0], right[0], 8, (3, 3), cost=cost))
    assert p.kind == spec.kind
    assert (p.codes_l.shape == left.shape) == spec.needs_census
    assert (p.zsl.shape == left.shape[1:]) == spec.needs_stats
    assert (p.ax, p.ay) == ((0, 0) if spec.needs_census else (1, 1))
    assert bool(p.pack_mask) == (spec.worst(3, 3, 1, 255) is not None)


def test_unknown_costs_list_the_registry():
    choices = ", ".join(COSTS)
    left, right, _ = planar_pair(24, h=12, w=32)
    for call in (lambda: block_match(left[0], right[0], 8, cost="mse"),
                 lambda: sgm(left[0], right[0], 8, cost="mse"),
                 lambda: scanline_dp(left[0], right[0], 8, cost=["sad"]),
                 lambda: cost_catalog.default_penalties("mse", 5, 5, 1),
                 lambda: cost_catalog.cost_spec("mse")):
        with pytest.raises(ValueError, match=f"unknown cost .*{choices}"):
            call()


def test_a_cost_spec_needs_a_known_fit():
    with pytest.raises(ValueError, match="equiangular, parabola"):
        cost_catalog.CostSpec("x", 0, lambda wx, wy, wt, g: 0, "cubic", False, False,
                              lambda wx, wy, wt: (1.0, 2.0), "x")


# ---------------------------------------------------------------------------------------------
# Engines
# ---------------------------------------------------------------------------------------------

def test_engines_are_one_registry():
    assert stereo.ENGINES is engines_module.ENGINES
    assert list(ENGINES) == ["bm", "spacetime", "sgm", "spacetime-sgm", "dp", "depth-camera",
                             "opencv-bm", "opencv-sgbm"]
    assert all(e.name == n for n, e in ENGINES.items())
    assert {n for n, e in ENGINES.items() if e.spacetime} == {"spacetime", "spacetime-sgm"}
    assert ENGINES["sgm"].function is sgm and ENGINES["dp"].function is scanline_dp
    assert engines_module.options_of("sgm")[:4] == ("window", "min_disp", "cost", "paths")
    assert engines_module.options_of("opencv-bm")[-4:] == ("cost", "lr_check", "subpixel",
                                                           "window")


@pytest.fixture
def restore_engines():
    saved = dict(ENGINES)
    yield
    ENGINES.clear()
    ENGINES.update(saved)


def _constant(left, right, max_disp, *, level=1.0, frames_seen=False):
    """A stand-in engine: every pixel at ``level`` (or the number of frames given)."""
    h, w = left.shape[-2:]
    value = (left.shape[0] if left.ndim == 3 else 1) if frames_seen else level
    return np.full((h, w), value, np.float32)


def test_register_engine_is_one_call(restore_engines):
    engine = stereo.register_engine(
        "const", lambda left, right, *, max_disp, **o: _constant(left, right, max_disp, **o),
        "constant disparity (a test)", function=_constant, spacetime=True,
        extra_options=("note",))
    assert ENGINES["const"] is engine and engine.spacetime
    assert engines_module.options_of("const") == ("level", "frames_seen", "note")
    assert engines_module.describe()["const"] == "constant disparity (a test)"
    left, right, _ = planar_pair(25, h=8, w=16, frames=3)
    out = stereo.run_engine("const", left, right, max_disp=4, level=2.5)
    assert out.shape == (8, 16) and np.all(out == 2.5)
    assert np.all(stereo.run_engine("const", left, right, max_disp=4, frames_seen=True) == 3)
    with pytest.raises(ValueError, match="no option 'window'; it takes level, frames_seen, "
                                         "note"):
        stereo.run_engine("const", left, right, max_disp=4, window=(3, 3))
    with pytest.raises(ValueError, match="already registered"):
        stereo.register_engine("const", _constant, "again")
    # without function, run's own keyword arguments are the options
    stereo.register_engine("const", _constant, "replaced", replace=True)
    assert engines_module.options_of("const") == ("level", "frames_seen")
    assert not ENGINES["const"].spacetime


def test_unknown_engines_list_the_registry(restore_engines):
    stereo.register_engine("extra", _constant, "a test")
    left, right, _ = planar_pair(26, h=8, w=16)
    choices = ", ".join(ENGINES)
    assert choices.endswith("opencv-sgbm, extra")
    with pytest.raises(ValueError, match=f"unknown engine 'nope'; choose one of {choices}"):
        stereo.run_engine("nope", left, right, max_disp=4)
    with pytest.raises(ValueError, match=f"choose one of {choices}"):
        engines_module.options_of("nope")
    with pytest.raises(ValueError, match="non-empty string"):
        stereo.register_engine("", _constant, "no name")


# ---------------------------------------------------------------------------------------------
# Numba policy
# ---------------------------------------------------------------------------------------------

_SPIN = "import os, stereo; stereo.apply_thread_policy(); print(os.environ['GOMP_SPINCOUNT'])"


@pytest.mark.parametrize("user_value,expected", [(None, "30000"), ("123", "123")])
def test_importing_stereo_sets_the_spin_count_unless_the_user_did(user_value, expected):
    env = {k: v for k, v in os.environ.items() if k != "GOMP_SPINCOUNT"}
    env["PYTHONPATH"] = os.pathsep.join(sys.path)
    if user_value is not None:
        env["GOMP_SPINCOUNT"] = user_value
    out = subprocess.run([sys.executable, "-c", _SPIN], capture_output=True, text=True,
                         env=env, check=True).stdout.strip()
    assert out == expected


def test_numba_cache_folder_follows_the_kernel_sources(tmp_path):
    """numba keys a cache on the kernel's own file only; the project's cache folder changes
    whenever any file with kernels changes, and only then."""
    import shutil
    from pathlib import Path

    from stereo.numba_policy import numba_cache_dir

    root = Path(__file__).resolve().parent.parent
    for package in ("stereo", "sim"):
        shutil.copytree(root / package, tmp_path / package,
                        ignore=shutil.ignore_patterns("__pycache__"))
    first = numba_cache_dir(tmp_path)
    assert first == numba_cache_dir(tmp_path)
    with open(tmp_path / "sim" / "formats.py", "a") as fh:  # no kernels in it
        fh.write("# comment\n")
    assert numba_cache_dir(tmp_path) == first
    with open(tmp_path / "stereo" / "costs.py", "a") as fh:  # kernels that others inline
        fh.write("# comment\n")
    second = numba_cache_dir(tmp_path)
    assert second != first
    with open(tmp_path / "stereo" / "cost_catalog.py", "a") as fh:  # the kernel codes
        fh.write("# comment\n")
    third = numba_cache_dir(tmp_path)
    assert third != second
    with open(tmp_path / "stereo" / "sharing.py", "a") as fh:  # an intrinsic, no njit
        fh.write("# comment\n")
    assert numba_cache_dir(tmp_path) != third


@pytest.mark.parametrize("preset", [None, "/somewhere/else"])
def test_importing_sim_versions_numba_cache_unless_the_user_chose_one(preset):
    import os
    import subprocess
    import sys

    from stereo.numba_policy import numba_cache_dir

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    env.pop("NUMBA_CACHE_DIR", None)
    if preset:
        env["NUMBA_CACHE_DIR"] = preset
    code = "import sim, numba; print(numba.config.CACHE_DIR)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True).stdout.strip()
    assert out == (preset or str(numba_cache_dir()))


def test_kernels_are_cached_in_the_versioned_folder_when_numba_was_imported_first():
    """A script that imports numba before stereo (numba has then read no cache folder) still
    gets the versioned cache: in the folder beside the sources, keyed on a kernel's own file
    only, a kernel ran a changed callee's old code (found by a timing that did not move)."""
    import os
    import subprocess
    import sys

    from stereo.numba_policy import numba_cache_dir

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    env.pop("NUMBA_CACHE_DIR", None)
    code = ("import numba, stereo.local as m; "
            "print(numba.config.CACHE_DIR); print(m._local_kernel.stats.cache_path)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True).stdout.split()
    assert out[0] == str(numba_cache_dir())
    assert out[1].startswith(str(numba_cache_dir()))
